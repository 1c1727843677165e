#!/usr/bin/env bash
# Issue 7 item 7 (the paper's Fig. 23): at least 10 minutes of continuous
# non-command sound in realtime mode, played to an agent that has learned the
# basic skills. Reports tick time per minute (flat after warm-up?), memory
# growth, deadline misses and false fires (docs/experiments.md "7. Stress").
#
#   bash bench/teach/stress.sh [OUT]      (default OUT = build/stress)
#   SAIL_STRESS_MINUTES=10  minutes of sound (at least 10 for the issue)
#   SAIL_BIN=build/release  where saild and sailctl are
#   SAIL_STRESS_CPU=1       the CPU the realtime saild is pinned to (taskset;
#                           "" = not pinned); the clients are not pinned
#   SAIL_SAILD_FLAGS=""     extra saild flags for both runs, e.g. "--param trees.l1.delta_x=4"
#   SAIL_TEACH_FLAGS=""     extra sailctl teach flags for step 1, e.g. "--punish-basic -1"
#                           (a transfer set's teacher flag: the session-15 set
#                           needs it, docs/agent.md "Session 15")
#
# Steps:
#  1. basic skills one..four -> 1..4 (one espeak-ng speaker, 3 reps, stepped);
#  2. the sound, made here, never a command word: espeak-ng reading this
#     repository's docs (40 %), a plucked-note melody made with sox (30 %),
#     pink and brown noise (30 %), cut into 20 s chunks;
#  3. saild restarts on the same memory in realtime mode; the chunks are sent
#     with `say`, which replies when the audio has been played, so they follow
#     each other with no gap but the client's turnaround (filled with silence by
#     the daemon); `watch --json` records every tick, `status` every 15 s
#     (with the last 64 deadline misses and where their time went);
#  4. summary: stress.json and a table on stdout.
set -euo pipefail
cd "$(dirname "$0")/../.."
bindir=${SAIL_BIN:-build/release}
sailctl=$bindir/client/sailctl
saild=$bindir/daemon/saild
out=${1:-build/stress}
mins=${SAIL_STRESS_MINUTES:-10}
cpu=${SAIL_STRESS_CPU-1}
pin=()
[ -n "$cpu" ] && pin=(taskset -c "$cpu")
for t in "$sailctl" "$saild"; do [ -x "$t" ] || { echo "stress.sh: $t not built" >&2; exit 1; }; done
for t in sox espeak-ng jq python3; do command -v "$t" >/dev/null || { echo "stress.sh: needs $t" >&2; exit 1; }; done
rm -rf "$out"; mkdir -p "$out/sound" "$out/chunks"
mem=$out/memory
sock=$mem/saild.sock

wait_socket() { for _ in $(seq 200); do [ -S "$sock" ] && return 0; sleep 0.1; done; echo "stress.sh: saild did not start" >&2; exit 1; }

echo "== 1. basic skills (stepped)"
"$sailctl" corpus synth --out "$out/corpus" --speakers 1 --reps 5 --words one,two,three,four --seed 1 >/dev/null
read -r -a extra <<< "${SAIL_SAILD_FLAGS:-}"
read -r -a teach_extra <<< "${SAIL_TEACH_FLAGS:-}"
"$saild" --memory "$mem" --clock stepped "${extra[@]}" 2>"$out/saild-stepped.log" &
pid=$!
trap 'kill -TERM $pid 2>/dev/null || true' EXIT
wait_socket
"$sailctl" --socket "$sock" teach --corpus "$out/corpus" --basic one=1,two=2,three=3,four=4 \
  --train-reps 0,1,2 --test-reps 3,4 --basic-epochs 1 --seed 1 --no-progress "${teach_extra[@]}" --json >"$out/basic.json"
kill -TERM $pid; wait $pid || true
jq -c '{basic_accuracy: .basic.accuracy, silence_fires: .basic.silence_fires}' "$out/basic.json"

