#include "audio/mfcc.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <random>

#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

std::vector<float> Noise(size_t n, uint64_t seed, float amp = 0.3f) {
  std::mt19937_64 g(seed);
  std::vector<float> x(n);
  for (auto& v : x) v = amp * static_cast<float>(static_cast<double>(g() >> 11) * 0x1.0p-53 * 2 - 1);
  return x;
}

bool SameBits(const std::vector<MfccFrame>& a, const std::vector<MfccFrame>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(MfccFrame)) == 0);
}

TEST(MelTest, KnownValues) {
  EXPECT_NEAR(HzToMel(1000), 999.9855, 1e-3);   // mel(1000) = 999.99...
  EXPECT_GT(HzToMel(1000), 999.98);
  EXPECT_LT(HzToMel(1000), 1000.0);
  EXPECT_NEAR(HzToMel(4000), 2146.0645, 1e-3);  // mel(4000) = 2146.06...
  EXPECT_DOUBLE_EQ(HzToMel(0), 0.0);
  EXPECT_NEAR(MelToHz(HzToMel(5512.5)), 5512.5, 1e-9);
}

TEST(MfccTest, FilterBankShape) {
  MfccExtractor ex;
  // Every filter is non-empty, peaks at most 1 and sits inside 0..5512.5 Hz;
  // neighbouring triangles overlap so the weights sum to about 1 in between.
  for (int m = 0; m < MfccExtractor::kFilters; ++m) {
    double peak = 0, sum = 0;
    for (int k = 0; k < MfccExtractor::kBins; ++k) {
      peak = std::max(peak, ex.FilterWeight(m, k));
      sum += ex.FilterWeight(m, k);
    }
    EXPECT_GT(sum, 0) << "filter " << m;
    EXPECT_LE(peak, 1.0);
  }
  EXPECT_EQ(ex.FilterWeight(0, 0), 0.0);  // u = 0 = b_0: the rising edge starts at 0
  for (int k = 5; k < 115; ++k) {
    double s = 0;
    for (int m = 0; m < MfccExtractor::kFilters; ++m) s += ex.FilterWeight(m, k);
    EXPECT_NEAR(s, 1.0, 1e-9) << "bin " << k;
  }
}

TEST(MfccTest, FrameCountsAndNoPadding) {
  EXPECT_TRUE(ComputeMfcc(std::vector<float>(255, 0.1f)).empty());
  EXPECT_EQ(ComputeMfcc(std::vector<float>(256, 0.1f)).size(), 1u);
  EXPECT_EQ(ComputeMfcc(std::vector<float>(455, 0.1f)).size(), 1u);
  EXPECT_EQ(ComputeMfcc(std::vector<float>(456, 0.1f)).size(), 2u);
  EXPECT_EQ(ComputeMfcc(std::vector<float>(11025, 0.1f)).size(), (11025u - 256) / 200 + 1);
}

TEST(MfccTest, OneFramePerTickFromTheSecondTick) {
  MfccExtractor ex;
  const auto x = Noise(200 * 50, 7);
  std::vector<MfccFrame> out;
  out.reserve(64);
  for (int t = 0; t < 50; ++t) {
    const size_t before = out.size();
    ex.Push(std::span<const float>(x.data() + 200 * t, 200), &out);
    EXPECT_EQ(out.size() - before, t == 0 ? 0u : 1u) << "tick " << t;
  }
  EXPECT_EQ(ex.frames_emitted(), 49u);
  EXPECT_EQ(ex.samples_pushed(), 10000u);
}

