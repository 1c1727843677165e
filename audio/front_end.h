// AudioFrontEnd: the whole per-tick audio path in one object, for the benchmark,
// the tests and any caller that does not need the pieces separately:
//   200 samples -> MfccExtractor -> MfccNormalizer -> ContextWindow.
// The agent may equally use the three classes directly (same results).
//
// Thread-safety: not shared between threads. Allocation-free per tick.
#ifndef SAIL_AUDIO_FRONT_END_H_
#define SAIL_AUDIO_FRONT_END_H_

#include <span>
#include <vector>

#include "audio/context.h"
#include "audio/mfcc.h"
#include "audio/normalizer.h"
#include "util/hash.h"

namespace sail::audio {

class AudioFrontEnd {
 public:
  explicit AudioFrontEnd(ContextLayout layout, const NormalizerParams& params = {})
      : norm_(params), window_(layout) {
    frames_.reserve(8);
  }

  // One tick: pushes the hop's samples; for every MFCC frame that completes
  // (exactly one per tick from the 2nd tick on when ticks are kHop samples),
  // normalises it and pushes it into the context with the given sensors.
  // Returns the number of frames pushed (0 on the very first tick).
  // REQUIRES: effector_sensors.size() == layout.effectors.
  int Tick(std::span<const float> samples, float reward, std::span<const float> effector_sensors,
           float attention) {
    frames_.clear();
    mfcc_.Push(samples, &frames_);
    for (MfccFrame& f : frames_) {
      raw_ = f;
      norm_.Apply(f);
      window_.Push(f, reward, effector_sensors, attention);
    }
    return static_cast<int>(frames_.size());
  }

  std::span<const float> context() const noexcept { return window_.vector(); }
  const MfccFrame& last_raw_frame() const noexcept { return raw_; }
  const MfccExtractor& mfcc() const noexcept { return mfcc_; }
  const MfccNormalizer& normalizer() const noexcept { return norm_; }
  const ContextWindow& window() const noexcept { return window_; }

  void HashState(Hasher& h) const {
    mfcc_.HashState(h);
    norm_.HashState(h);
    window_.HashState(h);
  }

 private:
  MfccExtractor mfcc_;
  MfccNormalizer norm_;
  ContextWindow window_;
  std::vector<MfccFrame> frames_;
  MfccFrame raw_{};
};

}  // namespace sail::audio

#endif  // SAIL_AUDIO_FRONT_END_H_
