# The transfer sets as speech_probe flags (docs/agent.md "Session 6" to "Session 16"), for
# bench/speech/probe20.sh and fsdd_basic.sh, derived from their one definition,
# bench/teach/sets.sh (saild and sailctl teach flags): the saild flags as they are, the teacher's
# too, except --hint-wait, which speech_probe counts in ticks of 200 samples at 11025 Hz
# (sailctl's 0.11 s = 6 ticks, 0.06 s = 3). Sourced from the repository root, not run:
#   source bench/speech/sets.sh; probe_set_flags NAME CALLER   # sets the array set_flags
# An unknown NAME prints CALLER's error and exits 2.
# shellcheck shell=bash
source bench/teach/sets.sh
probe_set_flags() {
  case "$1" in
    session6|session7|session8|session10|session12|session15|session16) ;;
    *) echo "$2: unknown SET '$1' (known: session6, session7, session8, session10, session12, session15, session16)" >&2
       exit 2 ;;
  esac
  local -n saild_flags="s${1#session}_saild" teach_flags="s${1#session}_teach"
  set_flags=("${saild_flags[@]}")
  local i=0
  while [ $i -lt ${#teach_flags[@]} ]; do
    if [ "${teach_flags[$i]}" = --hint-wait ]; then
      set_flags+=(--hint-wait "$(awk -v s="${teach_flags[$((i + 1))]}" 'BEGIN {printf "%d", s * 11025 / 200 + 0.5}')")
      i=$((i + 2))
    else
      set_flags+=("${teach_flags[$i]}")
      i=$((i + 1))
    fi
  done
}
