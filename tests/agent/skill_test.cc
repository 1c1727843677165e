// Items 3-5 of issue 4: basic skill, task transfer, and the ablations that
// break transfer, on synthetic sensory streams.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "tests/agent/harness.h"

namespace sail::engine::testing {
namespace {

// Trains `pairs` pairings of each (pattern, action), interleaved.
void TrainBasic(Harness& h, const std::vector<std::pair<Pattern, int>>& skills, int pairs) {
  h.Silence(40);
  for (int r = 0; r < pairs; ++r) {
    for (const auto& [p, a] : skills) {
      h.Play(p);
      h.Impose(a);
      h.Silence(kGapTicks);
    }
  }
}

struct Trial {
  int hits = 0, wrong = 0, silence_fires = 0, trials = 0;
};

// Plays fresh noisy variants; a hit is the expected action within the pattern
// or the 30 ticks after it and no other action.
Trial TestSkill(Harness& h, const std::vector<std::pair<Pattern, int>>& skills, int reps) {
  Trial t;
  for (int r = 0; r < reps; ++r) {
    for (const auto& [p, a] : skills) {
      const size_t s = h.now();
      h.Play(p);
      h.Silence(kGapTicks);
      const size_t win_end = s + kPatternTicks + 30;
      const bool hit = h.Count(s, win_end, a) > 0;
      int other = 0;
      for (int b = 1; b <= 3; ++b) if (b != a) other += h.Count(s, win_end, b);
      t.hits += (hit && other == 0) ? 1 : 0;
      t.wrong += other > 0 ? 1 : 0;
      // After the response window (an action lasts ~20 ticks), silence must stay silent.
      t.silence_fires += h.Count(win_end + 20, h.now(), 0);
      ++t.trials;
    }
  }
  return t;
}

void Dump(const Harness& h, size_t from, size_t to) {
  for (size_t i = from; i < to && i < h.log().size(); ++i) {
    const CoreTelemetry& t = h.log()[i];
    std::printf("%5zu ex=%d prop=%d r=%d(%.3f v%.2f s%.2f) p=%d(%.3f v%.2f s%.2f) win=%d v2=%.3f g=%d att=%d ea=%.3f eb=%.3f m=%.2f\n", i,
                t.executed_action, t.proposed_action, t.r_action, t.r_confidence, t.r_value, t.r_strength, t.p_action, t.p_confidence, t.p_value, t.p_strength,
                t.winner_tree, t.l2_value, t.gated, t.attention, t.eligibility_audio, t.eligibility_action,
                h.audio_magnitude()[i]);
  }
}

class SkillTest : public ::testing::TestWithParam<bool> {};  // param: brute force

TEST_P(SkillTest, BasicSkillWithinThreePairings) {
  Options o;
  o.ablate.ihdr = GetParam();
  Harness h(o);
  ASSERT_TRUE(h.ok()) << h.status().ToString();
  const std::vector<std::pair<Pattern, int>> skills = {{Pattern::Make(1), 1}, {Pattern::Make(2), 2},
                                                       {Pattern::Make(3), 3}};
  TrainBasic(h, skills, 3);
  ASSERT_TRUE(h.status().ok()) << h.status().ToString();
  if (getenv("SAIL_AGENT_DUMP_TRAIN")) Dump(h, 1700, 1760);
  h.core().SetFrozen(true);
  const size_t s = h.now();
  const Trial t = TestSkill(h, skills, 7);
  if (getenv("SAIL_AGENT_DUMP")) Dump(h, s, s + 260);
  std::printf("[%s] basic skill:", GetParam() ? "nn" : "ihdr");
  std::printf(" %d/%d hits, %d wrong, %d silence fires\n", t.hits, t.trials, t.wrong, t.silence_fires);
  EXPECT_GE(t.hits * 100, 95 * t.trials);
  EXPECT_EQ(t.silence_fires, 0);
}

// Runs silence until the agent's current action has ended (at most `limit`
// ticks); returns whether an action was seen and ended.
bool UntilActionEnds(Harness& h, int limit, size_t since) {
  bool seen = h.Count(since, h.now(), 0) > 0;
  for (int i = 0; i < limit; ++i) {
    const int a = h.log().empty() ? 0 : h.log().back().executed_action;
    if (a != 0) seen = true;
    if (seen && a == 0) return true;
    h.Silence(1);
  }
  return false;
}

struct TransferResult {
  int first = 0, chain = 0, trials = 0, training_a = 0;
};

// Step 1 (basic skills A->a, B->b, 3 pairings), step 2 (`practice` times: C,
// then A, which elicits a, then B at a's end, which elicits b), then the test:
// C alone, `tests` times, frozen.
TransferResult RunTransfer(const Options& o, int practice, int tests, bool dump = false) {
  Harness h(o);
  EXPECT_TRUE(h.ok()) << h.status().ToString();
  TransferResult res;
  if (!h.ok()) return res;
  const Pattern A = Pattern::Make(1), B = Pattern::Make(2), C = Pattern::Make(7);
  TrainBasic(h, {{A, 1}, {B, 2}}, 3);
  for (int r = 0; r < practice; ++r) {
    const size_t s = h.now();
    h.Play(C);
    // The teacher's hint A, unless C already elicited the action (then the
    // transfer is working and the teacher just waits for its end).
    if (h.Count(s, h.now(), 1) == 0) h.Play(A);
    const bool ended = UntilActionEnds(h, 60, s);
    res.training_a += (h.Count(s, h.now(), 1) > 0) ? 1 : 0;
    if (ended) h.PlayAndComplete(B, 2);
    if (dump && r == practice - 1) Dump(h, s, s + 130);
    h.Silence(kGapTicks);
  }
  h.core().SetFrozen(true);
  for (int r = 0; r < tests; ++r) {
    const size_t s = h.now();
    h.Play(C);
    h.Silence(kGapTicks);
    const long fa = h.First(s, s + kPatternTicks + 30, 1);
    const long fb = fa < 0 ? -1 : h.First(static_cast<size_t>(fa), static_cast<size_t>(fa) + 80, 2);
    res.first += fa >= 0 ? 1 : 0;
    res.chain += (fa >= 0 && fb > fa) ? 1 : 0;
    ++res.trials;
    if (dump && r == 0) Dump(h, s, s + 120);
  }
  EXPECT_TRUE(h.status().ok()) << h.status().ToString();
  return res;
}

TEST_P(SkillTest, TaskTransferFullAgent) {
  Options o;
  o.ablate.ihdr = GetParam();
  const TransferResult r = RunTransfer(o, 6, 10, getenv("SAIL_AGENT_DUMP") != nullptr);
  std::printf("[%s] ", GetParam() ? "nn" : "ihdr");
  std::printf("transfer (full): training a %d/6; test C -> a %d/%d, C -> a then b %d/%d\n", r.training_a, r.first,
              r.trials, r.chain, r.trials);
  EXPECT_GE(r.chain * 10, 9 * r.trials);
}

// Item 5: the same stream without the P-tree, and without attention.
TEST_P(SkillTest, TransferFailsWithoutPtree) {
  Options o;
  o.ablate.ihdr = GetParam();
  o.ablate.ptree = true;
  const TransferResult r = RunTransfer(o, 6, 10);
  std::printf("[%s] ", GetParam() ? "nn" : "ihdr");
  std::printf("transfer (--ablate ptree): training a %d/6; test C -> a %d/%d, C -> a then b %d/%d\n", r.training_a,
              r.first, r.trials, r.chain, r.trials);
  EXPECT_LE(r.chain * 10, 2 * r.trials);
}

TEST_P(SkillTest, TransferFailsWithoutAttention) {
  Options o;
  o.ablate.ihdr = GetParam();
  o.ablate.attention = true;
  const TransferResult r = RunTransfer(o, 6, 10);
  std::printf("[%s] ", GetParam() ? "nn" : "ihdr");
  std::printf("transfer (--ablate attention): training a %d/6; test C -> a %d/%d, C -> a then b %d/%d\n",
              r.training_a, r.first, r.trials, r.chain, r.trials);
  EXPECT_LE(r.chain * 10, 2 * r.trials);
}

// Three basic skills trained with 3 pairings, then tested frozen (7 reps):
// the harness and its trial score, the test starting at tick `test_start`.
struct FrozenSkillRun {
  std::unique_ptr<Harness> h;
  size_t test_start = 0;
  Trial trial;
};
FrozenSkillRun TrainAndTestThreeSkills(const Options& o) {
  FrozenSkillRun r;
  r.h = std::make_unique<Harness>(o);
  if (!r.h->ok()) return r;
  const std::vector<std::pair<Pattern, int>> skills = {{Pattern::Make(1), 1}, {Pattern::Make(2), 2},
                                                       {Pattern::Make(3), 3}};
  TrainBasic(*r.h, skills, 3);
  r.h->core().SetFrozen(true);
  r.test_start = r.h->now();
  r.trial = TestSkill(*r.h, skills, 7);
  return r;
}

// value.confirm_ticks = N: an action the agent starts on its own is executed
// only after level 1 proposed it (and level 2 passed it) in N + 1 consecutive
// ticks. Without the rule a start is the first tick of its proposal, so the
// check below fails for the rule's absence as well as for an off-by-one.
TEST_P(SkillTest, OwnActionStartsOnlyAfterConfirmTicksOfTheSameProposal) {
  for (int confirm : {0, 2}) {
    Options o;
    o.ablate.ihdr = GetParam();
    o.params.value.confirm_ticks = confirm;
    const FrozenSkillRun run = TrainAndTestThreeSkills(o);
    ASSERT_TRUE(run.h->ok()) << run.h->status().ToString();
    ASSERT_TRUE(run.h->status().ok()) << run.h->status().ToString();
    const Harness& h = *run.h;
    const size_t s = run.test_start;
    const Trial& t = run.trial;
    int starts = 0, confirmed = 0;
    for (size_t i = s + static_cast<size_t>(confirm) + 1; i < h.now(); ++i) {
      const int a = h.log()[i].executed_action;
      if (a == 0 || a == h.log()[i - 1].executed_action) continue;
      ++starts;  // nothing is imposed in the frozen test: every start is the agent's own
      bool held = true;
      for (int k = 0; k <= confirm; ++k) {
        const CoreTelemetry& e = h.log()[i - static_cast<size_t>(k)];
        held = held && e.proposed_action == a && !e.gated;
      }
      // Before the start, the proposal was not yet confirmed: its run began
      // exactly `confirm` ticks earlier.
      const CoreTelemetry& before = h.log()[i - static_cast<size_t>(confirm) - 1];
      const bool fresh = before.proposed_action != a || before.gated;
      confirmed += held && fresh ? 1 : 0;
    }
    std::printf("[%s] confirm_ticks %d: %d/%d hits, %d wrong, %d silence fires; %d own starts, %d after exactly %d+1 "
                "proposing ticks\n",
                GetParam() ? "nn" : "ihdr", confirm, t.hits, t.trials, t.wrong, t.silence_fires, starts, confirmed,
                confirm);
    EXPECT_GE(starts, t.trials / 2);
    EXPECT_EQ(confirmed, starts);
    EXPECT_GE(t.hits * 100, 95 * t.trials);
    EXPECT_EQ(t.silence_fires, 0);
  }
}

// value.max_run_ticks = N: an action the agent runs on its own stops after N
// ticks and starts again only after level 1 has stopped proposing it. The
// synthetic skills' own runs last about 20 ticks, so N = 8 stops them.
TEST_P(SkillTest, OwnActionStopsAfterMaxRunTicksUntilNoLongerProposed) {
  constexpr int kMax = 8;
  Options o;
  o.ablate.ihdr = GetParam();
  o.params.value.max_run_ticks = kMax;
  const FrozenSkillRun frozen = TrainAndTestThreeSkills(o);
  ASSERT_TRUE(frozen.h->ok()) << frozen.h->status().ToString();
  ASSERT_TRUE(frozen.h->status().ok()) << frozen.h->status().ToString();
  const Harness& h = *frozen.h;
  const size_t s = frozen.test_start;
  const Trial& t = frozen.trial;
  int runs = 0, longest = 0, stopped = 0, bad_restarts = 0;
  int run = 0, stopped_action = 0;
  bool lapsed = true;
  for (size_t i = s; i < h.now(); ++i) {
    const CoreTelemetry& e = h.log()[i];
    const int prev = i > s ? h.log()[i - 1].executed_action : 0;
    const int a = e.executed_action;
    if (a != 0 && a != prev) {
      ++runs;
      if (a == stopped_action && !lapsed) ++bad_restarts;  // restarted while still proposed
    }
    run = a == 0 ? 0 : (a == prev ? run + 1 : 1);
    longest = std::max(longest, run);
    if (a == 0 && prev != 0 && run == 0 && i > s) {
      // The run of `prev` ended here. It was stopped by the rule if it had
      // lasted kMax ticks and level 1 still proposes it.
      int len = 0;
      for (size_t j = i; j > s && h.log()[j - 1].executed_action == prev; --j) ++len;
      if (len == kMax && e.proposed_action == prev && !e.gated) {
        ++stopped;
        stopped_action = prev;
        lapsed = false;
      }
    }
    if (stopped_action != 0 && (e.proposed_action != stopped_action || e.gated)) lapsed = true;
  }
  std::printf("[%s] max_run_ticks %d: %d/%d hits, %d wrong; %d own runs, longest %d ticks, %d stopped by the rule, "
              "%d restarted while still proposed\n",
              GetParam() ? "nn" : "ihdr", kMax, t.hits, t.trials, t.wrong, runs, longest, stopped, bad_restarts);
  EXPECT_GE(runs, t.trials / 2);
  EXPECT_EQ(longest, kMax);
  EXPECT_GE(stopped, t.trials / 2);
  EXPECT_EQ(bad_restarts, 0);
  EXPECT_GE(t.hits * 100, 95 * t.trials);
}

// value.min_run_ticks = N: a run goes on while level 1 proposes no action at
// all until it has lasted N ticks, and a punishment during a run ends it as
// soon as its proposal lapses. The synthetic skills' own runs last about 20
// ticks while proposed, so N = 28 lengthens them: without the rule the first
// check fails, and without the punishment clause the last one does.
TEST_P(SkillTest, OwnRunLastsMinRunTicksUnlessPunished) {
  constexpr int kMin = 28;
  Options o;
  o.ablate.ihdr = GetParam();
  o.params.value.min_run_ticks = kMin;
  const FrozenSkillRun frozen = TrainAndTestThreeSkills(o);
  ASSERT_TRUE(frozen.h->ok()) << frozen.h->status().ToString();
  Harness& h = *frozen.h;
  const Trial& t = frozen.trial;
  // A run that ended into no action while nothing was proposed, before kMin.
  auto short_lapses = [&](size_t from, size_t to, int* runs, int* carried) {
    int bad = 0, run = 0;
    for (size_t i = from; i < to; ++i) {
      const CoreTelemetry& e = h.log()[i];
      const int prev = i > from ? h.log()[i - 1].executed_action : 0;
      if (e.executed_action != 0 && e.executed_action != prev) ++*runs;
      if (e.executed_action != 0 && e.proposed_action == 0) ++*carried;
      if (prev != 0 && e.executed_action == 0 && e.proposed_action == 0 && run < kMin) ++bad;
      run = e.executed_action == 0 ? 0 : (e.executed_action == prev ? run + 1 : 1);
    }
    return bad;
  };
  int runs = 0, carried = 0;
  const int bad = short_lapses(frozen.test_start, h.now(), &runs, &carried);
  std::printf("[%s] min_run_ticks %d: %d/%d hits, %d wrong, %d silence fires; %d own runs, %d ticks carried on "
              "unproposed, %d ended early\n",
              GetParam() ? "nn" : "ihdr", kMin, t.hits, t.trials, t.wrong, t.silence_fires, runs, carried, bad);
  EXPECT_GE(runs, t.trials / 2);
  EXPECT_GE(carried, runs);  // carried ticks: at least one per run on average
  EXPECT_EQ(bad, 0);
  EXPECT_GE(t.hits * 100, 95 * t.trials);
  // Punished on the second tick of every run: no tick of it is carried on
  // after the press.
  const std::vector<std::pair<Pattern, int>> skills = {{Pattern::Make(1), 1}, {Pattern::Make(2), 2},
                                                       {Pattern::Make(3), 3}};
  std::mt19937_64 g(11);
  std::vector<size_t> presses;  // the ticks pressed on
  for (int r = 0; r < 3; ++r) {
    for (const auto& [p, a] : skills) {
      for (int k = 0; k < kPatternTicks + kGapTicks; ++k) {
        const size_t n = h.log().size();
        const int last = n > 0 ? h.log()[n - 1].executed_action : 0;
        const bool second = last != 0 && n >= 2 && h.log()[n - 2].executed_action != last;
        const std::array<float, 13> f = k < p.ticks ? p.Frame(k, o.pattern_noise, g) : h.SilenceFrame();
        if (second) presses.push_back(n);
        h.Step(f, 0, second ? -1 : 0);
      }
    }
  }
  const int punished = static_cast<int>(presses.size());
  // Ticks from a press on that executed the punished run's action unproposed.
  int carried_after = 0;
  for (size_t i : presses) {
    const int run = h.log()[i - 1].executed_action;
    for (; i < h.now() && h.log()[i].executed_action == run; ++i) carried_after += h.log()[i].proposed_action == 0;
  }
  // Unpunished again: a press belongs to its run only, so runs are carried on
  // again (a flag that never reset would carry none).
  const size_t again = h.now();
  for (int r = 0; r < 3; ++r) {
    for (const auto& [p, a] : skills) {
      h.Play(p);
      h.Silence(kGapTicks);
    }
  }
  int runs_again = 0, carried_again = 0;
  (void)short_lapses(again, h.now(), &runs_again, &carried_again);
  std::printf("[%s] min_run_ticks %d, punished runs: %d presses, %d ticks carried on after a press; then %d "
              "unpunished runs, %d ticks carried on\n",
              GetParam() ? "nn" : "ihdr", kMin, punished, carried_after, runs_again, carried_again);
  ASSERT_TRUE(h.status().ok()) << h.status().ToString();
  EXPECT_GE(punished, 3);
  EXPECT_EQ(carried_after, 0);
  EXPECT_GE(runs_again, 3);
  EXPECT_GE(carried_again, runs_again);
}

// value.min_run_ticks never carries a run past value.max_run_ticks: with
// N = 28 and a cap of 10, an action imposed for 4 ticks in silence (where
// nothing is proposed) is carried on to exactly 10 ticks, not 28.
TEST_P(SkillTest, CarriedRunStopsAtMaxRunTicks) {
  Options o;
  o.ablate.ihdr = GetParam();
  o.params.value.min_run_ticks = 28;
  o.params.value.max_run_ticks = 10;
  const FrozenSkillRun frozen = TrainAndTestThreeSkills(o);
  ASSERT_TRUE(frozen.h->ok()) << frozen.h->status().ToString();
  Harness& h = *frozen.h;
  std::vector<int> lengths;
  for (int a = 1; a <= 3; ++a) {
    const size_t s = h.now();
    for (int k = 0; k < 4; ++k) h.Step(h.SilenceFrame(), a);
    h.Silence(60);
    int len = 0;
    while (s + static_cast<size_t>(len) < h.now() && h.log()[s + static_cast<size_t>(len)].executed_action == a) ++len;
    lengths.push_back(len);
  }
  ASSERT_TRUE(h.status().ok()) << h.status().ToString();
  std::printf("[%s] min_run_ticks 28, max_run_ticks 10: runs imposed for 4 ticks last %d, %d, %d ticks\n",
              GetParam() ? "nn" : "ihdr", lengths[0], lengths[1], lengths[2]);
  for (int len : lengths) EXPECT_EQ(len, 10);
}

// value.evidence_decay: with θ out of any tick's reach, the agent acts only on
// summed evidence. Without the rule it never acts; with it, every tick's
// proposal is what the rule gives, recomputed here from the telemetry
// (decayed sums from rest, cleared while an action runs and for an action
// level 2 gates), and the skills still hit.
TEST_P(SkillTest, EvidenceAddsUpWeakRecallFromRestOnly) {
  constexpr double kDecay = 0.9, kEvidenceTheta = 0.5;
  for (double decay : {0.0, kDecay}) {
    Options o;
    o.ablate.ihdr = GetParam();
    o.params.value.theta = 1e6;
    o.params.value.evidence_decay = decay;
    o.params.value.evidence_theta = kEvidenceTheta;
    const FrozenSkillRun run = TrainAndTestThreeSkills(o);
    ASSERT_TRUE(run.h->ok()) << run.h->status().ToString();
    ASSERT_TRUE(run.h->status().ok()) << run.h->status().ToString();
    const Harness& h = *run.h;
    const Trial& t = run.trial;
    int own_starts = 0, last = 0;
    for (size_t i = run.test_start; i < h.now(); ++i) {
      const int a = h.log()[i].executed_action;
      if (a != 0 && a != last) ++own_starts;
      last = a;
    }
    const EvidenceCheck ev = CheckEvidenceRule(h.log(), o.params.value);
    std::printf("[%s] evidence_decay %.1f: %d/%d hits, %d wrong, %d silence fires; %d own starts, %d ticks summed, "
                "%d gated resets, %d ticks whose proposal differs from the rule's\n",
                GetParam() ? "nn" : "ihdr", decay, t.hits, t.trials, t.wrong, t.silence_fires, own_starts, ev.summed,
                ev.gated_resets, ev.mismatches);
    EXPECT_EQ(ev.mismatches, 0);
    if (decay == 0) {
      EXPECT_EQ(own_starts, 0);
    } else {
      EXPECT_GE(t.hits * 100, 90 * t.trials);
      EXPECT_EQ(t.silence_fires, 0);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Regressors, SkillTest, ::testing::Values(false, true),
                         [](const ::testing::TestParamInfo<bool>& i) { return i.param ? "nn" : "ihdr"; });

}  // namespace
}  // namespace sail::engine::testing
