#!/usr/bin/env bash
# Snapshot and rollback cost through the real saild at >= 1 GB of memory
# (issue 6 items 2 and 3; docs/storage.md §8c). prefill_trees makes a memory
# directory whose trees hold MEMORY_MB MiB (direct Learn() calls, then a base
# snapshot through the TickLoop); saild starts from it (restore with every
# page compared) and learns from spoken digits for SECONDS of agent time (say,
# impose, silence); then three `snapshot create --json` report capture_ms (the
# tick thread is held for that long), commit_ms (writer thread), bytes and
# written_bytes; a rollback to the base snapshot and its undo are timed.
#   bash bench/storage/daemon_gb_bench.sh [BUILD_DIR] [MEMORY_MB] [SECONDS] [WAV_DIR] [PREFILL]
# Defaults: build/release, 1024, 60, /work/shared/fsdd/recordings (by path only),
# synthetic. PREFILL = synthetic (direct Learn of clustered vectors: deep
# trees) or speech (the agent itself learns WAV_DIR's recordings until the
# size is reached: the trees it really builds); prefill_trees.cc explains both.
# Needs ~3x MEMORY_MB of free disk under ${TMPDIR:-/tmp}.
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build/release}
memory_mb=${2:-1024}
seconds=${3:-60}
wavs=${4:-/work/shared/fsdd/recordings}
prefill=${5:-synthetic}
SAIL_BUILD_DIR=$build SAIL_JOBS=${SAIL_JOBS:-2} bash scripts/build.sh release saild sailctl prefill_trees >/dev/null
tmp=$(mktemp -d)
pid=
trap '[ -n "$pid" ] && kill $pid 2>/dev/null; wait 2>/dev/null || true; rm -rf "$tmp"' EXIT
t0=$(date +%s.%N)
"$build/bench/storage/prefill_trees" --memory "$tmp/mem" --memory-mb "$memory_mb" --data "$prefill" --wavs "$wavs"
echo "prefill + base snapshot: $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s"
t0=$(date +%s.%N)
"$build/daemon/saild" --memory "$tmp/mem" --clock stepped 2>"$tmp/saild.log" &
pid=$!
export SAIL_SOCKET=$tmp/mem/saild.sock
until "$build/client/sailctl" status >/dev/null 2>&1; do
  kill -0 $pid 2>/dev/null || { cat "$tmp/saild.log"; exit 1; }
  sleep 0.1
done
echo "saild start (restore of the head, every page compared; trees reopened): $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s"
ctl() { "$build/client/sailctl" "$@"; }
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print(d$1)"; }
trees() { python3 -c "import json,sys; d=json.load(sys.stdin); print(', '.join('%s %d prototypes %d nodes depth %d' % (t['name'], t['prototypes'], t['nodes'], t['depth']) for t in d['trees']))"; }
echo "trees at the start: $(ctl status --json | trees)"
want=$(python3 -c "print(int($seconds * 11025 / 200))")
tick=0
t0=$(date +%s.%N)
while [ "$tick" -lt "$want" ]; do
  for f in $(ls "$wavs"/*.wav | sort); do
    digit=$(basename "$f" | cut -d_ -f1)
    ctl say "$f" >/dev/null
    ctl impose $(( digit % 4 + 1 )) --ticks 10 >/dev/null
    tick=$(ctl silence 0.3 --json | field "['tick']")
    [ "$tick" -ge "$want" ] && break
  done
done
echo "learning: $tick ticks ($(python3 -c "print(round($tick * 200 / 11025, 1))") s of agent time) in $(python3 -c "print(round($(date +%s.%N) - $t0, 1))") s wall"
st=$(ctl status --json)
echo "memory_bytes $(echo "$st" | field "['memory_bytes']"), rss $(echo "$st" | field "['rss_bytes']")"
echo "trees after the learning: $(echo "$st" | trees)"
for i in 1 2 3; do
  t0=$(date +%s.%N)
  s=$(ctl snapshot create --label "after-$i" --json)
  wall=$(python3 -c "print(round(($(date +%s.%N) - $t0) * 1000, 1))")
  echo "snapshot $i: $(echo "$s" | python3 -c "
import json,sys
d=json.load(sys.stdin)
print('capture_ms %.1f (flush %.1f, files %.1f, meta %.1f) commit_ms %.1f total %.1f | bytes %d written_bytes %d (%.2f %%) pages examined %d of %d, written %d' % (
  d['capture_ms'], d['flush_ms'], d['files_ms'], d['meta_ms'], d['commit_ms'], d['capture_ms'] + d['commit_ms'],
  d['bytes'], d['written_bytes'], 100.0 * d['written_bytes'] / d['bytes'], d['pages_examined'], d['pages_total'], d['pages_written']))
") | request round trip $wall ms"
  if [ "$i" -lt 3 ]; then
    f=$(ls "$wavs"/*.wav | sort | sed -n "$((i * 7 + 3))p")
    ctl say "$f" >/dev/null
    ctl silence 0.5 >/dev/null
  fi
done
t0=$(date +%s.%N)
r=$(ctl snapshot rollback 1 2>&1)
echo "rollback to the base (snapshot 1): $r | round trip $(python3 -c "print(round(($(date +%s.%N) - $t0) * 1000, 1))") ms"
undo=$(echo "$r" | sed 's/^[^{]*//' | field "['undo']")
t0=$(date +%s.%N)
u=$(ctl snapshot rollback "$undo" 2>&1)
echo "undo (snapshot $undo): $u | round trip $(python3 -c "print(round(($(date +%s.%N) - $t0) * 1000, 1))") ms"
ctl snapshot verify >/dev/null && echo "verify: ok"
