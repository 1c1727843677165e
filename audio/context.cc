#include "audio/context.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstring>

namespace sail::audio {

void ZeroChannel(const ContextLayout& layout, std::span<float> ctx, Channel channel) noexcept {
  assert(static_cast<int>(ctx.size()) == layout.dim());
  const int fd = layout.frame_dim();
  const int off = channel == Channel::kAudition ? ContextLayout::mfcc_offset()
                                                : ContextLayout::effector_offset();
  const int len = channel == Channel::kAudition ? ContextLayout::kMfcc : layout.effectors;
  for (int t = 0; t < ContextLayout::kFrames; ++t) {
    std::fill_n(ctx.begin() + t * fd + off, len, 0.0f);
  }
}

double ChannelNorm(const ContextLayout& layout, std::span<const float> ctx, Channel channel) noexcept {
  assert(static_cast<int>(ctx.size()) == layout.dim());
  const int fd = layout.frame_dim();
  const int off = channel == Channel::kAudition ? ContextLayout::mfcc_offset()
                                                : ContextLayout::effector_offset();
  const int len = channel == Channel::kAudition ? ContextLayout::kMfcc : layout.effectors;
  double s = 0;
  for (int t = 0; t < ContextLayout::kFrames; ++t) {
    for (int j = 0; j < len; ++j) {
      const double v = ctx[t * fd + off + j];
      s += v * v;
    }
  }
  return std::sqrt(s);
}

ContextWindow::ContextWindow(ContextLayout layout)
    : layout_(layout), buf_(static_cast<size_t>(layout.dim()), 0.0f) {
  assert(layout.effectors >= 0);
}

void ContextWindow::Push(const MfccFrame& normalized_mfcc, float reward,
                         std::span<const float> effector_sensors, float attention) noexcept {
  assert(static_cast<int>(effector_sensors.size()) == layout_.effectors);
  const size_t fd = static_cast<size_t>(layout_.frame_dim());
  // Oldest first: shift everything one frame to the front, write the newest
  // at the back (a 30-frame memmove is cheaper than the rest of the tick).
  std::memmove(buf_.data(), buf_.data() + fd, (buf_.size() - fd) * sizeof(float));
  float* f = buf_.data() + buf_.size() - fd;
  std::copy(normalized_mfcc.begin(), normalized_mfcc.end(), f);
  f[ContextLayout::reward_offset()] = reward;
  std::copy(effector_sensors.begin(), effector_sensors.end(), f + ContextLayout::effector_offset());
  f[layout_.attention_offset()] = attention;
  ++pushed_;
}

std::span<const float> ContextWindow::newest() const noexcept {
  const size_t fd = static_cast<size_t>(layout_.frame_dim());
  return {buf_.data() + buf_.size() - fd, fd};
}

void ContextWindow::SetMfcc(int frame, const MfccFrame& mfcc) noexcept {
  std::copy(mfcc.begin(), mfcc.end(),
            buf_.begin() + static_cast<std::ptrdiff_t>(frame) * layout_.frame_dim() + ContextLayout::mfcc_offset());
}

void ContextWindow::Reset() noexcept {
  std::fill(buf_.begin(), buf_.end(), 0.0f);
  pushed_ = 0;
}

void ContextWindow::SaveState(StateWriter& w) const {
  w.PutU64(pushed_);
  w.PutF32s(buf_);
}

bool ContextWindow::LoadState(StateReader& r) {
  uint64_t pushed = 0;
  std::vector<float> buf(buf_.size());
  if (!r.GetU64(&pushed) || !r.GetF32s(buf)) return false;
  pushed_ = pushed;
  buf_ = std::move(buf);
  return true;
}

void ContextWindow::HashState(Hasher& h) const {
  h.UpdateString("context.v1");
  h.UpdateI64(layout_.effectors);
  h.UpdateU64(pushed_);
  h.UpdateF32(buf_);
}

}  // namespace sail::audio
