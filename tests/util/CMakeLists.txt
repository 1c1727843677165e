sail_test(util_test SOURCES status_test.cc hash_test.cc DEPS sail_util)
