#!/usr/bin/env bash
# The whole test suite: installs what is missing, builds the Release and the
# ASan+UBSan configurations, fuzzes the protocol parser for a bounded time
# (libFuzzer, clang, ASan+UBSan), reports the known failures, then runs every
# other ctest test in both configurations (these gate: any failure fails).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
jobs=${SAIL_JOBS:-$(nproc)}
bash scripts/build.sh release
bash scripts/build.sh asan

echo "== fuzz: protocol parser (${SAIL_FUZZ_SECONDS:-60} s)"
CC=clang CXX=clang++ cmake -S . -B build/fuzz -G Ninja -DSAIL_BUILD_FUZZ=ON -DSAIL_BUILD_BENCH=OFF \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build build/fuzz -j "$jobs" --target protocol_fuzzer
fuzz_out=$(mktemp -d)
trap 'rm -rf "$fuzz_out"' EXIT
build/fuzz/tests/fuzz/protocol_fuzzer -max_total_time="${SAIL_FUZZ_SECONDS:-60}" -rss_limit_mb=2048 \
  "$fuzz_out" tests/fuzz/corpus/protocol
echo "fuzz: no crash, no leak"

# Tests labelled known_failure are real tests of behaviour the code does not
# reach; each names its gap in docs/ (today teach_transfer_test: the agent's
# defaults do not transfer on speech, docs/agent.md "Speech"; the transfer sets
# do, teach_e2e_test). They run and are shown, but do not gate.
echo "== known failures (reported, not gating)"
if ctest --test-dir build/release --output-on-failure -L known_failure >build/known_failures.log 2>&1; then
  echo "known failures now pass: remove their known_failure label"
else
  grep -E "performance|Failure|FAILED" build/known_failures.log || true
fi

echo "== ctest: release"
ctest --test-dir build/release --output-on-failure -j "$jobs" -LE known_failure
echo "== ctest: asan+ubsan"
ctest --test-dir build/asan --output-on-failure -j "$jobs" -LE "no_asan|known_failure"
