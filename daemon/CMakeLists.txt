# daemon/: saild — the server (sessions, handlers), the tick loop, the clocks.
set(_sail_daemon_deps sail_storage sail_protocol sail_sim sail_audio sail_util spdlog::spdlog Boost::headers Threads::Threads
    nlohmann_json::nlohmann_json)
# The journal payload codec is its own small library so that its test does not
# need the server (Asio) objects.
sail_library(sail_input_codec SOURCES input_codec.cc DEPS sail_util nlohmann_json::nlohmann_json)
sail_library(sail_daemon
  SOURCES tick_loop.cc tick_loop_snapshot.cc telemetry_ring.cc idempotency.cc session.cc server.cc handlers.cc notify.cc
  DEPS sail_input_codec ${_sail_daemon_deps})
# GCC 12 reports -Wnull-dereference inside inlined Boost.Asio internals
# (scheduler.ipp) and libstdc++ construct helpers; not our code, so off here.
target_compile_options(sail_daemon PRIVATE -Wno-null-dereference)
if(TARGET PkgConfig::SYSTEMD)
  target_link_libraries(sail_daemon PUBLIC PkgConfig::SYSTEMD)
  target_compile_definitions(sail_daemon PRIVATE SAIL_HAVE_SYSTEMD=1)
endif()

# saild needs the real agent (engine/agent: sail_agent).
if(TARGET sail_agent)
  add_executable(saild main.cc)
  target_link_libraries(saild PRIVATE sail_daemon sail_agent sail_storage_live CLI11::CLI11)
  target_compile_definitions(saild PRIVATE SAIL_VERSION="${PROJECT_VERSION}")
  sail_warnings(saild)
  target_compile_options(saild PRIVATE -Wno-null-dereference)
else()
  message(STATUS "saild: engine/agent (sail_agent) not built yet; saild is skipped")
endif()
