# The AudioTeacher: its pure parts (sim/teacher.h), and an end-to-end run of
# `sailctl teach` against the real saild on the built-in corpus.
sail_test(teacher_test SOURCES teacher_test.cc DEPS sail_teacher)
if(TARGET saild AND TARGET sail_daemon_harness)
  sail_test(teach_e2e_test SOURCES teach_e2e_test.cc DEPS sail_daemon_harness LABELS integration)
  add_dependencies(teach_e2e_test saild sailctl)
else()
  sail_register_test_source(${CMAKE_CURRENT_SOURCE_DIR}/teach_e2e_test.cc)
endif()
