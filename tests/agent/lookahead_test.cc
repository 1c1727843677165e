// The look-ahead PUQ (puq.lookahead = 1, 2) and the action-share rule
// (value.action_share), on one Lbe with brute-force trees and hand-made
// inputs: each input is its own prototype, so every figure below follows from
// the update rules in engine/agent/params.h alone.
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "engine/agent/core.h"
#include "engine/agent/lbe.h"

namespace sail::engine {
namespace {

constexpr int kK = 2;         // effectors
constexpr int kS = 2;         // sensation floats
constexpr int kDim = 8;       // input dimension
constexpr int kLength = 5;    // PUQ length

class LookaheadTest : public ::testing::Test {
 protected:
  void Make(int lookahead, double share = 0, double rival = 0, int blur_rival = 0, bool with_rtree = false) {
    params_ = DefaultAgentParams();
    params_.value.action_share = share;
    params_.value.rival_margin = rival;
    params_.value.blur_rival = blur_rival;
    PuqParams puq = params_.puq1;
    puq.length = kLength;
    puq.lookahead = lookahead;
    layout_.effectors = kK;
    layout_.sensation_dim = kS;
    layout_.capacity = params_.primed.capacity;
    TreeSpec spec;
    spec.shape = {kDim, static_cast<uint32_t>(kK + kS), static_cast<uint32_t>(layout_.payload_bytes())};
    spec.params = params_.trees.l1;
    spec.brute_force = true;
    auto factory = MakeTreeFactory("");
    spec.name = "l1.p";
    auto p = factory(spec);
    ASSERT_TRUE(p.ok()) << p.status().ToString();
    std::unique_ptr<Regressor> r;
    if (with_rtree) {
      spec.name = "l1.r";
      auto rt = factory(spec);
      ASSERT_TRUE(rt.ok()) << rt.status().ToString();
      r = std::move(rt).value();
    }
    lbe_ = std::make_unique<Lbe>("l1", layout_, params_, puq, std::move(r), std::move(p).value());
  }

  // Input i: far from every other (distance 10·√2), so it is its own prototype.
  static std::vector<float> X(int i) {
    std::vector<float> x(kDim, 0.0f);
    x[static_cast<size_t>(i % kDim)] = 10.0f;
    return x;
  }

  // One tick: recall, then learn with `action` executed (0 = none) and
  // `reward` sensed.
  LbeRecall Tick(int input, int action = 0, bool imposed = false, float reward = 0) {
    const std::vector<float> x = X(input);
    LbeRecall rec;
    lbe_->Recall(x, &rec);
    std::vector<float> executed(kK, 0.0f), sensation(kS, 0.0f);
    if (action > 0) executed[static_cast<size_t>(action - 1)] = 1.0f;
    LbeLearnInput in;
    in.x = x;
    in.sensation = sensation;
    in.executed = executed;
    in.imposed = imposed;
    in.action_start = imposed;
    in.reward = reward;
    EXPECT_TRUE(lbe_->Learn(in).ok());
    return rec;
  }

  LbeRecall Recall(int input) {
    const std::vector<float> x = X(input);
    LbeRecall rec;
    lbe_->Recall(x, &rec);
    return rec;
  }

  // The first entry of the prototype `input` was learned as.
  PrimedEntry Entry(int input) {
    const LbeRecall rec = Recall(input);
    EXPECT_TRUE(rec.p.found);
    PrimedList list(lbe_->ptree()->Payload(rec.p.prototype), layout_);
    return list.at(0);
  }

  double gamma() const { return params_.puq1.gamma; }

