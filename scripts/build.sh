#!/usr/bin/env bash
# Configures and builds one configuration: scripts/build.sh release|asan [targets...]
#   release -> build/release (Release, -O2, benchmarks)
#   asan    -> build/asan    (AddressSanitizer + UBSan at -O1 -g1, no benchmarks)
# SAIL_BUILD_DIR overrides the build folder (several builds side by side).
set -euo pipefail
cd "$(dirname "$0")/.."
cfg=${1:-release}; shift || true
jobs=${SAIL_JOBS:-$(nproc)}
case "$cfg" in
  release) args=(-DCMAKE_BUILD_TYPE=Release) ;;
  # -O1 -g1: the sanitizers' recommended level, with line tables for their
  # stack traces. At RelWithDebInfo's -O2 -g the instrumented build took ~2.4x
  # as long (daemon/main.cc: 189 s against 80 s), and the suite's wall time
  # is mostly this build.
  asan)    args=(-DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG"
                 "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" -DSAIL_SANITIZE=ON -DSAIL_BUILD_BENCH=OFF) ;;
  *) echo "build.sh: unknown configuration '$cfg' (release|asan)" >&2; exit 2 ;;
esac
dir=${SAIL_BUILD_DIR:-build/$cfg}
cmake -S . -B "$dir" -G Ninja "${args[@]}" >/dev/null
if [ $# -gt 0 ]; then
  cmake --build "$dir" -j "$jobs" --target "$@"
else
  cmake --build "$dir" -j "$jobs"
fi
