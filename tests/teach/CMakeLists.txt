# The AudioTeacher: its pure parts (sim/teacher.h), and an end-to-end run of
# `sailctl teach` against the real saild on the built-in corpus.
sail_test(teacher_test SOURCES teacher_test.cc DEPS sail_teacher)
if(TARGET saild AND TARGET sail_daemon_harness)
  sail_test(teach_e2e_test SOURCES teach_e2e_test.cc DEPS sail_daemon_harness LABELS integration
            ARGS --gtest_filter=-*TransferOnTheBuiltInCorpus*)
  add_dependencies(teach_e2e_test saild sailctl)
  # KNOWN FAILURE, kept visible: task transfer on speech ("start" -> 1,2,...)
  # does not work yet (docs/agent.md "Speech"); scripts/test.sh reports it
  # without gating CI on it.
  add_test(NAME teach_transfer_test COMMAND teach_e2e_test --gtest_filter=*TransferOnTheBuiltInCorpus*)
  set_tests_properties(teach_transfer_test PROPERTIES LABELS "integration;known_failure"
    ENVIRONMENT "SAIL_SOURCE_DIR=${CMAKE_SOURCE_DIR};SAIL_BINARY_DIR=${CMAKE_BINARY_DIR};ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
else()
  sail_register_test_source(${CMAKE_CURRENT_SOURCE_DIR}/teach_e2e_test.cc)
endif()
