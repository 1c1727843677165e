sail_test(ihdr_brute_force_test SOURCES brute_force_test.cc DEPS sail_ihdr)
