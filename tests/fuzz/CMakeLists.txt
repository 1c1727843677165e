# The protocol parser's fuzz target.
#  - Always: fuzz_corpus_test replays tests/fuzz/corpus/protocol through the
#    entry point (gcc; ASan in the asan configuration).
#  - SAIL_BUILD_FUZZ=ON with clang: protocol_fuzzer, a libFuzzer binary
#    (-fsanitize=fuzzer,address,undefined). CI runs it for a bounded time:
#      protocol_fuzzer -max_total_time=60 NEW_DIR tests/fuzz/corpus/protocol
sail_test(fuzz_corpus_test SOURCES fuzz_corpus_test.cc protocol_fuzzer.cc DEPS sail_protocol)

if(SAIL_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SAIL_BUILD_FUZZ needs clang (CXX=clang++)")
  endif()
  add_executable(protocol_fuzzer protocol_fuzzer.cc
    ${CMAKE_SOURCE_DIR}/protocol/frame.cc ${CMAKE_SOURCE_DIR}/protocol/message.cc
    ${CMAKE_SOURCE_DIR}/protocol/commands.cc ${CMAKE_SOURCE_DIR}/protocol/wire_error.cc
    ${CMAKE_SOURCE_DIR}/util/status.cc)
  target_compile_definitions(protocol_fuzzer PRIVATE SAIL_PROTOCOL_VERSION=${SAIL_PROTOCOL_VERSION})
  target_compile_options(protocol_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -g -O1)
  target_link_options(protocol_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(protocol_fuzzer PRIVATE nlohmann_json::nlohmann_json)
endif()
