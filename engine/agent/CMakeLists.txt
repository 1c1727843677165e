# sail_agent: the developmental agent (cognitive mapping, PUQ, value system,
# intermodal attention, two levels) and the audio-facing Agent API.
sail_library(sail_agent
  SOURCES primed.cc puq.cc attention.cc lbe.cc core.cc params.cc regate.cc agent.cc
  DEPS sail_ihdr sail_audio sail_util)
