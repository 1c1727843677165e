pkg_check_modules(XXHASH REQUIRED IMPORTED_TARGET libxxhash)
sail_library(sail_util
  SOURCES status.cc hash.cc env.cc
  DEPS PkgConfig::XXHASH Threads::Threads)
