sail_test(protocol_test SOURCES protocol_test.cc DEPS sail_protocol)
