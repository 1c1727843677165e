#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds the Release and the
# ASan+UBSan configurations, and runs every ctest test in both.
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
