# The daemon's tick loop runs the real agent (no mock agent).
if(TARGET sail_agent)
  sail_test(tick_loop_test SOURCES tick_loop_test.cc DEPS sail_daemon sail_agent)
else()
  sail_register_test_source(${CMAKE_CURRENT_SOURCE_DIR}/tick_loop_test.cc)
  message(STATUS "tests/daemon: sail_agent not built yet; tick_loop_test skipped")
endif()
sail_test(input_codec_test SOURCES input_codec_test.cc DEPS sail_input_codec)
