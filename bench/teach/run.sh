#!/usr/bin/env bash
# The paper's experiments through `sailctl teach` against a fresh stepped saild
# each (docs/experiments.md). One command per experiment:
#   bash bench/teach/run.sh basic|transfer20|chain20|table1-synth|table1-fsdd|unseen|ablations|extinction [OUT]
# Env: SAIL_BIN (default build/release), SAIL_FSDD (default /work/shared/fsdd/recordings),
#      SEEDS (transfer20, chain20: default 20; extinction, default 3), EPOCHS (table1, default 20;
#      chain20, default 40), SET=session6|session7|session8|session10|session12|session15|session16
#      (table1-*, unseen, ablations: that transfer set below instead of the defaults; chain20
#      always uses one, session16 unless SET names another), TEACH_ARGS / SAILD_ARGS (extra flags, split on
#      spaces, appended to every run's sailctl teach / saild flags, e.g. TEACH_ARGS="--seed 2";
#      a single-value flag the experiment already passes is refused as repeated: --seed works
#      only for chain20, table1-* and unseen).
# Writes OUT/<experiment>/*.json and prints a table.
set -euo pipefail
cd "$(dirname "$0")/../.."
exp=${1:?usage: run.sh basic|transfer20|chain20|table1-synth|table1-fsdd|unseen|ablations|extinction [OUT]}
out=${2:-build/experiments}/$exp
bin=${SAIL_BIN:-build/release}
saild=$bin/daemon/saild
sailctl=$bin/client/sailctl
fsdd=${SAIL_FSDD:-/work/shared/fsdd/recordings}
mkdir -p "$out"
corpus_dir=${2:-build/experiments}/corpus

# synth NAME ARGS...: a built-in corpus, made once.
synth() {
  local name=$1; shift
  if [ ! -f "$corpus_dir/$name/utterances.tsv" ]; then
    "$sailctl" corpus synth --out "$corpus_dir/$name" "$@" >&2
  fi
  echo "$corpus_dir/$name"
}

# teach RESULT.json [saild flags --] teach flags...: one run on a fresh daemon.
# shellcheck disable=SC2086  # TEACH_ARGS / SAILD_ARGS are word lists
teach() {
  local result=$1; shift
  local dflags=()
  while [ $# -gt 0 ] && [ "$1" != "--" ]; do dflags+=("$1"); shift; done
  shift
  local mem; mem=$(mktemp -d)
  "$saild" --memory "$mem/m" --clock stepped "${dflags[@]}" ${SAILD_ARGS:-} 2>"$mem/saild.log" &
  local pid=$!
  for _ in $(seq 100); do [ -S "$mem/m/saild.sock" ] && break; sleep 0.1; done
  if ! "$sailctl" --socket "$mem/m/saild.sock" teach "$@" ${TEACH_ARGS:-} --json >"$result"; then
    echo "teach failed; saild log:" >&2; tail -5 "$mem/saild.log" >&2
  fi
  kill -TERM "$pid"; wait "$pid" || true
  rm -rf "$mem"
}

# The transfer sets (s6_saild, s6_teach, ... s16_teach).
source bench/teach/sets.sh  # (the cwd is the repository root)
set_saild=(); set_teach=()
case "${SET:-}" in
  "") ;;
  session6) set_saild=("${s6_saild[@]}"); set_teach=("${s6_teach[@]}") ;;
  session7) set_saild=("${s7_saild[@]}"); set_teach=("${s7_teach[@]}") ;;
  session8) set_saild=("${s8_saild[@]}"); set_teach=("${s8_teach[@]}") ;;
  session10) set_saild=("${s10_saild[@]}"); set_teach=("${s10_teach[@]}") ;;
  session12) set_saild=("${s12_saild[@]}"); set_teach=("${s12_teach[@]}") ;;
  session15) set_saild=("${s15_saild[@]}"); set_teach=("${s15_teach[@]}") ;;
  session16) set_saild=("${s16_saild[@]}"); set_teach=("${s16_teach[@]}") ;;
  *) echo "run.sh: unknown SET '${SET}' (known: session6, session7, session8, session10, session12, session15, session16)" >&2; exit 2 ;;
