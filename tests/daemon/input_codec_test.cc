// The input journal's payload encoding (daemon/input_codec.h): every kind
// round-trips exactly, and damaged payloads are refused without crashing.
#include "daemon/input_codec.h"

#include <bit>
#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>

namespace sail::daemon {
namespace {

std::vector<Input> Samples() {
  std::vector<Input> v;
  Input a;
  a.kind = Input::Kind::kAudio;
  std::mt19937_64 g(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (int i = 0; i < 1234; ++i) a.samples.push_back(u(g));
  a.samples.push_back(-0.0f);  // the sign of zero survives too
  a.key = "audio-1";
  v.push_back(a);
  Input empty_audio;
  empty_audio.kind = Input::Kind::kAudio;
  v.push_back(empty_audio);
  Input s;
  s.kind = Input::Kind::kSilence;
  s.silence_samples = 11025ull * 3600;
  s.key = "s";
  v.push_back(s);
  Input until = s;
  until.until_idle = true;
  until.key = "until";
  v.push_back(until);
  Input im;
  im.kind = Input::Kind::kImpose;
  im.value = 3;
  im.ticks = 40;
  v.push_back(im);
  Input rel;
  rel.kind = Input::Kind::kImpose;
  rel.value = 0;
  rel.ticks = 1;
  v.push_back(rel);
  for (int r : {-1, 1}) {
    Input rw;
    rw.kind = Input::Kind::kReward;
    rw.value = r;
    v.push_back(rw);
  }
  for (int f : {0, 1}) {
    Input fr;
    fr.kind = Input::Kind::kFreeze;
    fr.value = f;
    fr.key = "freeze-" + std::to_string(f);
    v.push_back(fr);
  }
  return v;
}

TEST(InputCodecTest, EveryKindRoundTripsExactly) {
  for (const Input& in : Samples()) {
    const auto type = static_cast<uint8_t>(JournalTypeOf(in));
    const std::string payload = EncodeInput(in, 77);
    auto d = DecodeInput(type, in.key, payload);
    ASSERT_TRUE(d.ok()) << d.status().ToString();
    const Input& out = d.value().input;
    EXPECT_FALSE(d.value().idle);
    EXPECT_EQ(d.value().tick, 77u);
    EXPECT_EQ(out.kind, in.kind);
    EXPECT_EQ(out.key, in.key);
    EXPECT_EQ(out.silence_samples, in.silence_samples);
    EXPECT_EQ(out.until_idle, in.until_idle);
    if (in.kind == Input::Kind::kImpose || in.kind == Input::Kind::kReward || in.kind == Input::Kind::kFreeze) {
      EXPECT_EQ(out.value, in.value);
    }
    if (in.kind == Input::Kind::kImpose) {
      EXPECT_EQ(out.ticks, in.ticks);
    }
    ASSERT_EQ(out.samples.size(), in.samples.size());
    for (size_t i = 0; i < in.samples.size(); ++i) {
      ASSERT_EQ(std::bit_cast<uint32_t>(out.samples[i]), std::bit_cast<uint32_t>(in.samples[i]));
    }
  }
  auto idle = DecodeInput(static_cast<uint8_t>(JournalType::kIdle), "", EncodeIdle(5, 6));
  ASSERT_TRUE(idle.ok());
  EXPECT_TRUE(idle.value().idle);
  EXPECT_EQ(idle.value().idle_ticks, 6u);
  EXPECT_EQ(idle.value().tick, 5u);
}

TEST(InputCodecTest, DamagedPayloadsAreCorruption) {
  for (const Input& in : Samples()) {
    const auto type = static_cast<uint8_t>(JournalTypeOf(in));
    const std::string payload = EncodeInput(in, 77);
    // Every truncation and one extra byte.
    for (size_t len = 0; len < payload.size(); len += (payload.size() > 64 ? 61 : 1)) {
      EXPECT_EQ(DecodeInput(type, in.key, payload.substr(0, len)).status().code(), StatusCode::kCorruption)
          << "type " << int(type) << " length " << len;
    }
    EXPECT_EQ(DecodeInput(type, in.key, payload + "x").status().code(), StatusCode::kCorruption);
    // Another version.
    std::string v2 = payload;
    v2[0] = 2;
    EXPECT_EQ(DecodeInput(type, in.key, v2).status().code(), StatusCode::kCorruption);
  }
  // Unknown types, out-of-range values, a non-finite sample.
  EXPECT_FALSE(DecodeInput(0, "", EncodeIdle(0, 1)).ok());
  EXPECT_FALSE(DecodeInput(99, "", EncodeIdle(0, 1)).ok());
  Input im;
  im.kind = Input::Kind::kImpose;
  im.value = 17;
  im.ticks = 1;
  EXPECT_FALSE(DecodeInput(3, "", EncodeInput(im, 0)).ok());
  im.value = 1;
  im.ticks = 0;
  EXPECT_FALSE(DecodeInput(3, "", EncodeInput(im, 0)).ok());
  Input rw;
  rw.kind = Input::Kind::kReward;
  rw.value = 0;
  EXPECT_FALSE(DecodeInput(4, "", EncodeInput(rw, 0)).ok());
  Input a;
  a.kind = Input::Kind::kAudio;
  a.samples = {0.5f, std::numeric_limits<float>::quiet_NaN()};
  EXPECT_FALSE(DecodeInput(1, "", EncodeInput(a, 0)).ok());
  std::string fr = EncodeInput(Input{Input::Kind::kFreeze, {}, 0, 1, 1, "", {}}, 0);
  fr[9] = 2;  // not a boolean
  EXPECT_FALSE(DecodeInput(5, "", fr).ok());
  // Random bytes never crash, whatever the type.
  std::mt19937_64 g(11);
  for (int i = 0; i < 20000; ++i) {
    std::string junk(static_cast<size_t>(g() % 40), '\0');
    for (char& c : junk) c = static_cast<char>(g());
    if (!junk.empty() && g() % 2) junk[0] = 1;
    (void)DecodeInput(static_cast<uint8_t>(g() % 8), "k", junk);
  }
}

}  // namespace
}  // namespace sail::daemon
