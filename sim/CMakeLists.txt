# sail_sim: the simulated planar arm and the OpenCV pictures (timeline, arm).
sail_library(sail_sim
  SOURCES arm.cc plot.cc
  DEPS sail_util opencv_core opencv_imgproc opencv_imgcodecs)
# sail_teacher: the AudioTeacher's corpus index, curriculum spec, scoring and
# rate chart (sim/teacher.h); the protocol loop is client/cmd_teach.cc.
sail_library(sail_teacher
  SOURCES teacher.cc
  DEPS sail_util opencv_core opencv_imgproc opencv_imgcodecs)
