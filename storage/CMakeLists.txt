# sail_storage: input journal, SQLite catalog, page-granular
# copy-on-write snapshot store (docs/storage.md).
sail_library(sail_storage
  SOURCES journal.cc catalog.cc paged_file.cc pread_paged_file.cc snapshot_store.cc
  DEPS sail_util SQLite::SQLite3)
# The file system for the daemon's live arenas (no syncs: they are a cache of
# head snapshot + journal). Separate so that sail_storage does not need the engine.
sail_library(sail_storage_live SOURCES live_file_system.cc DEPS sail_ihdr sail_util)
