# sail_ihdr: IHDR, the brute-force regressor, and their memory-mapped arenas.
sail_library(sail_ihdr
  SOURCES file.cc arena.cc model_config.cc brute_force.cc ihdr.cc open_regressor.cc row_sketch.cc
  DEPS sail_util Eigen3::Eigen)
# The arena kernels are the hot path: let Eigen use AVX2/FMA on this target only.
# EIGEN_MAX_ALIGN_BYTES=16 keeps Eigen's allocation ABI identical to the rest of
# the build (no dynamic Eigen objects cross this library's interface anyway).
target_compile_options(sail_ihdr PRIVATE -mavx2 -mfma)
target_compile_definitions(sail_ihdr PRIVATE EIGEN_MAX_ALIGN_BYTES=16 EIGEN_MAX_STATIC_ALIGN_BYTES=16)