esac
# chain20 uses a transfer set always: the one named, else session 16's.
chain_saild=("${s16_saild[@]}"); chain_teach=("${s16_teach[@]}")
if [ -n "${SET:-}" ]; then chain_saild=("${set_saild[@]}"); chain_teach=("${set_teach[@]}"); fi

words=one,two,three,four,start
basic4=one=1,two=2,three=3,four=4
case "$exp" in
  basic)
    c=$(synth s1 --speakers 1 --reps 8 --words $words --seed 1)
    teach "$out/basic.json" -- --corpus "$c" --basic $basic4 --train-reps 0,1,2 --test-reps 3,4,5,6,7 \
      --basic-epochs 1 --silence-test 60 --plot-dir "$out/plots"
    jq -r '"basic accuracy \(.basic.accuracy) per label \(.basic.per_label) false fires \(.basic.false_fires) rtf \(.realtime_factor)"' "$out/basic.json"
    ;;
  transfer20)
    c=$(synth s1 --speakers 1 --reps 8 --words $words --seed 1)
    n=${SEEDS:-20}; full=0
    printf '%-5s %-8s %s\n' seed basic "C.R.1..4 per transfer epoch"
    for s in $(seq 1 "$n"); do
      teach "$out/seed$s.json" -- --corpus "$c" --basic $basic4 --composite start=one+two+three+four \
        --train-reps 0,1,2 --test-reps 3,4,5,6,7 --transfer-epochs "${EPOCHS:-3}" --seed "$s" --silence-test 10
      printf '%-5s %-8s %s\n' "$s" "$(jq .basic.accuracy "$out/seed$s.json")" \
        "$(jq -c '[.transfer.epochs[].cr]' "$out/seed$s.json")"
      if [ "$(jq '.transfer.epochs[-1].cr[3] >= 0.999' "$out/seed$s.json")" = true ]; then full=$((full + 1)); fi
    done
    echo "whole chain (C.R.4 = 1 in the last epoch) in $full of $n runs"
    ;;
  chain20)
    # Issue 7 item 2 with a transfer set (session 16's unless SET names one): 20 independent runs, each on its
    # own one-speaker corpus (seed S) and a fresh daemon.
    n=${SEEDS:-20}; full=0; trials=0
    printf '%-5s %-8s %-8s %s\n' seed basic assisted "C.R.1..4 in the last transfer epoch (3 test trials)"
    for s in $(seq 1 "$n"); do
      c=$(synth "chain-s$s" --speakers 1 --reps 6 --words $words --seed "$s")
      teach "$out/seed$s.json" "${chain_saild[@]}" -- --corpus "$c" --basic $basic4 --composite start=one+two+three+four \
        --train-reps 0,1,2 --test-reps 3,4,5 --transfer-epochs "${EPOCHS:-40}" "${chain_teach[@]}" --silence-test 10
      printf '%-5s %-8s %-8s %s\n' "$s" "$(jq .basic.accuracy "$out/seed$s.json")" \
        "$(jq '.transfer.epochs[-1].assisted' "$out/seed$s.json")" \
        "$(jq -c '.transfer.epochs[-1].cr | map(. * 100 | round / 100)' "$out/seed$s.json")"
      if [ "$(jq '.transfer.epochs[-1].cr[3] >= 0.999' "$out/seed$s.json" || true)" = true ]; then full=$((full + 1)); fi
      trials=$((trials + $(jq '.transfer.epochs[-1].cr[3] * 3 | round' "$out/seed$s.json" 2>/dev/null || echo 0)))
    done
    echo "whole chain in all 3 test trials of the last epoch: $full of $n runs; in $trials of $((3 * n)) test trials"
    ;;
  table1-synth)
    c=$(synth s20 --speakers 20 --reps 5 --words one,two,start --seed 1)
    teach "$out/table1.json" "${set_saild[@]}" -- --corpus "$c" --basic one=1,two=2 --composite start=one+two \
      --train-reps 0,1,2 --test-reps 3,4 --transfer-epochs "${EPOCHS:-20}" --plot-dir "$out/plots" "${set_teach[@]}"
    ;;
  table1-fsdd)
    teach "$out/table1.json" "${set_saild[@]}" -- --corpus "$fsdd" --basic 1=1,2=2 --composite 9=1+2 \
      --train-reps 5,6,7 --test-reps 0,1 --transfer-epochs "${EPOCHS:-20}" --plot-dir "$out/plots" "${set_teach[@]}"
    ;;
  unseen)
    c=$(synth s24 --speakers 24 --reps 5 --words one,two,start --seed 1)
    teach "$out/unseen.json" "${set_saild[@]}" -- --corpus "$c" --basic one=1,two=2 --composite start=one+two \
      --test-speakers s21,s22,s23,s24 --train-reps 0,1,2 --test-reps 0,1,2,3,4 --transfer-epochs "${EPOCHS:-5}" \
      "${set_teach[@]}"
    ;;
  ablations)
    c=$(synth s1 --speakers 1 --reps 8 --words $words --seed 1)
    for ab in none ptree attention level2 ihdr; do
      fl=(); [ "$ab" = none ] || fl=(--ablate "$ab")
      if [ -n "${SET:-}" ]; then
        teach "$out/$ab.json" "${fl[@]}" "${set_saild[@]}" -- --corpus "$c" --basic $basic4 \
          --composite start=one+two+three+four --train-reps 0,1,2 --test-reps 3,4,5,6,7 \
          --transfer-epochs "${EPOCHS:-40}" --seed 1 --silence-test 10 "${set_teach[@]}"
      else
        teach "$out/$ab.json" "${fl[@]}" -- --corpus "$c" --basic one=1,two=2 --composite start=one+two \
          --train-reps 0,1,2 --test-reps 3,4,5,6,7 --transfer-epochs 3 --seed 1 --silence-test 10
      fi
    done
    ;;
  extinction)
    # Paper Fig. 21: "one" -> 1 learned (3 reps), then "one" alone; punished
    # (-1, 5 ticks into each action) or never rewarded (0), two-level and
    # single-level (--ablate level2) agent, one seed per row.
    c=$(synth s1 --speakers 1 --reps 8 --words $words --seed 1)
    printf '%-6s %-8s %-6s %-6s %-15s %-9s %s\n' agent reward seed basic trials_to_stop punished "acted per trial"
    for s in $(seq 1 "${SEEDS:-3}"); do
      for agent in two-level single-level; do
        fl=(); [ "$agent" = two-level ] || fl=(--ablate level2)
        for rw in -1 0; do
          f="$out/$agent-r$rw-seed$s.json"
          teach "$f" "${fl[@]}" -- --corpus "$c" --basic $basic4 --train-reps 0,1,2 --test-reps 3,4,5 \
            --seed "$s" --silence-test 10 --extinguish one --extinction-reward "$rw" \
            --extinction-trials "$([ "$rw" = 0 ] && echo 300 || echo 100)"
          printf '%-6s %-8s %-6s %-6s %-15s %-9s %s\n' "${agent%%-*}" "$rw" "$s" "$(jq .basic.accuracy "$f")" \
            "$(jq .extinction.trials_to_stop "$f")" "$(jq .extinction.punished "$f")" \
            "$(jq -r '.extinction.acted_per_trial | map(if . then "1" else "." end) | join("")' "$f" | cut -c1-120)"
        done
      done
    done
    ;;
  *) echo "run.sh: unknown experiment '$exp'" >&2; exit 2 ;;
esac
case "$exp" in
  table1-*|unseen|ablations)
    printf '%-12s %-8s %-40s %s\n' run basic "C.R. per transfer epoch" "rtf"
    for f in "$out"/*.json; do
      printf '%-12s %-8s %-40s %s\n' "$(basename "$f" .json)" "$(jq .basic.accuracy "$f")" \
        "$(jq -c '[.transfer.epochs[].cr | map(. * 1000 | round / 1000)]' "$f" | cut -c1-200)" "$(jq .realtime_factor "$f")"
    done
    ;;
esac
