# sail_sim: the simulated planar arm and the OpenCV pictures (timeline, arm).
sail_library(sail_sim
  SOURCES arm.cc plot.cc
  DEPS sail_util opencv_core opencv_imgproc opencv_imgcodecs)
