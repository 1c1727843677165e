// Online loudness normalisation of the MFCC stream (docs/audio.md, "Loudness").
//
// A gain g multiplies every filter-bank energy by g^2, i.e. adds 2 ln g to every
// L_m. Since sum_m cos(pi i (m - 0.5) / 26) = 0 for i >= 1, a gain moves only c0
// (by sqrt(2/26) * 26 * 2 ln g); c1..c12 are level-free except where the
// 1e-10 floor clips. So the normaliser tracks the speech level of c0 and
// expresses c0 relative to it:
//
//   x   = max(c0, level - range)            // anything far below the level is "silence"
//   level += (x > level ? attack : release) * (x - level)
//   level  = max(level, floor_c0)
//   c0'    = max(c0 - level, -range)
//   g      = clamp((c0 - level + range) / fade, 0, 1)
//   c_i'   = g * c_i   (i >= 1)              // frames near the floor fade to the
//                                            // same "silence" vector
// Every step is shift-equivariant in c0 (a gain shifts c0 and level alike and
// leaves c0', g unchanged), the update uses the frame's value relative to the
// level only, so silence lowers the level at a bounded, level-free rate
// (release * range per frame) and never drags it to the absolute silence value.
// It never sees utterance boundaries: streaming only, fixed-rate forgetting.
//
// Thread-safety: not shared between threads. Deterministic (double arithmetic).
#ifndef SAIL_AUDIO_NORMALIZER_H_
#define SAIL_AUDIO_NORMALIZER_H_

#include "audio/mfcc.h"
#include "util/hash.h"

namespace sail::audio {

struct NormalizerParams {
  // Fraction of the gap closed per frame when c0 is above the level (fast:
  // a new loud speaker is followed within a few frames).
  double attack = 0.5;
  // Fraction of the gap closed per frame when below (slow: 0.01 -> in
  // silence the level falls range*release = 0.4 c0-units (~0.24 dB) per frame,
  // ~13 dB/s, so a 25 dB quieter speaker is reached within a 3.5 s gap).
  double release = 0.01;
  // How far below the level (in c0 units; 1 unit ~ 0.6 dB) a frame still counts.
  double range = 40.0;
  // Width (c0 units) of the fade of c1..c12 above the silence floor.
  double fade = 10.0;
  // Scale applied to c0' and c_i' on output (1 = raw cepstral units).
  double scale = 1.0;
};

class MfccNormalizer {
 public:
  // c0 of an all-floor frame: sqrt(2/26) * 26 * ln(1e-10) = -166.06...
  static double FloorC0() noexcept;

  explicit MfccNormalizer(const NormalizerParams& params = {});

  // Normalises f in place and updates the level. REQUIRES: f is finite.
  void Apply(MfccFrame& f) noexcept;

  // Back to the initial state (level = FloorC0()).
  void Reset() noexcept;

  // The current speech-level estimate of c0.
  double level() const noexcept { return level_; }
  const NormalizerParams& params() const noexcept { return params_; }

  // Feeds the level and the frame count (and the parameters) into h.
  void HashState(Hasher& h) const;

 private:
  NormalizerParams params_;
  double level_;
  uint64_t frames_ = 0;
};

}  // namespace sail::audio

#endif  // SAIL_AUDIO_NORMALIZER_H_