  // Input 0's P-tree prototype gets two entries: a clear action 1 at value 1,
  // and `second` (its two action components) at value `v`. Returns the recall.
  LbeRecall RecallWithTwoEntries(std::array<float, 2> second, float v) {
    Tick(0, 1, true);
    Tick(0, 2, true);
    const LbeRecall r0 = Recall(0);
    EXPECT_TRUE(r0.p.found);
    PrimedList list(lbe_->ptree()->Payload(r0.p.prototype), layout_);
    EXPECT_EQ(list.size(), 2);
    for (int s = 0; s < list.size(); ++s) {
      PrimedEntry e = list.at(s);
      e.action()[0] = s == 0 ? 1.0f : second[0];
      e.action()[1] = s == 0 ? 0.0f : second[1];
      e.set_value(s == 0 ? 1.0f : v);
    }
    return Recall(0);
  }

  AgentParams params_;
  PrimedLayout layout_;
  std::unique_ptr<Lbe> lbe_;
};

// Four idle contexts, then an imposed action: one pass carries the action's
// value 1 back to the oldest as γ^4 (μ = 2: the first update has w = 1), and
// the action with it. Eq. (13)'s sweep has by then updated the oldest four
// times towards neighbours that were still 0, so it holds much less.
TEST_F(LookaheadTest, OnePassCarriesValueAcrossTheWholeQueue) {
  for (int mode : {1, 2}) {
    Make(mode);
    for (int i = 0; i < kLength - 1; ++i) Tick(i);
    Tick(kLength - 1, 1, /*imposed=*/true);
    const LbeRecall r = Recall(0);
    ASSERT_TRUE(r.p.found);
    EXPECT_NEAR(r.p.value, std::pow(gamma(), 4), 1e-5) << "mode " << mode;
    EXPECT_EQ(r.p.action, 1) << "mode " << mode;
    EXPECT_NEAR(r.p.strength, std::pow(gamma(), 4), 1e-5) << "mode " << mode;
  }
  Make(0);
  for (int i = 0; i < kLength - 1; ++i) Tick(i);
  Tick(kLength - 1, 1, true);
  const LbeRecall r = Recall(0);
  ASSERT_TRUE(r.p.found);
  EXPECT_LT(r.p.value, 0.6 * std::pow(gamma(), 4));
}

// A valued but ambiguous context (primed half to action 1, half to 2) sits
// between the oldest and a clear action 2: the value comes from the ambiguous
// one (it is worth more), the action from the clear one.
TEST_F(LookaheadTest, AnAmbiguousContextDoesNotBlurAClearActionBehindIt) {
  Make(1, /*share=*/0.6);
  Tick(1);  // creates the prototype of input 1, then make it ambiguous
  PrimedEntry amb = Entry(1);
  amb.set_value(0.999f);
  amb.action()[0] = 0.5f;
  amb.action()[1] = 0.5f;
  lbe_->ResetChains();
  Tick(0);
  Tick(1);
  Tick(2);
  Tick(3);
  Tick(4, 2, /*imposed=*/true);
  const LbeRecall r = Recall(0);
  ASSERT_TRUE(r.p.found);
  EXPECT_NEAR(r.p.value, gamma() * 0.999, 1e-5);  // via the ambiguous context
  EXPECT_EQ(r.p.action, 2);
  EXPECT_NEAR(r.p.strength, std::pow(gamma(), 4), 1e-5);
  // Nearer and stronger than the clear one (0.5·γ against 0.45·γ³), the
  // ambiguous context would win the action without the share rule. (Both
  // entries stay within action_match of "no action", so the idle ticks of
  // the pass learn them and not new entries.)
  for (double share : {0.0, 0.6}) {
    Make(1, share);
    Tick(1);
    Tick(3);
    amb = Entry(1);
    amb.set_value(0.999f);
    amb.action()[0] = 0.5f;
    amb.action()[1] = 0.5f;
    PrimedEntry weak = Entry(3);
    weak.set_value(0.5f);
    weak.action()[1] = 0.45f;
    lbe_->ResetChains();
    for (int i = 0; i < kLength; ++i) Tick(i);
    PrimedEntry e = Entry(0);
    EXPECT_NEAR(e.action()[0], share == 0 ? gamma() * 0.5 : 0.0, 1e-5) << "share " << share;
    EXPECT_NEAR(e.action()[1], share == 0 ? gamma() * 0.5 : std::pow(gamma(), 3) * 0.45, 1e-5) << "share " << share;
  }
}

// A run of one context with value 0.8: mode 1 lets the run sustain itself
// (target γ·0.8), mode 2 does not (nothing else follows: target 0).
TEST_F(LookaheadTest, ModeTwoKeepsAnEntryFromBeingItsOwnFuture) {
  for (int mode : {1, 2}) {
    Make(mode);
    Tick(0);
    Entry(0).set_value(0.8f);
    lbe_->ResetChains();
    for (int i = 0; i < kLength; ++i) Tick(0);
    EXPECT_NEAR(Entry(0).value(), mode == 1 ? gamma() * 0.8 : 0.0, 1e-5) << "mode " << mode;
  }
}

// value.action_share: an entry primed 0.5 / 0.45 proposes action 1 without
// the rule and nothing with share 0.6 (0.5 < 0.6 · 0.95).
TEST_F(LookaheadTest, ActionShareSilencesAnAmbiguousEntry) {
  for (double share : {0.0, 0.6}) {
    Make(0, share);
    Tick(0);
    PrimedEntry e = Entry(0);
    e.set_value(1.0f);
    e.action()[0] = 0.5f;
    e.action()[1] = 0.45f;
    const LbeRecall r = Recall(0);
    ASSERT_TRUE(r.p.found);
    EXPECT_EQ(r.p.action, share == 0 ? 1 : 0) << "share " << share;
  }
}

// value.rival_margin: a prototype primed for action 1 (value 1) and, in
// another entry, for action 2 proposes 1 only while 1's confidence is at least
// (1 + margin) times 2's: with margin 0.5, a rival at 0.8 silences it (1 < 1.2)
// and a rival at 0.6 does not (1 >= 0.9).
TEST_F(LookaheadTest, RivalMarginSilencesAContextPrimedForTwoActions) {
  struct Case {
    double margin;
    float rival;
    int expect;
  };
  for (const Case c : {Case{0, 0.8f, 1}, Case{0.5, 0.8f, 0}, Case{0.5, 0.6f, 1}}) {
    Make(0, 0, c.margin);
    const LbeRecall r = RecallWithTwoEntries({0.0f, 1.0f}, c.rival);
    EXPECT_EQ(r.p.action, 1) << "the tree's own best entry is unchanged";
    EXPECT_EQ(r.action, c.expect) << "margin " << c.margin << " rival " << c.rival;
  }
}

// value.blur_rival: an entry primed half to 1, half to 2 (valued, but failing
// action_share) is "an action follows, not clear which". With the rule it is
// a rival to every action: a clear action 1 at value 1 beside a blurred entry
// at 0.8 is silenced (1 < 1.5 · 0.8) and fires beside one at 0.6 (1 >= 0.9);
// without the rule a blurred entry rivals nothing.
TEST_F(LookaheadTest, BlurredEntryRivalsEveryActionWhenAsked) {
  struct Case {
    int blur;
    float blurred;
    int expect;
  };
  for (const Case c : {Case{0, 0.8f, 1}, Case{1, 0.8f, 0}, Case{1, 0.6f, 1}}) {
    Make(0, /*share=*/0.6, /*rival=*/0.5, c.blur);
    const LbeRecall r = RecallWithTwoEntries({0.5f, 0.5f}, c.blurred);
    EXPECT_EQ(r.p.action, 1) << "the tree's own best entry is unchanged";
    EXPECT_EQ(r.action, c.expect) << "blur_rival " << c.blur << " blurred " << c.blurred;
  }
}

// A reward sensed on the tick an action begins answers what came before: it
// is credited to the earlier action start (input 0, action 1), not to the
// action that begins with it (input 1, action 2, which keeps its imposed
// value 1).
TEST_F(LookaheadTest, RewardIsCreditedToTheActionStartBeforeItsTick) {
  float control = 0;
  for (float reward : {0.0f, -1.0f}) {
    Make(0);
    Tick(0, 1, /*imposed=*/true);
    Tick(1, 2, /*imposed=*/true, reward);
    if (reward == 0) {
      control = Entry(0).value();
      continue;
    }
    EXPECT_LT(Entry(0).value(), control - 0.5f) << "the earlier start took the punishment";
    EXPECT_FLOAT_EQ(Entry(1).value(), 1.0f) << "the start on the reward's own tick did not";
  }
  // The R-tree's entry at the action start is overwritten the same way:
  // (1 − ρ)·1 + ρ·(−1) at the earlier start, the later one keeps its 1.
  Make(0, 0, 0, 0, /*with_rtree=*/true);
  Tick(0, 1, true);
  Tick(1, 2, true, -1.0f);
  const double rho = params_.value.credit_weight;
  for (int input : {0, 1}) {
    const LbeRecall rec = Recall(input);
    ASSERT_TRUE(rec.r.found);
    PrimedList list(lbe_->rtree()->Payload(rec.r.prototype), layout_);
    float best = -2;
    for (int k = 0; k < list.size(); ++k) best = std::max(best, list.at(k).value());
    if (input == 0) EXPECT_NEAR(best, (1 - rho) * 1.0 + rho * -1.0, 1e-6) << "R entry at the earlier start";
    else EXPECT_FLOAT_EQ(best, 1.0f) << "R entry at the reward's own tick";
  }
}

TEST(LookaheadParamsTest, ValidatedAndHashedOnlyWhenSet) {
  AgentParams p = DefaultAgentParams();
  Hasher h0;
  HashParams(p, h0);
  ASSERT_TRUE(SetParam(&p, "puq1.lookahead", "3").ok());
  EXPECT_FALSE(ValidateParams(p).ok());
  ASSERT_TRUE(SetParam(&p, "puq1.lookahead", "1").ok());
  EXPECT_TRUE(ValidateParams(p).ok());
  Hasher h1;
  HashParams(p, h1);
  EXPECT_NE(h0.Digest(), h1.Digest());
  p = DefaultAgentParams();
  ASSERT_TRUE(SetParam(&p, "value.action_share", "1.5").ok());
  EXPECT_FALSE(ValidateParams(p).ok());
  p = DefaultAgentParams();
  ASSERT_TRUE(SetParam(&p, "value.rival_margin", "-1").ok());
  EXPECT_FALSE(ValidateParams(p).ok());
  // The look-ahead is off by default; the share and rival rules are on
  // (session 5, docs/agent.md "Parameters"), and both are in the hash.
  p = DefaultAgentParams();
  EXPECT_EQ(p.puq1.lookahead, 0);
  EXPECT_EQ(p.value.action_share, 0.6);
  EXPECT_EQ(p.value.rival_margin, 0.5);
  EXPECT_EQ(p.value.blur_rival, 0);
  ASSERT_TRUE(SetParam(&p, "value.blur_rival", "2").ok());
  EXPECT_FALSE(ValidateParams(p).ok());
  {
    AgentParams q = DefaultAgentParams();
    ASSERT_TRUE(SetParam(&q, "value.blur_rival", "1").ok());
    EXPECT_TRUE(ValidateParams(q).ok());
    Hasher ha, hb;
    HashParams(DefaultAgentParams(), ha);
    HashParams(q, hb);
    EXPECT_NE(ha.Digest(), hb.Digest()) << "blur_rival";
  }
  p = DefaultAgentParams();
  for (const char* knob : {"value.action_share", "value.rival_margin"}) {
    AgentParams q = DefaultAgentParams();
    ASSERT_TRUE(SetParam(&q, knob, "0").ok());
    Hasher ha, hb;
    HashParams(DefaultAgentParams(), ha);
    HashParams(q, hb);
    EXPECT_NE(ha.Digest(), hb.Digest()) << knob;
  }
}

}  // namespace
}  // namespace sail::engine
