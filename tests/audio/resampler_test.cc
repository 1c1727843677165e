#include "audio/resampler.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>

#include "audio/mfcc.h"
#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

using atest::PeakFrequency;
using atest::Tone;

std::vector<float> Convert(int rate, int channels, const std::vector<float>& in) {
  auto rs = StreamResampler::Create(rate, channels);
  EXPECT_TRUE(rs.ok()) << rs.status().ToString();
  std::vector<float> out;
  EXPECT_TRUE((*rs)->Process(in, &out).ok());
  EXPECT_TRUE((*rs)->Finish(&out).ok());
  return out;
}

std::vector<float> ConvertChunked(int rate, int channels, const std::vector<float>& in, uint64_t seed) {
  auto rs = StreamResampler::Create(rate, channels);
  EXPECT_TRUE(rs.ok());
  std::mt19937_64 g(seed);
  std::vector<float> out;
  size_t pos = 0;
  const size_t frames = in.size() / channels;
  while (pos < frames) {
    size_t n = static_cast<size_t>(g() % 3000);
    if (g() % 5 == 0) n = static_cast<size_t>(g() % 3);
    n = std::min(n, frames - pos);
    EXPECT_TRUE((*rs)->Process(std::span<const float>(in.data() + pos * channels, n * channels), &out).ok());
    pos += n;
  }
  EXPECT_TRUE((*rs)->Finish(&out).ok());
  return out;
}

TEST(ResamplerTest, MonoAt11025PassesThroughUnchanged) {
  const auto x = Tone(440, 11025, 5000, 0.9);
  auto rs = StreamResampler::Create(11025, 1);
  ASSERT_TRUE(rs.ok());
  EXPECT_TRUE((*rs)->passthrough());
  const auto y = Convert(11025, 1, x);
  ASSERT_EQ(x.size(), y.size());
  EXPECT_EQ(std::memcmp(x.data(), y.data(), x.size() * sizeof(float)), 0);
}

TEST(ResamplerTest, KeepsA1kHzToneAt1kHz) {
  for (const int rate : {8000, 44100}) {
    const auto x = Tone(1000, rate, rate, 0.5);  // one second
    const auto y = Convert(rate, 1, x);
    // Length follows the ratio (within the filter's rounding).
    EXPECT_NEAR(static_cast<double>(y.size()), 11025.0, 2.0) << rate;
    // Skip the filter's start-up; the peak is at 1000 Hz on a 1 Hz grid.
    const std::vector<float> mid(y.begin() + 1000, y.end() - 1000);
    const double peak = PeakFrequency(mid, kSampleRate, 50, 5500);
    EXPECT_NEAR(PeakFrequency(mid, kSampleRate, 900, 1100), 1000.0, 1.0) << rate;
    EXPECT_NEAR(peak, 1000.0, 1.0) << rate;
    // Amplitude kept (RMS of a 0.5 sine is 0.3536).
    double e = 0;
    for (const float v : mid) e += static_cast<double>(v) * v;
    const double rms = std::sqrt(e / mid.size());
    EXPECT_NEAR(rms, 0.5 / std::sqrt(2.0), 0.005) << rate;
    std::printf("1 kHz tone from %d Hz: %zu samples out, spectral peak %.1f Hz, RMS %.4f\n", rate,
                y.size(), peak, rms);
  }
}

