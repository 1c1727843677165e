#!/usr/bin/env bash
# The demo: installs what is missing, builds, then shows what sail can do today.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
bash scripts/build.sh release
out=${SAIL_DEMO_DIR:-build/demo}
rm -rf "$out"; mkdir -p "$out"
bin=build/release/client/sailctl
echo "== synthesizing a small corpus with espeak-ng"
"$bin" corpus synth --out "$out/corpus" --speakers 3 --reps 3 --seed 1
echo "== features summary"
"$bin" corpus summary "$out/corpus"
