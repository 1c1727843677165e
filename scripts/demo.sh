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

echo "== teaching: basic skills one..four -> actions 1..4, then 'start' -> 1,2,3,4 (the flower)"
echo "   (the session-16 transfer set, bench/teach/sets.sh and docs/agent.md \"Session 16\": the agent's"
echo "    defaults do not transfer on speech, docs/experiments.md §2)"
saild=build/release/daemon/saild
source bench/teach/sets.sh
"$bin" corpus synth --out "$out/teach-corpus" --speakers 1 --reps 6 --words one,two,three,four,start --seed 1
mem="$out/memory"
"$saild" --memory "$mem" --clock stepped "${s16_saild[@]}" 2>"$out/saild.log" &
saild_pid=$!
trap 'kill -TERM $saild_pid 2>/dev/null || true' EXIT
for _ in $(seq 100); do [ -S "$mem/saild.sock" ] && break; sleep 0.1; done
"$bin" --socket "$mem/saild.sock" teach --corpus "$out/teach-corpus" \
  --basic one=1,two=2,three=3,four=4 --composite start=one+two+three+four \
  --train-reps 0,1,2 --test-reps 3,4,5 --basic-epochs 1 --transfer-epochs "${SAIL_DEMO_EPOCHS:-12}" --seed 1 \
  "${s16_teach[@]}" --plot-dir "$out/figures" --json >"$out/teach.json"
kill -TERM "$saild_pid"; wait "$saild_pid" || true; trap - EXIT
echo
echo "== results (docs/experiments.md explains each figure)"
jq -r '"basic skills: accuracy \(.basic.accuracy * 100 | round / 100)  false fires \(.basic.false_fires)  per label \(.basic.per_label | map_values(. * 100 | round / 100) | tostring)"' "$out/teach.json"
printf '%-16s %s\n' "transfer epoch" "C.R.1  C.R.2  C.R.3  C.R.4"
jq -r '.transfer.epochs[] | "\(.epoch)\t\(.cr|map(. * 100 | round / 100 | tostring)|join("   "))"' "$out/teach.json" |
  while IFS=$'\t' read -r e cr; do printf '%-16s %s\n' "$e" "$cr"; done
jq -r '"\(.ticks) ticks (\(.ticks * 200 / 11025 | floor) s of agent time) in \(.wall_seconds|floor) s: \(.realtime_factor|floor)x real time"' "$out/teach.json"
echo "figures: $(ls "$out/figures" | tr '\n' ' ')(in $out/figures)"
