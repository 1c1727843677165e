# Tests of the developmental agent (engine/agent), on synthetic sensory streams.
sail_test(agent_skill_test SOURCES skill_test.cc DEPS sail_agent)
sail_test(agent_extinction_test SOURCES extinction_test.cc DEPS sail_agent)
sail_test(agent_puq_test SOURCES puq_test.cc DEPS sail_agent)
sail_test(agent_core_test SOURCES core_test.cc DEPS sail_agent)
sail_test(agent_api_test SOURCES agent_test.cc DEPS sail_agent)
sail_test(agent_state_test SOURCES state_test.cc DEPS sail_agent)
sail_test(agent_lookahead_test SOURCES lookahead_test.cc DEPS sail_agent)
