# shellcheck shell=bash
# The transfer sets of docs/agent.md, as saild flags (sN_saild) and sailctl teach
# flags (sN_teach), defined here only: sourced by bench/teach/run.sh
# (SET=sessionN), scripts/demo.sh (the session-16 set), bench/speech/sets.sh (as
# speech_probe flags) and teach_e2e_test. The agent's defaults are not a
# transfer set: they do not transfer on speech (docs/experiments.md §2).
# The session-6 transfer set (docs/agent.md "Session 6"): the look-ahead PUQ
# knobs, the blurred-entry rival and a coarser level-1 tree, and a teacher that
# holds the arm in an action begun as expected and punishes wrong onsets.
s6_saild=(--param puq1.lookahead=1 --param puq2.lookahead=1 --param puq1.n_cap=3000 --param puq2.n_cap=3000
  --param puq1.mu=0 --param puq2.mu=0 --param context.attention_in_action=1 --param value.blur_rival=1
  --param trees.l1.delta_x=4)
s6_teach=(--hint-pause 0.2 --hint-wait 0.06 --punish-wrong -1 --punish-basic -1 --assist)
# The session-7 set (docs/agent.md "Session 7"): the session-6 set with θ = 0.10
# (the same teacher flags; since session 7 --assist also cuts a hint short when
# the agent begins its action while the hint is spoken).
s7_saild=("${s6_saild[@]}" --param value.theta=0.10)
s7_teach=("${s6_teach[@]}")
# The session-8 set (docs/agent.md "Session 8"): the session-7 set with a
# 0.11 s (6-tick) wait before each hint instead of 0.06 s.
s8_saild=("${s7_saild[@]}")
s8_teach=(--hint-pause 0.2 --hint-wait 0.11 --punish-wrong -1 --punish-basic -1 --assist)
# The session-10 set (docs/agent.md "Session 10"): the session-8 set with the
# attention's salience floor at 0.3 (in silence after an action neither
# channel is zeroed) and a teacher that also punishes a skip of the expected
# action (--punish-skip).
s10_saild=("${s8_saild[@]}" --param attention.salience_floor=0.3)
s10_teach=("${s8_teach[@]}" --punish-skip)
# The session-12 set (docs/agent.md "Session 12"): the session-10 set with an
# own action started only on its second proposing tick (value.confirm_ticks=1)
# and stopped after one petal, 40 ticks, until it is no longer proposed
# (value.max_run_ticks=40). The same teacher flags.
s12_saild=("${s10_saild[@]}" --param value.confirm_ticks=1 --param value.max_run_ticks=40)
s12_teach=("${s10_teach[@]}")
# The session-15 set (docs/agent.md "Session 15"): the session-12 set with a
# clearer winning entry (value.action_share=0.7), the window re-gated 52 c0
# units below the highest level since a frame was heard
# (context.regate_depth=52), and a run carried on while nothing is proposed
# until it has lasted one hold, 20 ticks, unless punished
# (value.min_run_ticks=20). The same teacher flags.
s15_saild=("${s12_saild[@]}" --param value.action_share=0.7 --param context.regate_depth=52
  --param value.min_run_ticks=20)
s15_teach=("${s12_teach[@]}")
# The session-16 set (docs/agent.md "Session 16"): the session-15 set with
# evidence accumulation from rest (value.evidence_decay=0.9,
# value.evidence_theta=0.35) and θ at 0.12. The same teacher flags.
s16_saild=("${s15_saild[@]}" --param value.evidence_decay=0.9 --param value.evidence_theta=0.35
  --param value.theta=0.12)
s16_teach=("${s15_teach[@]}")
