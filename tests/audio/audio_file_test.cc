#include "audio/audio_file.h"

#include <gtest/gtest.h>
#include <sndfile.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>

#include "audio/mfcc.h"
#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

using atest::TempDir;
using atest::Tone;

// Writes interleaved float frames with libsndfile in the given format.
bool WriteSf(const std::string& path, int format, int rate, int ch, const std::vector<float>& x) {
  SF_INFO info{};
  info.samplerate = rate;
  info.channels = ch;
  info.format = format;
  SNDFILE* f = sf_open(path.c_str(), SFM_WRITE, &info);
  if (f == nullptr) return false;
  const sf_count_t frames = static_cast<sf_count_t>(x.size() / ch);
  const bool ok = sf_writef_float(f, x.data(), frames) == frames;
  return sf_close(f) == 0 && ok;
}

std::vector<float> Interleave(const std::vector<float>& mono, int ch) {
  std::vector<float> x(mono.size() * ch);
  for (size_t i = 0; i < mono.size(); ++i)
    for (int c = 0; c < ch; ++c) x[i * ch + c] = mono[i];
  return x;
}

TEST(AudioFileTest, ReadsManyFormatsRatesAndChannels) {
  TempDir d;
  struct Case {
    const char* name;
    int format;
    int rate;
    int ch;
  } cases[] = {
      {"a.wav", SF_FORMAT_WAV | SF_FORMAT_PCM_16, 8000, 1},
      {"b.wav", SF_FORMAT_WAV | SF_FORMAT_PCM_24, 44100, 2},
      {"c.wav", SF_FORMAT_WAV | SF_FORMAT_FLOAT, 22050, 1},
      {"d.flac", SF_FORMAT_FLAC | SF_FORMAT_PCM_16, 48000, 2},
      {"e.ogg", SF_FORMAT_OGG | SF_FORMAT_VORBIS, 16000, 1},
      {"f.aiff", SF_FORMAT_AIFF | SF_FORMAT_PCM_16, 11025, 1},
  };
  for (const auto& c : cases) {
    const auto mono = Tone(1000, c.rate, c.rate / 2, 0.5);
    ASSERT_TRUE(WriteSf(d.File(c.name), c.format, c.rate, c.ch, Interleave(mono, c.ch))) << c.name;
    auto buf = ReadAudioFile(d.File(c.name));
    ASSERT_TRUE(buf.ok()) << c.name << ": " << buf.status().ToString();
    EXPECT_EQ(buf->sample_rate, kSampleRate);
    EXPECT_EQ(buf->source_rate, c.rate);
    EXPECT_EQ(buf->source_channels, c.ch);
    EXPECT_NEAR(static_cast<double>(buf->samples.size()), kSampleRate / 2.0, 3.0) << c.name;
    const std::vector<float> mid(buf->samples.begin() + 500, buf->samples.end() - 500);
    EXPECT_NEAR(atest::PeakFrequency(mid, kSampleRate, 900, 1100), 1000.0, 2.0) << c.name;
    for (const float v : buf->samples) {
      ASSERT_GE(v, -1.0f);
      ASSERT_LT(v, 1.0f);
    }
  }
}

TEST(AudioFileTest, ChunkedReaderEqualsWholeFileBitForBit) {
  TempDir d;
  std::mt19937_64 g(2);
  std::vector<float> x(44100 * 2 * 3);
  for (auto& v : x) v = static_cast<float>(static_cast<double>(g() >> 11) * 0x1.0p-53 - 0.5);
  ASSERT_TRUE(WriteSf(d.File("n.wav"), SF_FORMAT_WAV | SF_FORMAT_FLOAT, 44100, 2, x));
  auto whole = ReadAudioFile(d.File("n.wav"));
  ASSERT_TRUE(whole.ok());
  for (uint64_t seed = 0; seed < 6; ++seed) {
    std::mt19937_64 cg(seed);
    auto r = AudioFileReader::Open(d.File("n.wav"));
    ASSERT_TRUE(r.ok());
    std::vector<float> out;
    bool eof = false;
    while (!eof) ASSERT_TRUE((*r)->Read(1 + static_cast<int64_t>(cg() % 5000), &out, &eof).ok());
    ASSERT_EQ(out.size(), whole->samples.size());
    ASSERT_EQ(std::memcmp(out.data(), whole->samples.data(), out.size() * sizeof(float)), 0) << seed;
  }
  // "Read everything" in one call is clamped, not a multi-exabyte buffer.
  auto r = AudioFileReader::Open(d.File("n.wav"));
  ASSERT_TRUE(r.ok());
  std::vector<float> out;
  bool eof = false;
  while (!eof) ASSERT_TRUE((*r)->Read(INT64_MAX, &out, &eof).ok());
  ASSERT_EQ(out.size(), whole->samples.size());
  EXPECT_EQ(std::memcmp(out.data(), whole->samples.data(), out.size() * sizeof(float)), 0);
}

