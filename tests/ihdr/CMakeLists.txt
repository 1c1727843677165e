sail_test(ihdr_brute_force_test SOURCES brute_force_test.cc DEPS sail_ihdr)
sail_test(ihdr_test SOURCES ihdr_test.cc DEPS sail_ihdr)
