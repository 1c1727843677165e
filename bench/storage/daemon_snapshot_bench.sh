#!/usr/bin/env bash
# Snapshot and rollback cost through the real saild (issue 6 items 2 and 3):
# a stepped daemon learns from spoken digits for SECONDS of agent time (say,
# impose, silence), then `snapshot create --json` reports capture_ms (on the
# tick thread), commit_ms (writer thread), bytes (the trees' files) and
# written_bytes; then a rollback to the first snapshot and its undo are timed.
#   bash bench/storage/daemon_snapshot_bench.sh [BUILD_DIR] [SECONDS] [WAV_DIR]
# Defaults: build/release, 60, /work/shared/fsdd/recordings (used by path only).
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build/release}
seconds=${2:-60}
wavs=${3:-/work/shared/fsdd/recordings}
SAIL_BUILD_DIR=$build SAIL_JOBS=${SAIL_JOBS:-2} bash scripts/build.sh release saild sailctl >/dev/null
tmp=$(mktemp -d)
trap 'kill $pid 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$tmp"' EXIT
"$build/daemon/saild" --memory "$tmp/mem" --clock stepped 2>"$tmp/saild.log" &
pid=$!
export SAIL_SOCKET=$tmp/mem/saild.sock
until "$build/client/sailctl" status >/dev/null 2>&1; do sleep 0.05; done
ctl() { "$build/client/sailctl" "$@"; }
field() { python3 -c "import json,sys; d=json.load(sys.stdin); print(d$1)"; }
base=$(ctl snapshot create --label base --json)
echo "base snapshot: $base"
base_id=$(echo "$base" | field "['id']")
want=$(python3 -c "print(int($seconds * 11025 / 200))")
tick=0
for f in $(ls "$wavs"/*.wav | sort); do
  digit=$(basename "$f" | cut -d_ -f1)
  ctl say "$f" >/dev/null
  ctl impose $(( digit % 4 + 1 )) --ticks 10 >/dev/null
  ctl silence 0.3 >/dev/null
  tick=$(ctl status --json | field "['tick']")
  [ "$tick" -ge "$want" ] && break
done
st=$(ctl status --json)
echo "after $seconds s of learning: tick $tick, memory_bytes $(echo "$st" | field "['memory_bytes']"), rss $(echo "$st" | field "['rss_bytes']")"
for i in 1 2 3; do
  s=$(ctl snapshot create --label "after-$i" --json)
  echo "snapshot $i: capture_ms $(echo "$s" | field "['capture_ms']") (flush_ms $(echo "$s" | field "['flush_ms']")) commit_ms $(echo "$s" | field "['commit_ms']") bytes $(echo "$s" | field "['bytes']") written_bytes $(echo "$s" | field "['written_bytes']") pages_written $(echo "$s" | field "['pages_written']")"
  [ "$i" -lt 3 ] && { ctl silence 1 >/dev/null; }
done
r=$(ctl snapshot rollback "$base_id" 2>&1)
echo "rollback to base: $r"
undo=$(echo "$r" | sed 's/^snapshot rollback: //' | field "['undo']")
u=$(ctl snapshot rollback "$undo" 2>&1)
echo "undo: $u"
ctl snapshot verify >/dev/null && echo "verify: ok"
