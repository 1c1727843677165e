# The transfer sets as speech_probe flags (docs/agent.md "Sessions 6 to 8", "Session 10",
# "Session 12", "Session 15", "Session 16"), for bench/speech/probe20.sh and fsdd_basic.sh;
# bench/teach/run.sh holds the same sets as saild / sailctl teach flags (the probe's
# --hint-wait counts ticks: 6 ticks = sailctl's 0.11 s). Sourced, not run:
#   source bench/speech/sets.sh; probe_set_flags NAME CALLER   # sets the array set_flags
# An unknown NAME prints CALLER's error and exits 2.
probe_set_flags() {
  local base=(--param puq1.lookahead=1 --param puq2.lookahead=1 --param puq1.n_cap=3000 --param puq2.n_cap=3000
    --param puq1.mu=0 --param puq2.mu=0 --param context.attention_in_action=1 --param value.blur_rival=1
    --param trees.l1.delta_x=4 --hint-pause 0.2 --punish-wrong -1 --punish-basic -1 --assist)
  local s10=(--param value.theta=0.10 --hint-wait 6 --param attention.salience_floor=0.3 --punish-skip)
  local s12=("${s10[@]}" --param value.confirm_ticks=1 --param value.max_run_ticks=40)
  local s15=("${s12[@]}" --param value.action_share=0.7 --param context.regate_depth=52 --param value.min_run_ticks=20)
  case "$1" in
    session16) set_flags=("${base[@]}" "${s15[@]}" --param value.evidence_decay=0.9 --param value.evidence_theta=0.35
      --param value.theta=0.12) ;;
    session15) set_flags=("${base[@]}" "${s15[@]}") ;;
    session12) set_flags=("${base[@]}" "${s12[@]}") ;;
    session10) set_flags=("${base[@]}" "${s10[@]}") ;;
    session8) set_flags=("${base[@]}" --param value.theta=0.10 --hint-wait 6) ;;
    session7) set_flags=("${base[@]}" --param value.theta=0.10 --hint-wait 3) ;;
    session6) set_flags=("${base[@]}" --hint-wait 3) ;;
    *) echo "$2: unknown SET '$1' (known: session6, session7, session8, session10, session12, session15, session16)" >&2
       exit 2 ;;
  esac
}
