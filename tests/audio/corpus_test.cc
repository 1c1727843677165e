#include "audio/corpus.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <set>

#include "audio/audio_file.h"
#include "audio/mfcc.h"
#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

using atest::ReadFile;
using atest::TempDir;

TEST(CorpusTest, DefaultWords) {
  const std::vector<std::string> w = {"one", "two", "three", "four", "start",
                                      "upper", "lower", "left", "right", "ten"};
  EXPECT_EQ(DefaultCorpusWords(), w);
}

TEST(CorpusTest, AtLeastTwentyDistinctSpeakers) {
  EXPECT_GE(MaxSpeakers(), 20);
  auto sp = MakeSpeakers(MaxSpeakers(), 1);
  ASSERT_TRUE(sp.ok());
  std::set<std::pair<std::string, std::string>> pairs;
  std::set<std::string> names;
  for (const auto& s : *sp) {
    EXPECT_EQ(s.name.find('_'), std::string::npos);
    pairs.insert({s.voice, s.variant});
    names.insert(s.name);
    EXPECT_GE(s.base_pitch, 0);
    EXPECT_LE(s.base_pitch, 99);
  }
  EXPECT_EQ(pairs.size(), sp->size());
  EXPECT_EQ(names.size(), sp->size());
  EXPECT_FALSE(MakeSpeakers(0, 1).ok());
  EXPECT_FALSE(MakeSpeakers(MaxSpeakers() + 1, 1).ok());
  // The seed changes pitch/speed, not who is who.
  auto other = MakeSpeakers(5, 2);
  ASSERT_TRUE(other.ok());
  bool differs = false;
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ((*other)[i].voice, (*sp)[i].voice);
    differs |= (*other)[i].base_pitch != (*sp)[i].base_pitch || (*other)[i].base_speed != (*sp)[i].base_speed;
  }
  EXPECT_TRUE(differs);
}

TEST(CorpusTest, RepetitionsAreAllDifferent) {
  auto sp = MakeSpeakers(3, 7);
  ASSERT_TRUE(sp.ok());
  for (const auto& s : *sp) {
    const auto j = RepetitionJitter(s, 50, 7, "one");
    std::set<std::pair<int, int>> seen(j.begin(), j.end());
    EXPECT_EQ(seen.size(), j.size());
    for (const auto& [p, v] : j) {
      EXPECT_LE(std::abs(p - s.base_pitch), 8);
      EXPECT_LE(std::abs(v - s.base_speed), s.base_speed * 0.1 + 1);
    }
    EXPECT_EQ(j, RepetitionJitter(s, 50, 7, "one"));
    EXPECT_NE(j, RepetitionJitter(s, 50, 8, "one"));
  }
}

TEST(CorpusTest, FileNames) {
  auto n = ParseCorpusFileName("one_s03_2.wav");
  ASSERT_TRUE(n.has_value());
  EXPECT_EQ(n->label, "one");
  EXPECT_EQ(n->speaker, "s03");
  EXPECT_EQ(n->rep, 2);
  auto f = ParseCorpusFileName("9_george_49.wav");  // FSDD
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->rep, 49);
  for (const char* bad : {"one.wav", "one_s03.wav", "a_b_c_1.wav", "one_s03_x.wav", "_s_1.wav",
                          "one__1.wav", "one_s03_.wav", "speakers.tsv"}) {
    EXPECT_FALSE(ParseCorpusFileName(bad).has_value()) << bad;
  }
  EXPECT_TRUE(IsValidLabel("one"));
  EXPECT_TRUE(IsValidLabel("9"));
  EXPECT_FALSE(IsValidLabel("a_b"));
  EXPECT_FALSE(IsValidLabel("-v"));
  EXPECT_FALSE(IsValidLabel("a/b"));
  EXPECT_FALSE(IsValidLabel(""));
}

TEST(CorpusTest, TrimSilenceKeeps50ms) {
  std::vector<float> x(3000, 0.0f);
  for (int i = 1000; i < 2000; ++i) x[i] = 0.5f;
  const auto y = TrimSilence(x, 551);
  EXPECT_EQ(y.size(), 1000u + 2 * 551);
  std::vector<float> short_lead(1200, 0.0f);
  for (int i = 100; i < 1200; ++i) short_lead[i] = 0.5f;
  const auto z = TrimSilence(short_lead, 551);  // zero-padded to 551 at both ends
  EXPECT_EQ(z.size(), 1100u + 2 * 551);
  EXPECT_EQ(z[550], 0.0f);
  EXPECT_EQ(z[551], 0.5f);
  EXPECT_TRUE(TrimSilence(std::vector<float>(100, 0.0f), 551).empty());
}

