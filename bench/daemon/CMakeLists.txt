# bench/daemon: the daemon's realtime figures (docs/daemon.md).
if(TARGET saild)
  add_executable(realtime_grid_bench realtime_grid_bench.cc)
  target_link_libraries(realtime_grid_bench PRIVATE sail_client_connection)
  sail_warnings(realtime_grid_bench)
  add_dependencies(realtime_grid_bench saild)
endif()
# No project library: the platform's wake-up latency alone (docs/daemon.md).
add_executable(wake_probe wake_probe.cc)
sail_warnings(wake_probe)
