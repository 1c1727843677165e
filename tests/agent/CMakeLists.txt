# Tests of the developmental agent (engine/agent), on synthetic sensory streams.
sail_test(agent_skill_test SOURCES skill_test.cc DEPS sail_agent)
sail_test(agent_extinction_test SOURCES extinction_test.cc DEPS sail_agent)
