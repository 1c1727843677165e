# sail_protocol: framing, messages, the command table, the wire error model.
sail_library(sail_protocol
  SOURCES frame.cc message.cc commands.cc wire_error.cc
  DEPS sail_util nlohmann_json::nlohmann_json)
target_compile_definitions(sail_protocol PUBLIC SAIL_PROTOCOL_VERSION=${SAIL_PROTOCOL_VERSION})
