# speech_probe: the basic-skill curriculum in process on engine::Agent, with a
# per-tick CSV (docs/agent.md "Speech").
add_executable(speech_probe speech_probe.cc)
target_link_libraries(speech_probe PRIVATE sail_agent sail_audio sail_teacher CLI11::CLI11)
sail_warnings(speech_probe)
