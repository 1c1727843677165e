#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds the Release and the
# ASan+UBSan configurations, runs every ctest test in both, then fuzzes the
# protocol parser for a bounded time (libFuzzer, clang, ASan+UBSan).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
jobs=${SAIL_JOBS:-$(nproc)}
bash scripts/build.sh release
bash scripts/build.sh asan
echo "== ctest: release"
ctest --test-dir build/release --output-on-failure -j "$jobs"
echo "== ctest: asan+ubsan"
ctest --test-dir build/asan --output-on-failure -j "$jobs" -LE no_asan
echo "== fuzz: protocol parser (${SAIL_FUZZ_SECONDS:-60} s)"
CC=clang CXX=clang++ cmake -S . -B build/fuzz -G Ninja -DSAIL_BUILD_FUZZ=ON -DSAIL_BUILD_BENCH=OFF \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build build/fuzz -j "$jobs" --target protocol_fuzzer
fuzz_out=$(mktemp -d)
trap 'rm -rf "$fuzz_out"' EXIT
build/fuzz/tests/fuzz/protocol_fuzzer -max_total_time="${SAIL_FUZZ_SECONDS:-60}" -rss_limit_mb=2048 \
  "$fuzz_out" tests/fuzz/corpus/protocol
echo "fuzz: no crash, no leak"