TEST(MfccTest, StreamingEqualsWholeBitForBitRandomChunks) {
  const auto x = Noise(40000, 11);
  const auto whole = ComputeMfcc(x);
  std::mt19937_64 g(3);
  for (int trial = 0; trial < 20; ++trial) {
    MfccExtractor ex;
    std::vector<MfccFrame> out;
    size_t pos = 0;
    while (pos < x.size()) {
      // 0..1000-sample chunks, including empty and 1-sample ones.
      size_t n = static_cast<size_t>(g() % 1001);
      if (trial % 4 == 0) n = static_cast<size_t>(g() % 3);
      n = std::min(n, x.size() - pos);
      ex.Push(std::span<const float>(x.data() + pos, n), &out);
      pos += n;
    }
    ASSERT_TRUE(SameBits(whole, out)) << "trial " << trial;
  }
}

TEST(MfccTest, SilenceIsTheFloor) {
  const auto f = ComputeMfcc(std::vector<float>(1000, 0.0f));
  ASSERT_EQ(f.size(), 4u);
  // L_m = ln(1e-10) for all m: c0 = sqrt(2/26) * 26 * ln(1e-10), c_i = 0.
  EXPECT_NEAR(f[0][0], std::sqrt(2.0 / 26) * 26 * std::log(1e-10), 1e-3);
  for (int i = 1; i < 13; ++i) EXPECT_NEAR(f[0][i], 0.0, 1e-4);
}

TEST(MfccTest, GainMovesOnlyC0ByTheDocumentedAmount) {
  const auto x = Noise(5000, 5, 0.2f);
  std::vector<float> y(x.size());
  const double g = 0.1;  // -20 dB
  for (size_t i = 0; i < x.size(); ++i) y[i] = static_cast<float>(x[i] * g);
  const auto a = ComputeMfcc(x), b = ComputeMfcc(y);
  ASSERT_EQ(a.size(), b.size());
  const double shift = std::sqrt(2.0 / 26) * 26 * 2 * std::log(g);
  for (size_t t = 0; t < a.size(); ++t) {
    EXPECT_NEAR(b[t][0] - a[t][0], shift, 1e-3);
    for (int i = 1; i < 13; ++i) EXPECT_NEAR(b[t][i], a[t][i], 1e-3);
  }
}

TEST(MfccTest, ToneLandsInItsMelBand) {
  // A 1 kHz tone: the log-mel energies peak at the filter whose centre is
  // nearest mel(1000); check it by reconstructing L_m from the cepstrum
  // (the DCT with 13 of 26 terms is a smoothed L, still peaked there).
  const auto x = atest::Tone(1000, kSampleRate, 4000, 0.5);
  const auto f = ComputeMfcc(x);
  ASSERT_FALSE(f.empty());
  const auto& c = f[5];
  int best = -1;
  double best_v = -1e300;
  for (int m = 1; m <= 26; ++m) {
    double l = c[0] / std::sqrt(26.0);  // inverse DCT-II (orthonormal) truncated to 13 terms
    for (int i = 1; i < 13; ++i) l += std::sqrt(2.0 / 26) * c[i] * std::cos(std::numbers::pi * i * (m - 0.5) / 26);
    if (l > best_v) {
      best_v = l;
      best = m;
    }
  }
  const double step = HzToMel(5512.5) / 27;
  EXPECT_NEAR(best, HzToMel(1000) / step, 1.0);
}

TEST(MfccTest, HashStateFollowsHistory) {
  const auto x = Noise(3000, 9);
  MfccExtractor a, b, c;
  std::vector<MfccFrame> out;
  a.Push(x, &out);
  b.Push(std::span<const float>(x.data(), 1234), &out);
  b.Push(std::span<const float>(x.data() + 1234, x.size() - 1234), &out);
  c.Push(std::span<const float>(x.data(), 2999), &out);
  Hasher ha, hb, hc;
  a.HashState(ha);
  b.HashState(hb);
  c.HashState(hc);
  EXPECT_EQ(ha.Digest(), hb.Digest());
  EXPECT_NE(ha.Digest(), hc.Digest());
  a.Reset();
  MfccExtractor fresh;
  Hasher h1, h2;
  a.HashState(h1);
  fresh.HashState(h2);
  EXPECT_EQ(h1.Digest(), h2.Digest());
}

}  // namespace
}  // namespace sail::audio
