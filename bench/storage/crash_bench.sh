#!/usr/bin/env bash
# The crash-recovery benchmark (issue 6 item 1): the real saild killed -9 at
# 1000 random moments of a scripted stepped session (with snapshots on a timer
# and on request, --keep 3, a small journal segment size), re-sending what was
# not acknowledged; after every restart and at the end (tick, state_hash) must
# equal the uninterrupted run's. One command:
#   bash bench/storage/crash_bench.sh [BUILD_DIR] [KILLS]
# (BUILD_DIR default build/release, KILLS default 1000). It builds what it needs.
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build/release}
kills=${2:-1000}
SAIL_BUILD_DIR=$build SAIL_JOBS=${SAIL_JOBS:-2} bash scripts/build.sh release saild crash_recovery_test >/dev/null
start=$(date +%s)
SAIL_BINARY_DIR=$build SAIL_CRASH_KILLS=$kills "$build/tests/integration/crash_recovery_test" | grep -E '\[ info \]|OK|FAILED|Failure' 
echo "crash_bench: $kills kills, $(( $(date +%s) - start )) s wall"