TEST(CorpusTest, SynthIsDeterministicAndWellFormed) {
  TempDir a, b;
  CorpusOptions o;
  o.speakers = 3;
  o.reps = 2;
  o.words = {"one", "left"};
  o.seed = 5;
  o.out_dir = a.path();
  auto la = SynthesizeCorpus(o);
  ASSERT_TRUE(la.ok()) << la.status().ToString();
  o.out_dir = b.path();
  auto lb = SynthesizeCorpus(o);
  ASSERT_TRUE(lb.ok());
  ASSERT_EQ(la->size(), 12u);
  std::set<std::string> contents;
  for (const auto& u : *la) {
    const std::string x = ReadFile(a.File(u.file)), y = ReadFile(b.File(u.file));
    ASSERT_FALSE(x.empty()) << u.file;
    EXPECT_EQ(x, y) << u.file;  // byte-identical
    contents.insert(x);
    auto n = ParseCorpusFileName(u.file);
    ASSERT_TRUE(n.has_value());
    EXPECT_EQ(n->label, u.label);
    auto buf = ReadAudioFile(a.File(u.file));
    ASSERT_TRUE(buf.ok());
    EXPECT_EQ(buf->source_rate, kSampleRate);
    EXPECT_EQ(buf->source_channels, 1);
    // ~50 ms (551 samples) of silence kept before the first loud sample.
    float peak = 0;
    for (const float v : buf->samples) peak = std::max(peak, std::fabs(v));
    size_t first = 0;
    while (std::fabs(buf->samples[first]) < 0.01f * peak) ++first;
    EXPECT_NEAR(static_cast<double>(first), 551.0, 30.0) << u.file;
    size_t last = buf->samples.size() - 1;
    while (std::fabs(buf->samples[last]) < 0.01f * peak) --last;
    EXPECT_NEAR(static_cast<double>(buf->samples.size() - 1 - last), 551.0, 30.0) << u.file;
  }
  EXPECT_EQ(contents.size(), la->size());  // no two utterances equal
  EXPECT_EQ(ReadFile(a.File("speakers.tsv")), ReadFile(b.File("speakers.tsv")));
  EXPECT_EQ(ReadFile(a.File("utterances.tsv")), ReadFile(b.File("utterances.tsv")));
  const std::string tsv = ReadFile(a.File("speakers.tsv"));
  EXPECT_EQ(tsv.rfind("speaker\tvoice\tvariant\tbase_pitch\tbase_speed\n", 0), 0u);
  EXPECT_NE(tsv.find("s03\t"), std::string::npos);

  // Another seed gives another corpus.
  TempDir c;
  o.out_dir = c.path();
  o.seed = 6;
  ASSERT_TRUE(SynthesizeCorpus(o).ok());
  EXPECT_NE(ReadFile(a.File("one_s01_0.wav")), ReadFile(c.File("one_s01_0.wav")));
}

TEST(CorpusTest, TwentySpeakersSoundDifferent) {
  TempDir d;
  CorpusOptions o;
  o.speakers = 20;
  o.reps = 1;
  o.words = {"three"};
  o.out_dir = d.path();
  auto l = SynthesizeCorpus(o);
  ASSERT_TRUE(l.ok()) << l.status().ToString();
  ASSERT_EQ(l->size(), 20u);
  std::set<std::string> contents;
  for (const auto& u : *l) contents.insert(ReadFile(d.File(u.file)));
  EXPECT_EQ(contents.size(), 20u);
}

TEST(CorpusTest, RejectsBadOptions) {
  TempDir d;
  CorpusOptions o;
  o.out_dir = d.path();
  o.words = {"bad_word"};
  EXPECT_EQ(SynthesizeCorpus(o).status().code(), StatusCode::kInvalidArgument);
  o.words = {"one", "one"};
  EXPECT_EQ(SynthesizeCorpus(o).status().code(), StatusCode::kInvalidArgument);
  o.words = {"one"};
  o.reps = 0;
  EXPECT_EQ(SynthesizeCorpus(o).status().code(), StatusCode::kInvalidArgument);
  o.reps = 1;
  o.speakers = 1;
  o.espeak = "/nonexistent/espeak-ng";
  EXPECT_EQ(SynthesizeCorpus(o).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace sail::audio
