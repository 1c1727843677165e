# Every test file (tests/**/*_test.cc) must be registered with ctest through
# sail_test(); sail_check_all_tests_registered() fails the configure step otherwise.
define_property(GLOBAL PROPERTY SAIL_TEST_SOURCES BRIEF_DOCS "registered test sources" FULL_DOCS "x")

# sail_test(NAME SOURCES... DEPS... [LABELS...] [ARGS...])
# Builds a gtest binary and registers it with ctest (one ctest entry per binary).
function(sail_test name)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS;LABELS;ARGS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  target_link_libraries(${name} PRIVATE ${A_DEPS} GTest::gtest GTest::gtest_main GTest::gmock)
  sail_warnings(${name})
  add_test(NAME ${name} COMMAND ${name} ${A_ARGS})
  set_tests_properties(${name} PROPERTIES
    ENVIRONMENT "SAIL_SOURCE_DIR=${CMAKE_SOURCE_DIR};SAIL_BINARY_DIR=${CMAKE_BINARY_DIR};ASAN_OPTIONS=detect_leaks=1:abort_on_error=1;UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  if(A_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${A_LABELS}")
  endif()
  foreach(src ${A_SOURCES})
    get_filename_component(abs ${src} ABSOLUTE)
    set_property(GLOBAL APPEND PROPERTY SAIL_TEST_SOURCES ${abs})
  endforeach()
endfunction()

# Registers a test source that is run by a non-gtest command (e.g. a script).
function(sail_register_test_source src)
  get_filename_component(abs ${src} ABSOLUTE)
  set_property(GLOBAL APPEND PROPERTY SAIL_TEST_SOURCES ${abs})
endfunction()

function(sail_check_all_tests_registered)
  file(GLOB_RECURSE all_tests ${CMAKE_SOURCE_DIR}/tests/*_test.cc ${CMAKE_SOURCE_DIR}/tests/*_test.py ${CMAKE_SOURCE_DIR}/tests/*_test.sh)
  get_property(registered GLOBAL PROPERTY SAIL_TEST_SOURCES)
  foreach(t ${all_tests})
    list(FIND registered ${t} idx)
    if(idx EQUAL -1)
      message(FATAL_ERROR "test file not registered with ctest: ${t}")
    endif()
  endforeach()
endfunction()
