sail_test(ihdr_brute_force_test SOURCES brute_force_test.cc DEPS sail_ihdr)
sail_test(ihdr_test SOURCES ihdr_test.cc DEPS sail_ihdr)
# Runs the real binary; gtest_main is linked by sail_test but this file has its own main().
sail_test(ihdr_cli_test SOURCES sail_ihdr_cli_test.cc DEPS sail_ihdr ARGS $<TARGET_FILE:sail-ihdr>)
add_dependencies(ihdr_cli_test sail-ihdr)
sail_test(ihdr_irrelevant_dims_test SOURCES irrelevant_dims_test.cc DEPS sail_ihdr)
sail_test(ihdr_layout_test SOURCES layout_test.cc DEPS sail_ihdr)
sail_test(ihdr_work_counters_test SOURCES work_counters_test.cc DEPS sail_ihdr)
sail_test(ihdr_row_sketch_test SOURCES row_sketch_test.cc DEPS sail_ihdr)
