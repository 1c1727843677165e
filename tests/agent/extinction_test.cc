// Item 6 of issue 4: extinction (paper §VI-A, Fig. 21). A basic skill A -> a
// is learned (3 pairings); then A is presented alone, and whenever the agent
// moves, the teacher presses the punishment switch (-1) once, a few ticks into
// the action. Counts the punished trials until the behaviour stops, for the
// two-level and the single-level agent, and the trials until persistent zero
// reward (no teacher signal at all) stops it.
#include <cstdio>
#include <cstdlib>
#include <vector>

#include <gtest/gtest.h>

#include "tests/agent/harness.h"

namespace sail::engine::testing {
namespace {

struct Extinction {
  int trials_to_stop = -1;  // first trial index (1-based) from which `quiet` trials in a row had no action
  int acted = 0;            // trials in which the agent acted
  int punished = 0;
  std::vector<CoreTelemetry> log;  // every tick
};

// reward: -1 = punish when the agent acts, 0 = never any reward.
Extinction Extinguish(const Options& o, int reward, int max_trials, int quiet = 3) {
  Harness h(o);
  EXPECT_TRUE(h.ok()) << h.status().ToString();
  Extinction e;
  if (!h.ok()) return e;
  const Pattern A = Pattern::Make(1), B = Pattern::Make(2);
  h.Silence(40);
  for (int r = 0; r < 3; ++r) {
    for (const auto& [p, a] : {std::pair{A, 1}, std::pair{B, 2}}) {
      h.Play(p);
      h.Impose(a);
      h.Silence(kGapTicks);
    }
  }
  int run = 0;
  for (int t = 1; t <= max_trials; ++t) {
    const size_t s = h.now();
    h.Play(A);
    bool acted = h.Count(s, h.now(), 0) > 0;
    int since_onset = acted ? 1 : 0;
    for (int i = 0; i < kGapTicks; ++i) {
      const bool moving = h.log().back().executed_action != 0;
      if (moving) acted = true;
      if (acted) ++since_onset;
      // The teacher sees the arm move and presses the switch once, 5 ticks in.
      const bool press = reward != 0 && acted && since_onset == 5;
      if (press) {
        h.Reward(reward);
        ++e.punished;
      } else {
        h.Silence(1);
      }
    }
    e.acted += acted ? 1 : 0;
    run = acted ? 0 : run + 1;
    if (run == quiet) {
      e.trials_to_stop = t - quiet + 1;
      break;
    }
  }
  EXPECT_TRUE(h.status().ok()) << h.status().ToString();
  e.log = h.log();
  return e;
}

class ExtinctionTest : public ::testing::TestWithParam<bool> {};  // param: brute force

TEST_P(ExtinctionTest, PunishmentStopsTwoLevelFasterThanSingleLevel) {
  Options two;
  two.ablate.ihdr = GetParam();
  Options one = two;
  one.ablate.level2 = true;
  const Extinction e2 = Extinguish(two, -1, 40);
  // SAIL_AGENT_EXT_BUDGET=N explores longer single-level runs (docs/agent.md).
  const char* budget = std::getenv("SAIL_AGENT_EXT_BUDGET");
  const Extinction e1 = Extinguish(one, -1, budget ? std::atoi(budget) : 25);
  std::printf("[%s] ", GetParam() ? "nn" : "ihdr");
  std::printf("punishment: two-level stops at trial %d (%d punished), single-level at trial %d (%d punished)\n",
              e2.trials_to_stop, e2.punished, e1.trials_to_stop, e1.punished);
  ASSERT_GT(e2.trials_to_stop, 0) << "two-level behaviour never stopped";
  EXPECT_GE(e2.punished, 1);
  // Single level: stops later or never within the budget.
  EXPECT_TRUE(e1.trials_to_stop < 0 || e1.punished > e2.punished)
      << "single-level needed " << e1.punished << " punishments, two-level " << e2.punished;
}

// IHDR only: the brute force needs ~50 s for 80 zero-reward trials (it stopped
// at trial 76; docs/agent.md). Zero reward stops the behaviour at trial 56-87
// over seeds 1-5 and IHDR q = 6 / 10 (docs/agent.md), so the budget is 150:
// the earlier 80 had been set from one run (76) and failed when the IHDR
// default q went from 10 to 6 (87).
// SAIL_AGENT_SEED=N runs the streams with another seed and SAIL_AGENT_ZERO_BUDGET=N
// changes the zero-reward budget (the measurements in docs/agent.md).
TEST(ExtinctionZeroRewardTest, PersistentZeroRewardExtinguishesMoreSlowly) {
  Options two;
  if (const char* seed = std::getenv("SAIL_AGENT_SEED")) two.seed = std::strtoull(seed, nullptr, 10);
  const char* zero_budget = std::getenv("SAIL_AGENT_ZERO_BUDGET");
  const Extinction punished = Extinguish(two, -1, 40);
  const Extinction zero = Extinguish(two, 0, zero_budget ? std::atoi(zero_budget) : 150);
  std::printf("[ihdr] two-level: punishment stops at trial %d, zero reward at trial %d (acted %d times)\n",
              punished.trials_to_stop, zero.trials_to_stop, zero.acted);
  ASSERT_GT(zero.trials_to_stop, 0) << "zero reward never extinguished the behaviour";
  EXPECT_GT(zero.trials_to_stop, punished.trials_to_stop);
}

// value.evidence_decay through extinction, where level 2 gates the punished
// command: every tick's proposal is the rule's (tests/agent/harness.h,
// CheckEvidenceRule), gated proposals clear their sums, and punishment still
// stops the behaviour.
TEST_P(ExtinctionTest, EvidenceRuleHoldsWhileLevelTwoGates) {
  Options o;
  o.ablate.ihdr = GetParam();
  o.params.value.evidence_decay = 0.9;
  o.params.value.evidence_theta = 0.35;
  const Extinction e = Extinguish(o, -1, 40);
  const EvidenceCheck ev = CheckEvidenceRule(e.log, o.params.value);
  std::printf("[%s] evidence: stops at trial %d (%d punished); %d ticks summed, %d proposals by evidence alone, "
              "%d gated resets, %d ticks whose proposal differs from the rule's\n",
              GetParam() ? "nn" : "ihdr", e.trials_to_stop, e.punished, ev.summed, ev.by_evidence, ev.gated_resets,
              ev.mismatches);
  EXPECT_EQ(ev.mismatches, 0);
  EXPECT_GT(ev.gated_resets, 0);
  EXPECT_GT(e.trials_to_stop, 0) << "behaviour never stopped";
}

INSTANTIATE_TEST_SUITE_P(Regressors, ExtinctionTest, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& i) { return i.param ? "nn" : "ihdr"; });

}  // namespace
}  // namespace sail::engine::testing
