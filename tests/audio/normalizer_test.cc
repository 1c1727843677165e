#include "audio/normalizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <cstdio>
#include <filesystem>
#include <random>

#include "audio/audio_file.h"
#include "audio/corpus.h"
#include "audio/front_end.h"

namespace sail::audio {
namespace {

std::vector<MfccFrame> RandomFrames(int n, uint64_t seed, double c0_mean) {
  std::mt19937_64 g(seed);
  auto u = [&] { return static_cast<double>(g() >> 11) * 0x1.0p-53; };
  std::vector<MfccFrame> v(static_cast<size_t>(n));
  for (auto& f : v) {
    f[0] = static_cast<float>(c0_mean + 20 * (u() - 0.5));
    for (int i = 1; i < 13; ++i) f[i] = static_cast<float>(10 * (u() - 0.5));
  }
  return v;
}

MfccFrame Silence() {
  MfccFrame f{};
  f[0] = static_cast<float>(MfccNormalizer::FloorC0());
  return f;
}

TEST(NormalizerTest, FloorC0) {
  EXPECT_NEAR(MfccNormalizer::FloorC0(), std::sqrt(2.0 / 26) * 26 * std::log(1e-10), 1e-12);
  EXPECT_NEAR(MfccNormalizer::FloorC0(), -166.04, 0.01);
}

TEST(NormalizerTest, SilenceMapsToOneFixedVector) {
  MfccNormalizer n;
  for (int t = 0; t < 5; ++t) {
    MfccFrame f = Silence();
    f[3] = 2.5f;  // a noise floor's spectral shape is faded out, too
    n.Apply(f);
    EXPECT_FLOAT_EQ(f[0], -static_cast<float>(NormalizerParams{}.range));
    for (int i = 1; i < 13; ++i) EXPECT_EQ(f[i], 0.0f);
  }
}

TEST(NormalizerTest, RenderRegatesAnEarlierFrameAtTodaysLevel) {
  // Low noise after a long silence sets the level, so Apply passes it as
  // sound; once a word 56 units louder has raised the level, Render gives the
  // same raw noise frame back as silence. Render at the level Apply leaves
  // gives a frame Apply passed as Apply gave it, and Render changes no state.
  MfccNormalizer n;
  for (int t = 0; t < 300; ++t) {
    MfccFrame s = Silence();
    n.Apply(s);
  }
  MfccFrame noise{};
  noise[0] = -78.0f;
  for (int i = 1; i < 13; ++i) noise[i] = static_cast<float>(i % 3) - 1.0f;
  MfccFrame heard = noise;
  n.Apply(heard);
  EXPECT_GT(heard[0], -static_cast<float>(NormalizerParams{}.range));
  MfccFrame again{};
  n.Render(noise, n.level(), &again);
  for (int i = 0; i < 13; ++i) EXPECT_EQ(again[i], heard[i]) << "c" << i;

  MfccFrame word = noise;
  word[0] = -22.0f;
  MfccFrame word_heard = word;
  n.Apply(word_heard);
  const double level = n.level();
  MfccFrame regated{};
  n.Render(noise, n.level(), &regated);
  EXPECT_FLOAT_EQ(regated[0], -static_cast<float>(NormalizerParams{}.range));
  for (int i = 1; i < 13; ++i) EXPECT_EQ(regated[i], 0.0f) << "c" << i;
  MfccFrame word_again{};
  n.Render(word, n.level(), &word_again);
  for (int i = 0; i < 13; ++i) EXPECT_EQ(word_again[i], word_heard[i]) << "c" << i;
  EXPECT_EQ(n.level(), level);
}

TEST(NormalizerTest, GainShiftsAreRemovedExactly) {
  // The same frames with c0 shifted by a gain (-24 dB = -39.9 c0 units):
  // after silence, outputs agree from the first frame on.
  const auto frames = RandomFrames(200, 4, 0.0);
  const double shift = std::sqrt(2.0 / 26) * 26 * 2 * std::log(std::pow(10.0, -24.0 / 20));
  MfccNormalizer a, b;
  for (int t = 0; t < 100; ++t) {
    MfccFrame s1 = Silence(), s2 = Silence();
    a.Apply(s1);
    b.Apply(s2);
  }
  for (size_t t = 0; t < frames.size(); ++t) {
    MfccFrame fa = frames[t], fb = frames[t];
    fb[0] = static_cast<float>(fb[0] + shift);
    a.Apply(fa);
    b.Apply(fb);
    for (int i = 0; i < 13; ++i) ASSERT_NEAR(fa[i], fb[i], 1e-3) << "frame " << t << " c" << i;
  }
  EXPECT_NEAR(a.level() - b.level(), -shift, 1e-3);
}

TEST(NormalizerTest, SilenceLowersTheLevelAtABoundedRate) {
  MfccNormalizer n;
  for (auto f : RandomFrames(100, 1, 10.0)) n.Apply(f);
  const double before = n.level();
  EXPECT_GT(before, 0.0);
  const NormalizerParams p;
  for (int t = 0; t < 50; ++t) {
    const double l = n.level();
    MfccFrame s = Silence();
    n.Apply(s);
    EXPECT_NEAR(l - n.level(), p.release * p.range, 1e-9);  // level-free decay
  }
  // A quieter speaker (25 dB = 41.5 units down) is reached after a 3.5 s gap.
  for (int t = 0; t < 140; ++t) {
    MfccFrame s = Silence();
    n.Apply(s);
  }
  EXPECT_LT(n.level(), before - 41.5);
}

TEST(NormalizerTest, Deterministic) {
  const auto frames = RandomFrames(300, 8, -30.0);
  MfccNormalizer a, b;
  for (auto f : frames) a.Apply(f);
  for (auto f : frames) b.Apply(f);
  Hasher ha, hb;
  a.HashState(ha);
  b.HashState(hb);
  EXPECT_EQ(ha.Digest(), hb.Digest());
}

// ---- Item 5: the same word at -30 and -6 dBFS vs a different word -------------

std::vector<float> AtPeakDbfs(const std::vector<float>& x, double dbfs) {
  float peak = 0;
  for (const float v : x) peak = std::max(peak, std::fabs(v));
  const double g = std::pow(10.0, dbfs / 20) / peak;
  std::vector<float> y(x.size());
  for (size_t i = 0; i < x.size(); ++i) y[i] = static_cast<float>(x[i] * g);
  return y;
}

// Runs `prefix` (any audio) + gap_s of silence + word + 0.7 s silence through a
// fresh front end (K = 4, sensors 0) and returns the context vectors of the
// ticks from the word's onset on, for `ticks` ticks (the window is full:
// the silence alone is 55 ticks). normalize=false keeps raw MFCCs.
std::vector<std::vector<float>> Contexts(const std::vector<float>& prefix,
                                         const std::vector<float>& word, int ticks, bool normalize,
                                         double gap_s = 1.0) {
  std::vector<float> s = prefix;
  s.insert(s.end(), static_cast<size_t>(kSampleRate * gap_s), 0.0f);
  const size_t onset = s.size();
  s.insert(s.end(), word.begin(), word.end());
  s.insert(s.end(), static_cast<size_t>(kSampleRate * 0.7), 0.0f);
  AudioFrontEnd fe(ContextLayout{4});
  MfccExtractor raw_mfcc;
  ContextWindow raw_window(ContextLayout{4});
  std::vector<MfccFrame> frames;
  const std::vector<float> eff(4, 0.0f);
  std::vector<std::vector<float>> out;
  for (size_t t = 0; (t + 1) * static_cast<size_t>(MfccExtractor::kHop) <= s.size(); ++t) {
    std::span<const float> hop(s.data() + t * static_cast<size_t>(MfccExtractor::kHop), static_cast<size_t>(MfccExtractor::kHop));
    fe.Tick(hop, 0, eff, 0);
    frames.clear();
    raw_mfcc.Push(hop, &frames);
    for (const auto& f : frames) raw_window.Push(f, 0, eff, 0);
    if ((t + 1) * static_cast<size_t>(MfccExtractor::kHop) > onset && static_cast<int>(out.size()) < ticks) {
      const auto v = normalize ? fe.context() : raw_window.vector();
      out.emplace_back(v.begin(), v.end());
    }
  }
  return out;
}

double MeanDistance(const std::vector<std::vector<float>>& a, const std::vector<std::vector<float>>& b) {
  const size_t n = std::min(a.size(), b.size());
  double sum = 0;
  for (size_t t = 0; t < n; ++t) {
    double d = 0;
    for (size_t i = 0; i < a[t].size(); ++i) {
      const double e = static_cast<double>(a[t][i]) - b[t][i];
      d += e * e;
    }
    sum += std::sqrt(d);
  }
  return sum / static_cast<double>(n);
}

class LoudnessTest : public ::testing::Test {
 protected:
  static constexpr int kTicks = 45;  // 0.82 s from the onset: the word and its tail
};

TEST_F(LoudnessTest, SameWordAtTwoLevelsIsCloserThanAnotherWord) {
  const VoiceParams voice{"en-us", "m3", 45, 160};
  struct Pair {
    const char* a;
    const char* b;
  } pairs[] = {{"one", "two"}, {"left", "right"}, {"upper", "lower"}};
  for (const auto& p : pairs) {
    auto wa = SynthesizeWord(p.a, voice);
    auto wb = SynthesizeWord(p.b, voice);
    ASSERT_TRUE(wa.ok()) << wa.status().ToString();
    ASSERT_TRUE(wb.ok()) << wb.status().ToString();
    for (const double gap : {0.0, 1.0, 3.5}) {
      const bool with_history = gap > 0;
      // with_history: the front end first heard the other word at the other
      // level (a quiet speaker after a loud one and vice versa), as in a session.
      const auto a_quiet = AtPeakDbfs(*wa, -30), a_loud = AtPeakDbfs(*wa, -6);
      const auto b_quiet = AtPeakDbfs(*wb, -30), b_loud = AtPeakDbfs(*wb, -6);
      const std::vector<float> none;
      const auto& pre_q = with_history ? b_loud : none;   // before a quiet word: a loud one
      const auto& pre_l = with_history ? b_quiet : none;  // before a loud word: a quiet one
      const double g = with_history ? gap : 1.0;
      const auto cq = Contexts(pre_q, a_quiet, kTicks, true, g);
      const auto cl = Contexts(pre_l, a_loud, kTicks, true, g);
      const auto cbl = Contexts(pre_l, b_loud, kTicks, true, g);
      const auto cbq = Contexts(pre_q, b_quiet, kTicks, true, g);
      const double same = MeanDistance(cq, cl);
      const double diff_loud = MeanDistance(cl, cbl);
      const double diff_quiet = MeanDistance(cq, cbq);
      const double raw_same = MeanDistance(Contexts(pre_q, a_quiet, kTicks, false, g),
                                           Contexts(pre_l, a_loud, kTicks, false, g));
      const double raw_diff = MeanDistance(Contexts(pre_l, a_loud, kTicks, false, g),
                                           Contexts(pre_l, b_loud, kTicks, false, g));
      std::printf("loudness %-5s/%-5s %s: same word -30 vs -6 dBFS %6.2f | "
                  "other word at -6 %6.2f, at -30 %6.2f | raw MFCC: same %6.2f other %6.2f\n",
                  p.a, p.b, with_history ? (gap < 2 ? "after other level, 1.0 s gap" : "after other level, 3.5 s gap")
                                         : "fresh front end             ",
                  same, diff_loud, diff_quiet, raw_same, raw_diff);
      // "Much closer": at least 10x (measured: 0 to 0.7 against 64 to 74).
      EXPECT_LT(10 * same, diff_loud) << p.a << "/" << p.b;
      EXPECT_LT(10 * same, diff_quiet) << p.a << "/" << p.b;
    }
  }
}


// Real recordings: FSDD's loudest and quietest speakers (jackson, median peak
// -7 dBFS; yweweler, -23 dBFS). Same digit across the two speakers vs other
// digits of one speaker, raw and normalised. Skipped without ../shared/fsdd.
TEST_F(LoudnessTest, FsddLoudAndQuietSpeakers) {
  const char* src = std::getenv("SAIL_SOURCE_DIR");
  const std::filesystem::path dir =
      std::filesystem::path(src ? src : ".") / ".." / "shared" / "fsdd" / "recordings";
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) GTEST_SKIP() << dir << " not present";
  auto load = [&](int digit, const char* speaker, int rep) {
    auto b = ReadAudioFile((dir / (std::to_string(digit) + "_" + speaker + "_" + std::to_string(rep) + ".wav")).string());
    EXPECT_TRUE(b.ok()) << b.status().ToString();
    return b.ok() ? b->samples : std::vector<float>(4000, 0.0f);
  };
  double same[2] = {0, 0}, diff[2] = {0, 0};
  int ns = 0, nd = 0;
  for (int d = 0; d < 10; ++d) {
    const auto loud = load(d, "jackson", 0), quiet = load(d, "yweweler", 0);
    const auto loud2 = load((d + 1) % 10, "jackson", 0), quiet2 = load((d + 1) % 10, "yweweler", 0);
    for (const int norm : {0, 1}) {
      const auto cl = Contexts({}, loud, kTicks, norm), cq = Contexts({}, quiet, kTicks, norm);
      same[norm] += MeanDistance(cl, cq);
      diff[norm] += 0.5 * (MeanDistance(cl, Contexts({}, loud2, kTicks, norm)) +
                           MeanDistance(cq, Contexts({}, quiet2, kTicks, norm)));
    }
    ++ns;
    ++nd;
  }
  for (int k = 0; k < 2; ++k) {
    same[k] /= ns;
    diff[k] /= nd;
  }
  std::printf("fsdd jackson vs yweweler, same digit: raw %.2f normalised %.2f | "
              "other digit, same speaker: raw %.2f normalised %.2f | ratio raw %.2f normalised %.2f\n",
              same[0], same[1], diff[0], diff[1], same[0] / diff[0], same[1] / diff[1]);
  // Normalisation removes most of the 16 dB level gap: the cross-speaker
  // distance shrinks relative to the between-digit distance.
  EXPECT_LT(same[1] / diff[1], same[0] / diff[0]);
}

}  // namespace
}  // namespace sail::audio
