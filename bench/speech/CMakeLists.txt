# speech_probe: the basic-skill curriculum in process on engine::Agent, with a
# per-tick CSV (docs/agent.md "Speech").
add_executable(speech_probe speech_probe.cc)
target_link_libraries(speech_probe PRIVATE sail_agent sail_audio sail_teacher CLI11::CLI11)
sail_warnings(speech_probe)

# context_nn: exact 1-NN separability of two words' audio contexts, without the
# agent (docs/agent.md "Session 14").
add_executable(context_nn context_nn.cc)
target_link_libraries(context_nn PRIVATE sail_agent sail_audio CLI11::CLI11)
sail_warnings(context_nn)
