#!/usr/bin/env bash
# FSDD in process (docs/agent.md "Session 12", "Session 14", "Session 15"):
# speech_probe's basic curriculum (labels 1, 2; reps 5,6,7 train, 0,1 test; 10 s
# of frozen silence) with a transfer set (session 16's unless SET names
# session15 or session12), over teacher seeds 1..SEEDS, 16 test words per seed. With
# EPOCHS=E > 0 the composite 9 = 1 + 2 is then taught for E transfer epochs
# (as bench/teach/run.sh table1-fsdd does through the daemon) and C.R.2 is
# summed too. Extra arguments go to every run; a --param given there
# overrides the set's (the last --param of a name wins), e.g.
# --param trees.l1.delta_x=5.
#   bash bench/speech/fsdd_basic.sh OUT [speech_probe args...]
# Env: SAIL_BIN (default build/release), FSDD (default ../shared/fsdd/recordings),
#      SET (session16|session15|session12), SEEDS (100), EPOCHS (0), PAR (2 runs at once).
#      Relative paths (OUT, SAIL_BIN, FSDD) are taken from the repository's
#      root, as in probe20.sh.
# Writes OUT/T<seed>.txt and prints each seed's accuracy line, then
# "words N of M (A)" and, with EPOCHS > 0, the C.R.2 summary: its mean over
# all epochs, the epochs with C.R.2 >= 0.93, and at the last epoch its mean
# and the runs with C.R.2 >= 0.93.
set -euo pipefail
cd "$(dirname "$0")/../.."
out=${1:?usage: fsdd_basic.sh OUT [speech_probe args...]}; shift
bin=${SAIL_BIN:-build/release}
fsdd=${FSDD:-../shared/fsdd/recordings}
n=${SEEDS:-100}; par=${PAR:-2}; epochs=${EPOCHS:-0}
case "$epochs" in ''|*[!0-9]*) echo "fsdd_basic.sh: EPOCHS must be a number, got '$epochs'" >&2; exit 2 ;; esac
mkdir -p "$out"
source bench/speech/sets.sh
case "${SET:-session16}" in
  session12|session15|session16) probe_set_flags "${SET:-session16}" fsdd_basic.sh ;;
  *) echo "fsdd_basic.sh: unknown SET '${SET}' (known: session12, session15, session16)" >&2; exit 2 ;;
esac
flags=("${set_flags[@]}")
if [ "$epochs" -gt 0 ]; then flags+=(--composite 9=1+2 --transfer-epochs "$epochs"); fi
export bin fsdd out
seq 1 "$n" | xargs -P "$par" -I{} sh -c '"$bin/bench/speech/speech_probe" --corpus "$fsdd" --basic 1=1,2=2 \
  --train-reps 5,6,7 --test-reps 0,1 --silence-test 10 --seed {} "$@" > "$out/T{}.txt"' sh "${flags[@]}" "$@"
# Each "accuracy A (C/T), ..." line is summed over C and T; each "transfer
# epoch E: ... C.R. c1 c2 c3 c4" line gives C.R.2 = c2.
for t in $(seq 1 "$n"); do grep '^accuracy' "$out/T$t.txt"; done |
  awk '{print; split($3, f, "[(/)]"); c += f[2]; w += f[3]}
    END {if (w == 0) {print "fsdd_basic.sh: no accuracy line in " ENVIRON["out"] > "/dev/stderr"; exit 1}
      printf "words %d of %d (%.3f)\n", c, w, c / w}'
if [ "$epochs" -gt 0 ]; then
  for t in $(seq 1 "$n"); do grep '^transfer epoch' "$out/T$t.txt"; done |
    awk -v last="$epochs" '{cr2 = $(NF - 2); s += cr2; e++; if (cr2 >= 0.93) g++;
      if ($3 + 0 == last) {l += cr2; r++; if (cr2 >= 0.93) lg++}}
      END {if (e == 0 || r == 0) {print "fsdd_basic.sh: no transfer epoch " last " in the runs" > "/dev/stderr"; exit 1}
        printf "C.R.2 mean %.3f, >= 0.93 in %d of %d epochs; epoch %d: mean %.3f, >= 0.93 in %d of %d runs\n",
        s / e, g, e, last, l / r, lg, r}'
fi
