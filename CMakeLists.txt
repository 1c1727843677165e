cmake_minimum_required(VERSION 3.25)
project(sail VERSION 0.1.0 LANGUAGES C CXX)

# sail: a developmental learning agent (Zhang & Weng 2007) as a daemon + client.
# Layers (each a folder and a static library, lower ones know nothing of upper ones):
#   util -> audio -> engine -> storage -> protocol -> daemon / client, sim on top.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()

option(SAIL_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(SAIL_WERROR "Treat warnings as errors" ON)
option(SAIL_BUILD_BENCH "Build benchmarks in bench/" ON)
option(SAIL_BUILD_FUZZ "Build libFuzzer targets (needs clang)" OFF)

# The protocol version is defined once, here, and sent in the daemon's greeting.
set(SAIL_PROTOCOL_VERSION 1)

include(cmake/SailWarnings.cmake)
include(cmake/SailTests.cmake)

if(SAIL_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
  add_compile_definitions(SAIL_SANITIZED=1)
endif()

# --- Dependencies: Debian packages only (scripts/install-deps.sh) -----------------
find_package(PkgConfig REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(SQLite3 REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(CLI11 REQUIRED)
find_package(spdlog REQUIRED)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
pkg_check_modules(SNDFILE REQUIRED IMPORTED_TARGET sndfile)
pkg_check_modules(SAMPLERATE REQUIRED IMPORTED_TARGET samplerate)
pkg_check_modules(SYSTEMD IMPORTED_TARGET libsystemd)
if(SAIL_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  find_package(OpenMP REQUIRED)  # faiss-targets.cmake links OpenMP::OpenMP_CXX
  find_package(faiss REQUIRED)
endif()

include_directories(${CMAKE_SOURCE_DIR})
include_directories(SYSTEM ${OpenCV_INCLUDE_DIRS})

enable_testing()

# Each layer folder builds when it has a CMakeLists.txt (layers land one issue at a time).
foreach(dir util audio engine storage protocol sim daemon client tools tests)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
if(SAIL_BUILD_BENCH AND EXISTS ${CMAKE_SOURCE_DIR}/bench/CMakeLists.txt)
  add_subdirectory(bench)
endif()

sail_check_all_tests_registered()
