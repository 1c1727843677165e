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

# Daemon commands and the protocol client (issue 5).
target_sources(sailctl PRIVATE
  connection.cc daemon_command.cc
  cmd_status.cc cmd_say.cc cmd_teacher.cc cmd_watch.cc cmd_plot.cc cmd_snapshot.cc)
target_link_libraries(sailctl PRIVATE sail_protocol PkgConfig::SNDFILE)
# The protocol client as a library, for tests and benchmarks.
sail_library(sail_client_connection SOURCES connection.cc DEPS sail_protocol sail_util)
# The AudioTeacher (issue 7): sailctl teach.
target_sources(sailctl PRIVATE cmd_teach.cc)
target_link_libraries(sailctl PRIVATE sail_teacher)
