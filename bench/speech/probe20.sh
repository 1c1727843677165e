#!/usr/bin/env bash
# The in-process chain sweep of docs/agent.md (sessions 6-8): speech_probe's
# transfer curriculum on 20 one-speaker built-in corpora (seeds 1..SEEDS), a
# continuous sample stream, 40 transfer epochs, the session-16 transfer set
# unless SET names another (session15, session12, session10, session8, session7, session6). Extra arguments go to every speech_probe run (e.g.
# --param value.theta=0.095, --seed 2 for another teacher seed).
#   bash bench/speech/probe20.sh OUT [speech_probe args...]
# Env: SAIL_BIN (default build/release), SEEDS (20), EPOCHS (40), PAR (2
#      runs at once), SET (session16|session15|session12|session10|session8|session7|session6).
# Writes OUT/seedS.txt (speech_probe's output) and prints, per corpus, the
# basic accuracy and the last epoch's C.R.1..4, then the sums the tables use:
# whole-chain test trials of the last epoch (and the runs with all three),
# mean C.R.4 over the last 10 epochs, the lowest basic accuracy, and the
# silence fires.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:?usage: probe20.sh OUT [speech_probe args...]}; shift
bin=${SAIL_BIN:-build/release}
probe=$bin/bench/speech/speech_probe
sailctl=$bin/client/sailctl
n=${SEEDS:-20}; epochs=${EPOCHS:-40}; par=${PAR:-2}
mkdir -p "$out/corpus"

# The transfer set's flags, derived from bench/teach/sets.sh (the probe's
# --hint-wait counts ticks: 6 ticks = sailctl's 0.11 s).
source bench/speech/sets.sh
probe_set_flags "${SET:-session16}" probe20.sh
flags=("${set_flags[@]}")

# An argument given on the command line replaces the set's flag of that name
# (speech_probe refuses a repeated option); --params add up, the last wins.
given=" $* "
kept=()
i=0
while [ $i -lt ${#flags[@]} ]; do
  f=${flags[$i]}
  if [ "$f" = --param ]; then kept+=("$f" "${flags[$((i + 1))]}"); i=$((i + 2)); continue; fi
  takes=1; case "$f" in --assist|--punish-skip) takes=0 ;; esac
  if [[ "$given" != *" $f "* ]]; then kept+=("${flags[@]:$i:$((takes + 1))}"); fi
  i=$((i + takes + 1))
done
flags=("${kept[@]}")

for s in $(seq 1 "$n"); do
  c=$out/corpus/s1-seed$s
  [ -f "$c/utterances.tsv" ] || "$sailctl" corpus synth --out "$c" --speakers 1 --reps 6 \
    --words one,two,three,four,start --seed "$s" >/dev/null
done

run() {
  local s=$1; shift
  "$probe" --corpus "$out/corpus/s1-seed$s" --basic one=1,two=2,three=3,four=4 \
    --composite start=one+two+three+four --train-reps 0,1,2 --test-reps 3,4,5 \
    --transfer-epochs "$epochs" --silence-test 10 "$@" >"$out/seed$s.txt"
}
export -f run
export probe out epochs
seq 1 "$n" | xargs -P "$par" -I{} bash -c 'run "$@"' _ {} "${flags[@]}" "$@"

# A summary per corpus, then the sums (awk reads each probe output).
for s in $(seq 1 "$n"); do
  awk -v s="$s" -v last="$epochs" '
    /^transfer epoch/ { ep = $3 + 0; cr4 = $NF; if (ep > last - 10) sum4 += cr4
                        if (ep == last) { cr = $(NF-3) " " $(NF-2) " " $(NF-1) " " $NF; whole = int(cr4 * 3 + 0.5) } }
    /^accuracy/ { acc = $2; fires = $(NF-3) }
    END { printf "%-5s basic %-6s C.R. %s  whole %d  meanCR4 %.3f  silence %s\n", s, acc, cr, whole, sum4 / 10, fires }
  ' "$out/seed$s.txt"
done | tee "$out/summary.txt" | awk '
  { print; whole += $(NF-4); all3 += ($(NF-4) == 3); m4 += $(NF-2); if (min == "" || $3 < min) min = $3
    fires += $NF; k++ }
  END { printf "whole chain, last epoch: %d of %d trials, all 3 trials in %d of %d runs; mean C.R.4 (last 10 epochs) %.3f; basic lowest %s; silence fires %d\n",
               whole, 3 * k, all3, k, m4 / k, min, fires }'
