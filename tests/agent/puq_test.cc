// Item 1 of issue 4: the PUQ alone reproduces the paper's Fig. 11, plus the
// queue mechanics the agent relies on.
#include "engine/agent/puq.h"

#include <algorithm>
#include <cstdio>

#include <gtest/gtest.h>

#include "engine/agent/params.h"

namespace sail::engine {
namespace {

constexpr int kT = 80, kT0 = 40, kWidth = 5;

struct Peak {
  int offset;    // relative to the pulse start
  double value;
};

Peak PeakBefore(const std::vector<double>& v) {
  Peak p{0, -1};
  for (int t = 0; t < kT; ++t) {
    if (v[static_cast<size_t>(t)] > p.value) p = {t - kT0, v[static_cast<size_t>(t)]};
  }
  return p;
}

TEST(PuqTest, DefaultsReproduceFig11Peak) {
  const PuqParams p = DefaultAgentParams().puq1;
  const std::vector<double> v = SimulatePulse(p, kT, kT0, kWidth);
  const Peak peak = PeakBefore(v);
  std::printf("Fig. 11 (gamma %.3f, mu %.1f, L %d): peak %.3f at offset %d; curve -10..+4:", p.gamma, p.mu, p.length,
              peak.value, peak.offset);
  for (int t = kT0 - 10; t < kT0 + 5; ++t) std::printf(" %.2f", v[static_cast<size_t>(t)]);
  std::printf("\n");
  // "At an earlier time instance, the model predicts about 65% of the information."
  EXPECT_LT(peak.offset, 0);
  EXPECT_NEAR(peak.value, 0.65, 0.03);
  // Nothing is predicted long before (beyond the queue) nor leaks after the pulse.
  EXPECT_LT(v[static_cast<size_t>(kT0 - 35)], 0.05);
  EXPECT_LT(v[static_cast<size_t>(kT0 + kWidth + 1)], 1e-9);
}

TEST(PuqTest, LargerMuLearnsFaster) {
  // "A larger mu enables the model to use higher weight for the newly
  // propagated data (faster learning)": after one pass, more of the future
  // has reached the contexts 10 ticks before the pulse.
  PuqParams p = DefaultAgentParams().puq1;
  double last = -1;
  for (double mu : {0.0, 1.0, 2.0, 3.0}) {
    p.mu = mu;
    const std::vector<double> v = SimulatePulse(p, kT, kT0, kWidth);
    const double early = v[static_cast<size_t>(kT0 - 10)];
    std::printf("mu %.1f: value 10 ticks early %.3f, peak %.3f at %d\n", mu, early, PeakBefore(v).value,
                PeakBefore(v).offset);
    EXPECT_GT(early, last);
    last = early;
  }
}

TEST(PuqTest, LargerGammaKeepsMore) {
  PuqParams p = DefaultAgentParams().puq1;
  double last = -1;
  for (double g : {0.9, 0.95, 0.98, 0.99}) {
    p.gamma = g;
    const double peak = PeakBefore(SimulatePulse(p, kT, kT0, kWidth)).value;
    EXPECT_GT(peak, last);
    last = peak;
  }
}

TEST(PuqTest, QueueLengthMattersLittle) {
  PuqParams p = DefaultAgentParams().puq1;
  double lo = 1, hi = 0;
  for (int len : {20, 30, 50}) {
    p.length = len;
    const Peak peak = PeakBefore(SimulatePulse(p, kT, kT0, kWidth));
    std::printf("L %d: peak %.3f at %d\n", len, peak.value, peak.offset);
    lo = std::min(lo, peak.value);
    hi = std::max(hi, peak.value);
  }
  EXPECT_LT(hi - lo, 0.2);
}

TEST(PuqTest, QueueDropsOldestAndCreditsLatestActionStart) {
  Puq q(3);
  for (uint32_t i = 0; i < 5; ++i) q.Push(PuqItem{i, 0, 1, 0, i == 2 || i == 3});
  ASSERT_EQ(q.size(), 3);
  EXPECT_EQ(q.at(0).prototype, 2u);
  EXPECT_EQ(q.at(2).prototype, 4u);
  EXPECT_EQ(q.CreditActionStart(-1.0f), 1);  // item with prototype 3
  EXPECT_FLOAT_EQ(q.at(1).reward, -1.0f);
  q.Clear();
  EXPECT_EQ(q.CreditActionStart(1.0f), -1);
}

}  // namespace
}  // namespace sail::engine