echo "== 2. the sound ($mins min)"
total=$((mins * 60))
speech_s=$((total * 4 / 10)); music_s=$((total * 3 / 10)); noise_s=$((total - speech_s - music_s))
# Speech: the docs read aloud, repeated until long enough (no command words are
# removed on purpose: a stray "one" inside running text is part of the test).
cat README.md docs/architecture.md docs/agent.md docs/ihdr.md | tr -d '`|#*_<>[]()' >"$out/sound/text.txt"
espeak-ng -v en -s 165 -w "$out/sound/speech-raw.wav" -f "$out/sound/text.txt"
sox "$out/sound/speech-raw.wav" -r 11025 -c 1 -b 16 "$out/sound/speech.wav" trim 0 "$speech_s"
# A melody: plucked notes of a pentatonic scale, durations 0.15-0.6 s, from a
# fixed LCG so that the sound is the same on every machine.
python3 - "$out/sound" "$music_s" <<'EOF'
import subprocess, sys
d, secs = sys.argv[1], float(sys.argv[2])
notes = [220.0, 246.9, 277.2, 329.6, 370.0, 440.0, 493.9, 554.4, 659.3]
x, t, args = 12345, 0.0, []
while t < secs:
    x = (1103515245 * x + 12345) % (1 << 31)
    f = notes[x % len(notes)]
    x = (1103515245 * x + 12345) % (1 << 31)
    dur = 0.15 + 0.05 * (x % 10)
    args.append(f"{dur:.2f}:{f}")
    t += dur
with open(f"{d}/melody.txt", "w") as fh:
    fh.write("\n".join(args))
parts = []
for i in range(0, len(args), 200):
    part = f"{d}/melody-{i // 200:03d}.wav"
    cmd = ["sox", "-n", "-r", "11025", "-c", "1", "-b", "16", part, "synth"]
    # One `synth` per note would be one process per note; sox's 'synth' takes
    # one duration, so each note is its own file, concatenated below.
    notes_files = []
    for j, a in enumerate(args[i:i + 200]):
        dur, f = a.split(":")
        nf = f"{d}/n-{i + j:05d}.wav"
        subprocess.run(["sox", "-n", "-r", "11025", "-c", "1", "-b", "16", nf, "synth", dur, "pluck", f,
                        "fade", "0", dur, "0.05", "vol", "0.5"], check=True)
        notes_files.append(nf)
    subprocess.run(["sox", *notes_files, part], check=True)
    for nf in notes_files:
        subprocess.run(["rm", "-f", nf], check=True)
    parts.append(part)
subprocess.run(["sox", *parts, f"{d}/music-raw.wav"], check=True)
EOF
sox "$out/sound/music-raw.wav" "$out/sound/music.wav" trim 0 "$music_s"
half=$((noise_s / 2))
sox -n -r 11025 -c 1 -b 16 "$out/sound/pink.wav" synth "$half" pinknoise vol 0.3
sox -n -r 11025 -c 1 -b 16 "$out/sound/brown.wav" synth "$((noise_s - half))" brownnoise vol 0.3
sox "$out/sound/speech.wav" "$out/sound/music.wav" "$out/sound/pink.wav" "$out/sound/brown.wav" "$out/sound/all.wav"
sox "$out/sound/all.wav" "$out/chunks/c.wav" trim 0 20 : newfile : restart
n_chunks=$(ls "$out/chunks" | wc -l)
echo "$(soxi -D "$out/sound/all.wav") s of sound in $n_chunks chunks"

echo "== 3. realtime: the sound to the trained agent${cpu:+ (saild pinned to CPU $cpu)}"
uptime >"$out/load-start.txt"
"${pin[@]}" "$saild" --memory "$mem" --clock realtime --telemetry-seconds $((total + 120)) "${extra[@]}" \
  2>"$out/saild-realtime.log" &
pid=$!
wait_socket
"$sailctl" --socket "$sock" watch --json >"$out/watch.jsonl" &
watch_pid=$!
(while kill -0 $pid 2>/dev/null; do "$sailctl" --socket "$sock" status --json 2>/dev/null | jq -c '{t: now, tick, step_us, deadline_misses, memory_bytes, rss_bytes, realtime}' || true; sleep 15; done) >"$out/status.jsonl" &
status_pid=$!
start=$(date +%s)
for f in $(ls "$out/chunks" | sort); do
  "$sailctl" --socket "$sock" say "$out/chunks/$f" >/dev/null
