# Storage tests: real files in temp directories, fault injection through
# FaultInjectionEnv, and real kill -9 of fork()ed child processes.
sail_test(storage_env_test SOURCES env_test.cc DEPS sail_util)
sail_test(storage_journal_test SOURCES journal_test.cc DEPS sail_storage)
sail_test(storage_catalog_test SOURCES catalog_test.cc DEPS sail_storage SQLite::SQLite3)
sail_test(storage_snapshot_store_test SOURCES snapshot_store_test.cc DEPS sail_storage)
sail_test(storage_paged_file_test SOURCES paged_file_test.cc DEPS sail_storage)
sail_test(storage_arena_hash_test SOURCES arena_hash_test.cc DEPS sail_ihdr)
