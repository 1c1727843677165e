#!/usr/bin/env bash
# FSDD basic skills in process (docs/agent.md "Session 12" and "Session 14"):
# speech_probe's basic curriculum (labels 1, 2; reps 5,6,7 train, 0,1 test; 10 s
# of frozen silence) with the session-12 transfer set, over teacher seeds 1..10,
# 160 test words in all. Extra arguments go to every run; a --param given there
# overrides the set's (the last --param of a name wins), e.g.
# --param trees.l1.delta_x=5.
#   bash bench/speech/fsdd_basic.sh OUT [speech_probe args...]
# Env: SAIL_BIN (default build/release), FSDD (default ../shared/fsdd/recordings),
#      SEEDS (10), PAR (2 runs at once). Relative paths (OUT, SAIL_BIN, FSDD)
#      are taken from the repository's root, as in probe20.sh.
# Writes OUT/T<seed>.txt and prints each seed's accuracy line, then
# "words N of 160".
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:?usage: fsdd_basic.sh OUT [speech_probe args...]}; shift
bin=${SAIL_BIN:-build/release}
fsdd=${FSDD:-../shared/fsdd/recordings}
n=${SEEDS:-10}; par=${PAR:-2}
mkdir -p "$out"
flags=(--param puq1.lookahead=1 --param puq2.lookahead=1 --param puq1.n_cap=3000 --param puq2.n_cap=3000
  --param puq1.mu=0 --param puq2.mu=0 --param context.attention_in_action=1 --param value.blur_rival=1
  --param trees.l1.delta_x=4 --hint-pause 0.2 --punish-wrong -1 --punish-basic -1 --assist
  --param value.theta=0.10 --hint-wait 6 --param attention.salience_floor=0.3 --punish-skip
  --param value.confirm_ticks=1 --param value.max_run_ticks=40)
export bin fsdd out
seq 1 "$n" | xargs -P "$par" -I{} sh -c '"$bin/bench/speech/speech_probe" --corpus "$fsdd" --basic 1=1,2=2 \
  --train-reps 5,6,7 --test-reps 0,1 --silence-test 10 --seed {} "$@" > "$out/T{}.txt"' sh "${flags[@]}" "$@"
# Each line reads "accuracy A (C/T), ..."; the sum is over C and T.
for t in $(seq 1 "$n"); do grep '^accuracy' "$out/T$t.txt"; done |
  awk '{print; split($3, f, "[(/)]"); c += f[2]; w += f[3]} END {printf "words %d of %d\n", c, w}'
