#include "audio/context.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

namespace sail::audio {
namespace {

MfccFrame FrameOf(float base) {
  MfccFrame f;
  for (int i = 0; i < 13; ++i) f[i] = base + 0.01f * i;
  return f;
}

TEST(ContextTest, LayoutDimensions) {
  ContextLayout l{4};
  EXPECT_EQ(l.frame_dim(), 19);
  EXPECT_EQ(l.dim(), 570);
  EXPECT_EQ(ContextLayout{3}.dim(), 540);  // the paper's 18 x 30
  EXPECT_EQ(l.reward_offset(), 13);
  EXPECT_EQ(l.effector_offset(), 14);
  EXPECT_EQ(l.attention_offset(), 18);
  int audio = 0, action = 0, reward = 0, attention = 0;
  for (int i = 0; i < l.dim(); ++i) {
    const int kinds = l.IsAudioComponent(i) + l.IsActionComponent(i) + l.IsRewardComponent(i) +
                      l.IsAttentionComponent(i);
    EXPECT_EQ(kinds, 1) << i;
    audio += l.IsAudioComponent(i);
    action += l.IsActionComponent(i);
    reward += l.IsRewardComponent(i);
    attention += l.IsAttentionComponent(i);
    EXPECT_EQ(l.InChannel(i, Channel::kAudition), l.IsAudioComponent(i));
    EXPECT_EQ(l.InChannel(i, Channel::kAction), l.IsActionComponent(i));
  }
  EXPECT_EQ(audio, 390);
  EXPECT_EQ(action, 120);
  EXPECT_EQ(reward, 30);
  EXPECT_EQ(attention, 30);
}

TEST(ContextTest, OldestFirstAndZerosBeforeSeen) {
  ContextWindow w(ContextLayout{2});
  const int fd = w.layout().frame_dim();  // 17
  for (const float v : w.vector()) EXPECT_EQ(v, 0.0f);
  const std::vector<float> eff = {0.25f, 0.75f};
  w.Push(FrameOf(1), -1, eff, 1);
  auto v = w.vector();
  // Only the newest (last) frame is filled.
  for (int i = 0; i < 29 * fd; ++i) ASSERT_EQ(v[i], 0.0f) << i;
  EXPECT_FLOAT_EQ(v[29 * fd + 0], 1.0f);
  EXPECT_FLOAT_EQ(v[29 * fd + 12], 1.12f);
  EXPECT_FLOAT_EQ(v[29 * fd + 13], -1.0f);
  EXPECT_FLOAT_EQ(v[29 * fd + 14], 0.25f);
  EXPECT_FLOAT_EQ(v[29 * fd + 15], 0.75f);
  EXPECT_FLOAT_EQ(v[29 * fd + 16], 1.0f);
  for (int t = 2; t <= 40; ++t) w.Push(FrameOf(static_cast<float>(t)), 0, eff, 0);
  EXPECT_TRUE(w.full());
  v = w.vector();
  // 40 frames pushed: the window holds frames 11..40, oldest first.
  for (int k = 0; k < 30; ++k) EXPECT_FLOAT_EQ(v[k * fd], static_cast<float>(11 + k)) << k;
  EXPECT_EQ(w.newest()[0], 40.0f);
  w.Reset();
  for (const float x : w.vector()) EXPECT_EQ(x, 0.0f);
}

TEST(ContextTest, ZeroChannelAndNorm) {
  ContextLayout l{3};
  ContextWindow w(l);
  const std::vector<float> eff = {1, 0, 1};
  for (int t = 0; t < 30; ++t) w.Push(FrameOf(2), 1, eff, 1);
  std::vector<float> a(w.vector().begin(), w.vector().end());
  EXPECT_GT(ChannelNorm(l, a, Channel::kAudition), 0);
  EXPECT_NEAR(ChannelNorm(l, a, Channel::kAction), std::sqrt(60.0), 1e-9);
  std::vector<float> b = a;
  ZeroChannel(l, a, Channel::kAudition);
  ZeroChannel(l, b, Channel::kAction);
  for (int i = 0; i < l.dim(); ++i) {
    EXPECT_EQ(a[i], l.IsAudioComponent(i) ? 0.0f : w.vector()[i]) << i;
    EXPECT_EQ(b[i], l.IsActionComponent(i) ? 0.0f : w.vector()[i]) << i;
  }
  EXPECT_EQ(ChannelNorm(l, a, Channel::kAudition), 0.0);
}

TEST(ContextTest, HashState) {
  ContextWindow a(ContextLayout{1}), b(ContextLayout{1});
  const std::vector<float> eff = {0};
  a.Push(FrameOf(1), 0, eff, 0);
  b.Push(FrameOf(1), 0, eff, 0);
  Hasher ha, hb;
  a.HashState(ha);
  b.HashState(hb);
  EXPECT_EQ(ha.Digest(), hb.Digest());
  b.Push(FrameOf(1), 0, eff, 0);
  Hasher hc;
  b.HashState(hc);
  EXPECT_NE(ha.Digest(), hc.Digest());
}

}  // namespace
}  // namespace sail::audio
