#!/usr/bin/env bash
# The cost / quality frontier of IHDR's answer rules on speech (docs/ihdr.md,
# "Shortfalls", session 17): for each primary-region budget and backtracking
# budget, learn+retrieve p50 at 1e4 and 1e6 prototypes, their ratio and the
# NMSE, each from its own ihdr_bench run (the tree is the same in every run:
# Learn uses neither the region nor backtracking), pinned to one core.
#
#   bash bench/ihdr/frontier.sh OUT_DIR [CORE]
#
# Writes OUT_DIR/<rule>.json (ihdr_bench's) and OUT_DIR/frontier.md, and adds
# an untimed exact-NN reference run (OUT_DIR/exact.json). Needs the release
# build (scripts/build.sh release). About 15 minutes on the reference machine.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:?usage: frontier.sh OUT_DIR [CORE]}
core=${2:-0}
bench=build/release/bench/ihdr/ihdr_bench
[ -x "$bench" ] || { echo "frontier.sh: $bench not built (scripts/build.sh release)" >&2; exit 2; }
mkdir -p "$out"
# name, IHDR_REGION (levels,budget,margin), IHDR_BACKTRACK (leaves)
rules=(
  "leaf 1,0,0.1 0"
  "bt1 1,0,0.1 1"
  "bt2 1,0,0.1 2"
  "region 1,192,0.1 0"
  "r96bt2 1,96,0.1 2"
  "r192bt2 1,192,0.1 2"
  "default 1,192,0.1 4"
  "r192bt8 1,192,0.1 8"
  "r192bt16 1,192,0.1 16"
)
for rule in "${rules[@]}"; do
  read -r name region bt <<<"$rule"
  echo "frontier.sh: $name (IHDR_REGION=$region IHDR_BACKTRACK=$bt)" >&2
  IHDR_REGION="$region" IHDR_BACKTRACK="$bt" OMP_NUM_THREADS=1 taskset -c "$core" "$bench" --datasets speech \
    --methods ihdr --sizes 10000,1000000 --exact false --json "$out/$name.json" >"$out/$name.log" 2>&1 ||
    { echo "frontier.sh: the $name run failed; see $out/$name.log" >&2; exit 1; }
done
echo "frontier.sh: exact NN reference" >&2
OMP_NUM_THREADS=1 taskset -c "$core" "$bench" --datasets speech --methods ihdr --sizes 10000,1000000 --exact true \
  --json "$out/exact.json" >"$out/exact.log" 2>&1 || { echo "frontier.sh: the exact run failed; see $out/exact.log" >&2; exit 1; }
python3 - "$out" "${rules[@]}" <<'EOF'
import json, sys
out, rules = sys.argv[1], sys.argv[2:]
def load(name):
    return json.load(open(f"{out}/{name}.json"))["results"]
lines = ["| rule | region budget | backtrack leaves | p50 µs 1e4 | p50 µs 1e6 | ratio | NMSE 1e4 | NMSE 1e6 | accuracy 1e4 / 1e6 |",
         "|---|---|---|---|---|---|---|---|---|"]
for rule in rules:
    name, region, bt = rule.split()
    rs = [r for r in load(name) if r["method"] == "ihdr"]
    a, b = rs[0], rs[-1]
    lines.append(f"| {name} | {region.split(',')[1]} | {bt} | {a['learn_retrieve_us_p50']:.1f} | {b['learn_retrieve_us_p50']:.1f} | "
                 f"{b['learn_retrieve_us_p50'] / a['learn_retrieve_us_p50']:.2f}× | {a['nmse']:.3f} | {b['nmse']:.3f} | "
                 f"{a['accuracy']:.3f} / {b['accuracy']:.3f} |")
ex = [r for r in load("exact") if r["method"] == "exact_nn"]
if len(ex) >= 2:
    lines.append(f"| exact NN (untimed) | | | | | | {ex[0]['nmse']:.3f} | {ex[-1]['nmse']:.3f} | "
                 f"{ex[0]['accuracy']:.3f} / {ex[-1]['accuracy']:.3f} |")
open(f"{out}/frontier.md", "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
EOF
