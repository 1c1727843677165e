// The last context the agent sees each tick (docs/audio.md, "Context"):
// the last ContextLayout::kFrames frames concatenated, OLDEST FIRST, each frame
//   [13 normalised MFCC | reward | K effector sensors | attention].
// Frames not yet seen are zeros. With K = 4: 30 * 19 = 570 floats.
//
// Intermodal attention (engine) zeroes one of two channels:
//   Channel::kAudition -> the 13 MFCC components of every frame;
//   Channel::kAction   -> the K effector-sensor components of every frame.
// The reward and attention components belong to neither channel and are never
// zeroed.
//
// Thread-safety: a ContextWindow is not shared between threads.
#ifndef SAIL_AUDIO_CONTEXT_H_
#define SAIL_AUDIO_CONTEXT_H_

#include <cstdint>
#include <span>
#include <vector>

#include "audio/mfcc.h"
#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::audio {

enum class Channel : int { kAudition = 0, kAction = 1 };

struct ContextLayout {
  int effectors = 4;  // K >= 0
  static constexpr int kFrames = 30;
  static constexpr int kMfcc = MfccExtractor::kCoeffs;

  // Offsets inside one frame.
  static constexpr int mfcc_offset() { return 0; }
  static constexpr int reward_offset() { return kMfcc; }
  static constexpr int effector_offset() { return kMfcc + 1; }
  int attention_offset() const { return kMfcc + 1 + effectors; }

  int frame_dim() const { return kMfcc + 1 + effectors + 1; }
  int dim() const { return kFrames * frame_dim(); }

  // Classification of component i of the full vector (0 <= i < dim()).
  bool IsAudioComponent(int i) const { return i % frame_dim() < kMfcc; }
  bool IsActionComponent(int i) const {
    const int j = i % frame_dim();
    return j >= effector_offset() && j < effector_offset() + effectors;
  }
  bool IsRewardComponent(int i) const { return i % frame_dim() == reward_offset(); }
  bool IsAttentionComponent(int i) const { return i % frame_dim() == attention_offset(); }
  bool InChannel(int i, Channel c) const {
    return c == Channel::kAudition ? IsAudioComponent(i) : IsActionComponent(i);
  }
};

// Zeroes every component of `channel` in ctx (a vector of layout.dim() floats,
// e.g. a copy of ContextWindow::vector()). REQUIRES: ctx.size() == layout.dim().
void ZeroChannel(const ContextLayout& layout, std::span<float> ctx, Channel channel) noexcept;

// Euclidean norm of the `channel` part of ctx (the magnitude m(t) attention
// tracks). REQUIRES: ctx.size() == layout.dim().
double ChannelNorm(const ContextLayout& layout, std::span<const float> ctx, Channel channel) noexcept;

class ContextWindow {
 public:
  // REQUIRES: layout.effectors >= 0. Allocates once, here.
  explicit ContextWindow(ContextLayout layout);

  // Appends one frame (the oldest one drops out). Allocation-free.
  // REQUIRES: effector_sensors.size() == layout().effectors.
  void Push(const MfccFrame& normalized_mfcc, float reward,
            std::span<const float> effector_sensors, float attention) noexcept;

  // The last kFrames frames, oldest first; valid until the next Push/Reset.
  std::span<const float> vector() const noexcept { return {buf_.data(), buf_.size()}; }

  // The newest frame (frame_dim() floats); zeros before the first Push.
  std::span<const float> newest() const noexcept;

  // Overwrites the 13 MFCC components of frame `frame` (0 = oldest) and
  // nothing else. REQUIRES: 0 <= frame < kFrames.
  void SetMfcc(int frame, const MfccFrame& mfcc) noexcept;

  // All zeros again.
  void Reset() noexcept;

  const ContextLayout& layout() const noexcept { return layout_; }
  uint64_t frames_pushed() const noexcept { return pushed_; }
  bool full() const noexcept { return pushed_ >= ContextLayout::kFrames; }

  // Feeds the layout, the count and the vector into h.
  void HashState(Hasher& h) const;
  // The count and the vector as bytes, and back. LoadState returns false
  // (unchanged) on short bytes or a vector of another dimension.
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

 private:
  ContextLayout layout_;
  std::vector<float> buf_;  // dim() floats, oldest frame first
  uint64_t pushed_ = 0;
};

}  // namespace sail::audio

#endif  // SAIL_AUDIO_CONTEXT_H_
