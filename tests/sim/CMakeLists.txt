sail_test(arm_test SOURCES arm_test.cc DEPS sail_sim)
