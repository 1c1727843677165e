# sail_storage: input journal, idempotency keys, SQLite catalog, page-granular
# copy-on-write snapshot store (docs/storage.md).
sail_library(sail_storage
  SOURCES journal.cc idempotency.cc catalog.cc paged_file.cc pread_paged_file.cc snapshot_store.cc
  DEPS sail_util SQLite::SQLite3)