done
end=$(date +%s)
"$sailctl" --socket "$sock" status --json >"$out/status-end.json"
uptime >"$out/load-end.txt"
kill $watch_pid $status_pid 2>/dev/null || true
kill -TERM $pid; wait $pid || true
trap - EXIT

echo "== 4. summary"
python3 - "$out" "$start" "$end" <<'EOF'
import json, sys
out, start, end = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rows = []
with open(f"{out}/watch.jsonl") as fh:
    for line in fh:
        try:
            e = json.loads(line)
        except ValueError:
            continue
        if isinstance(e, dict) and e.get("event") == "tick":
            e = e["data"]
        if isinstance(e, dict) and "tick" in e:
            rows.append(e)
status = json.load(open(f"{out}/status-end.json"))
polls = [json.loads(l) for l in open(f"{out}/status.jsonl") if l.strip()]
ticks_per_min = int(round(60 * 11025 / 200))
per_min = []
prev = 0
fires = 0
for i, r in enumerate(rows):
    a = r.get("executed_action", 0)
    if a and a != prev:
        fires += 1
    prev = a
for m in range(0, len(rows), ticks_per_min):
    chunk = sorted(r.get("step_us", 0) for r in rows[m:m + ticks_per_min])
    if len(chunk) < ticks_per_min // 2:
        break
    p = lambda q: chunk[min(len(chunk) - 1, int(q * len(chunk)))]
    per_min.append({"minute": m // ticks_per_min + 1, "p50_us": p(0.5), "p99_us": p(0.99), "max_us": chunk[-1]})
# Every deadline miss that a status poll saw (each poll lists the last ones
# with their breakdown; docs/daemon.md "Where a tick's time goes").
seen = {}
for p in polls + [status]:
    for m in (p.get("realtime") or {}).get("recent_misses", []):
        seen[m["tick"]] = m
misses = [seen[t] for t in sorted(seen)]
by_cause = {}
for m in misses:
    by_cause[m["cause"]] = by_cause.get(m["cause"], 0) + 1
rt = status.get("realtime") or {}
summary = {
    "load_start": open(f"{out}/load-start.txt").read().strip(),
    "load_end": open(f"{out}/load-end.txt").read().strip(),
    "wall_seconds": end - start,
    "ticks_watched": len(rows),
    "deadline_misses": status.get("deadline_misses"),
    "false_fires": fires,
    "memory_bytes_first": polls[0]["memory_bytes"] if polls else None,
    "memory_bytes_last": status.get("memory_bytes"),
    "rss_bytes_last": status.get("rss_bytes"),
    "step_us_last_4096": status.get("step_us"),
    "per_minute": per_min,
    "miss_causes": rt.get("miss_causes"),
    "lateness_us_last_4096": rt.get("lateness_us"),
    "wake_us_last_4096": rt.get("wake_us"),
    "between_ticks_us_last_4096": rt.get("between_ticks_us"),
    "misses_with_breakdown": len(misses),
    "misses_seen_by_cause": by_cause,
    "misses": misses,
}
json.dump(summary, open(f"{out}/stress.json", "w"), indent=1)
print(f"{summary['wall_seconds']} s, {len(rows)} ticks watched, deadline misses {summary['deadline_misses']}, "
      f"false fires (action onsets) {fires}")
print(f"tree memory {summary['memory_bytes_first']} -> {summary['memory_bytes_last']} bytes, rss {summary['rss_bytes_last']}")
print(f"miss causes (all): {summary['miss_causes']}; {len(misses)} misses with a breakdown: {by_cause}")
print("load:", summary["load_start"], "/", summary["load_end"])
print("minute  step p50 us  p99 us  max us")
for m in per_min:
    print(f"{m['minute']:6d}  {m['p50_us']:11d}  {m['p99_us']:6d}  {m['max_us']:6d}")
EOF