TEST(ResamplerTest, StereoIsMixedDown) {
  // Left: 1 kHz tone, right: silence -> mono is the tone at half amplitude.
  // Left = -right -> mono is exactly silent.
  const int rate = 22050, n = 22050;
  const auto t = Tone(1000, rate, n, 0.8);
  std::vector<float> lr(2 * n), anti(2 * n);
  for (int i = 0; i < n; ++i) {
    lr[2 * i] = t[i];
    lr[2 * i + 1] = 0;
    anti[2 * i] = t[i];
    anti[2 * i + 1] = -t[i];
  }
  const auto y = Convert(rate, 2, lr);
  const std::vector<float> mid(y.begin() + 1000, y.end() - 1000);
  double e = 0;
  for (const float v : mid) e += static_cast<double>(v) * v;
  EXPECT_NEAR(std::sqrt(e / mid.size()), 0.4 / std::sqrt(2.0), 0.005);
  EXPECT_NEAR(PeakFrequency(mid, kSampleRate, 900, 1100), 1000.0, 1.0);
  for (const float v : Convert(rate, 2, anti)) ASSERT_EQ(v, 0.0f);
  // 11025 Hz stereo: mixdown only.
  const auto m = Convert(11025, 2, lr);
  ASSERT_EQ(m.size(), static_cast<size_t>(n));
  EXPECT_FLOAT_EQ(m[100], static_cast<float>(static_cast<double>(t[100]) / 2));
}

TEST(ResamplerTest, StreamingEqualsWholeBitForBit) {
  std::mt19937_64 g(1);
  for (const auto& [rate, ch] : std::vector<std::pair<int, int>>{
           {8000, 1}, {44100, 1}, {22050, 2}, {16000, 3}, {11025, 2}, {96000, 1}}) {
    std::vector<float> x(static_cast<size_t>(rate) * ch * 2);  // 2 s of noise
    for (auto& v : x) v = static_cast<float>(static_cast<double>(g() >> 11) * 0x1.0p-53 - 0.5);
    const auto whole = Convert(rate, ch, x);
    for (uint64_t seed = 0; seed < 5; ++seed) {
      const auto chunked = ConvertChunked(rate, ch, x, seed);
      ASSERT_EQ(whole.size(), chunked.size()) << rate << "/" << ch;
      ASSERT_EQ(std::memcmp(whole.data(), chunked.data(), whole.size() * sizeof(float)), 0)
          << rate << "/" << ch << " seed " << seed;
    }
  }
}

TEST(ResamplerTest, OutputStaysInRange) {
  // A full-scale square wave makes the sinc filter ring past 1.
  std::vector<float> x(8000);
  for (size_t i = 0; i < x.size(); ++i) x[i] = (i / 20) % 2 ? 0.999f : -1.0f;
  for (const float v : Convert(8000, 1, x)) {
    ASSERT_GE(v, -1.0f);
    ASSERT_LT(v, 1.0f);
  }
}

TEST(ResamplerTest, RejectsImpossibleRatesAndChannels) {
  for (const int rate : {0, -1, -44100, 1, 43, 1536001, 100000000}) {
    auto rs = StreamResampler::Create(rate, 1);
    ASSERT_FALSE(rs.ok()) << rate;
    EXPECT_EQ(rs.status().code(), StatusCode::kInvalidArgument) << rate;
  }
  for (const int ch : {0, -2, 5000}) {
    auto rs = StreamResampler::Create(8000, ch);
    ASSERT_FALSE(rs.ok()) << ch;
    EXPECT_EQ(rs.status().code(), StatusCode::kInvalidArgument);
  }
  EXPECT_FALSE(StreamResampler::Create(8000, 1, 12345).ok());
  EXPECT_TRUE(StreamResampler::Create(44, 1).ok());
  EXPECT_TRUE(StreamResampler::Create(1536000, 1).ok());
}

TEST(ResamplerTest, RejectsBadChunksWithoutConsumingThem) {
  auto rs = StreamResampler::Create(8000, 2);
  ASSERT_TRUE(rs.ok());
  std::vector<float> out;
  const std::vector<float> odd = {0.1f, 0.2f, 0.3f};
  EXPECT_EQ((*rs)->Process(odd, &out).code(), StatusCode::kInvalidArgument);
  const std::vector<float> nan = {0.1f, std::nanf(""), 0.3f, 0.4f};
  EXPECT_EQ((*rs)->Process(nan, &out).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*rs)->input_frames(), 0u);
  EXPECT_TRUE((*rs)->Finish(&out).ok());
  EXPECT_EQ((*rs)->Process(std::vector<float>{0, 0}, &out).code(), StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace sail::audio
