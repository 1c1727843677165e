# client/: sailctl. One source per command (client/cmd_<name>.cc); append new
# command files and their libraries to the two lists below.
add_executable(sailctl
  sailctl.cc
  cmd_features.cc
  cmd_corpus.cc
)
target_link_libraries(sailctl PRIVATE
  sail_audio
  sail_util
  CLI11::CLI11
  nlohmann_json::nlohmann_json
)
sail_warnings(sailctl)