TEST(AudioFileTest, WriteWav16RoundTrips) {
  TempDir d;
  const auto x = Tone(300, kSampleRate, 3000, 0.7);
  ASSERT_TRUE(WriteWav16(d.File("t.wav"), x, kSampleRate).ok());
  const std::string bytes = atest::ReadFile(d.File("t.wav"));
  EXPECT_EQ(bytes.size(), 44u + 2 * x.size());
  auto buf = ReadAudioFile(d.File("t.wav"));
  ASSERT_TRUE(buf.ok());
  ASSERT_EQ(buf->samples.size(), x.size());
  for (size_t i = 0; i < x.size(); ++i) ASSERT_NEAR(buf->samples[i], x[i], 1.0 / 32768);
  EXPECT_FALSE(WriteWav16(d.path() + "/no/such/dir/x.wav", x, kSampleRate).ok());
}

TEST(AudioFileTest, BadInputsGiveClearStatuses) {
  TempDir d;
  auto missing = ReadAudioFile(d.File("nope.wav"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);

  atest::WriteFile(d.File("empty.wav"), "");
  auto empty = ReadAudioFile(d.File("empty.wav"));
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.status().message().find("empty"), std::string::npos);

  atest::WriteFile(d.File("text.wav"), "hello, this is not audio\nat all\n");
  auto text = ReadAudioFile(d.File("text.wav"));
  ASSERT_FALSE(text.ok());
  EXPECT_EQ(text.status().code(), StatusCode::kCorruption);

  const auto x = Tone(300, kSampleRate, 3000, 0.7);
  ASSERT_TRUE(WriteWav16(d.File("full.wav"), x, kSampleRate).ok());
  const std::string full = atest::ReadFile(d.File("full.wav"));
  atest::WriteFile(d.File("cut.wav"), full.substr(0, full.size() / 2));
  auto cut = ReadAudioFile(d.File("cut.wav"));
  ASSERT_FALSE(cut.ok());
  EXPECT_EQ(cut.status().code(), StatusCode::kCorruption);
  EXPECT_NE(cut.status().message().find("truncated"), std::string::npos);
  atest::WriteFile(d.File("hdr.wav"), full.substr(0, 30));  // cut inside the header
  EXPECT_FALSE(ReadAudioFile(d.File("hdr.wav")).ok());
  atest::WriteFile(d.File("nodata.wav"), full.substr(0, 44));  // header, zero data bytes
  EXPECT_FALSE(ReadAudioFile(d.File("nodata.wav")).ok());

  std::vector<float> nan = x;
  nan[1234] = std::nanf("");
  ASSERT_TRUE(WriteSf(d.File("nan.wav"), SF_FORMAT_WAV | SF_FORMAT_FLOAT, kSampleRate, 1, nan));
  auto n = ReadAudioFile(d.File("nan.wav"));
  ASSERT_FALSE(n.ok());
  EXPECT_EQ(n.status().code(), StatusCode::kCorruption);
  EXPECT_NE(n.status().message().find("frame 1234"), std::string::npos) << n.status().ToString();

  std::vector<float> inf = x;
  inf[10] = INFINITY;
  ASSERT_TRUE(WriteSf(d.File("inf.wav"), SF_FORMAT_WAV | SF_FORMAT_FLOAT, kSampleRate, 1, inf));
  EXPECT_FALSE(ReadAudioFile(d.File("inf.wav")).ok());

  EXPECT_FALSE(ReadAudioFile(d.path()).ok());  // a directory
}

TEST(AudioFileTest, ConvertToFrontEndRate) {
  const auto x = Tone(1000, 8000, 8000, 0.5);
  auto y = ConvertToFrontEndRate(x, 8000, 1);
  ASSERT_TRUE(y.ok());
  EXPECT_NEAR(static_cast<double>(y->size()), 11025, 2);
  EXPECT_FALSE(ConvertToFrontEndRate(x, 0, 1).ok());
}

}  // namespace
}  // namespace sail::audio
