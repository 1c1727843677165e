# Standalone storage benchmarks (real files, real fsyncs); figures go to docs/storage.md.
add_executable(snapshot_bench snapshot_bench.cc)
target_link_libraries(snapshot_bench PRIVATE sail_storage)
sail_warnings(snapshot_bench)
# A saild memory directory with >= N MiB of trees (daemon_gb_bench.sh).
if(TARGET sail_agent)
  add_executable(prefill_trees prefill_trees.cc)
  target_link_libraries(prefill_trees PRIVATE sail_daemon sail_agent sail_audio sail_storage_live CLI11::CLI11)
  sail_warnings(prefill_trees)
  target_compile_options(prefill_trees PRIVATE -Wno-null-dereference)
endif()
