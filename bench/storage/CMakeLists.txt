# Standalone storage benchmarks (real files, real fsyncs); figures go to docs/storage.md.
add_executable(snapshot_bench snapshot_bench.cc)
target_link_libraries(snapshot_bench PRIVATE sail_storage)
sail_warnings(snapshot_bench)
