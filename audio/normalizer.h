// Online loudness normalisation of the MFCC stream (docs/audio.md, "Loudness").
//
// A gain g multiplies every filter-bank energy by g^2, i.e. adds 2 ln g to every
// L_m. Since sum_m cos(pi i (m - 0.5) / 26) = 0 for i >= 1, a gain moves only c0
// (by sqrt(2/26) * 26 * 2 ln g); c1..c12 are level-free except where the
// 1e-10 floor clips. So the normaliser tracks the speech level of c0 (a peak
// follower with a slow decay) and expresses c0 relative to it. Per frame:
//
//   digital = c0 <= FloorC0() + silence_margin
//   if !digital: level = max(level, c0 - range)      // catch up
//   silent  = digital || c0 <= level - range
//   level  -= release * range              if silent  (fixed, level-free step)
//   level  += attack * (c0 - level)        if c0 > level
//   level  += follow * (c0 - level)        otherwise (quieter speech)
//   level   = max(level, FloorC0() + silence_margin)
//   silent:  f = [-range, 0, ..., 0]                 // one fixed "silence" frame
//   else:    c0' = max(c0 - level, -range)
//            c_i' = clamp((c0 - level + range) / fade, 0, 1) * c_i   (i >= 1)
//   (everything times `scale`)
//
// Every step except the digital-silence test is shift-equivariant in c0: a
// gain shifts c0 and level alike and leaves the output unchanged. Silence
// lowers the level by a fixed step (release * range per frame), never toward
// the absolute silence value, so silence cannot drag the level down by an
// amount that depends on how loud the last speaker was. It never sees
// utterance boundaries: streaming only, fixed-rate forgetting.
// Units: 1 c0 unit = 10 log10(e) / (sqrt(2/26) * 26) dB = 0.60 dB of gain.
//
// Thread-safety: not shared between threads. Deterministic (double arithmetic).
#ifndef SAIL_AUDIO_NORMALIZER_H_
#define SAIL_AUDIO_NORMALIZER_H_

#include "audio/mfcc.h"
#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::audio {

struct NormalizerParams {
  // Fraction of the gap closed per frame when c0 is above the level. 1 = the
  // level jumps to a new peak at once (a peak follower): the same word at two
  // gains then gives the same output from its first frames on (docs/audio.md
  // has the sweep: 0.5 left 5-10 units of residue per context).
  double attack = 1.0;
  // Fraction of the gap closed per frame when c0 is below the level but within
  // `range` (speech, quieter than the level): time constant 20 frames = 0.36 s,
  // about one word, so c0' keeps a word's loudness contour.
  double follow = 0.05;
  // Fraction of `range` the level falls per frame in gated silence (c0 more
  // than `range` below the level): 0.04 -> 1.6 c0-units (~1 dB) per frame,
  // ~53 dB/s, level-free, so silence never drags the level to the silence
  // value, yet a 24 dB quieter speaker 1 s after a loud one is matched.
  double release = 0.04;
  // How far below the level (in c0 units; 1 unit ~ 0.6 dB) a frame still counts.
  double range = 40.0;
  // Width (c0 units) of the fade of c1..c12 above the silence floor.
  double fade = 10.0;
  // Frames with c0 within this of FloorC0() (digital silence: every band at
  // the 1e-10 floor, or nearly) are silence at any level; also the lowest level.
  double silence_margin = 10.0;
  // Scale applied to c0' and c_i' on output (1 = raw cepstral units).
  double scale = 1.0;
};

class MfccNormalizer {
 public:
  // c0 of an all-floor frame: sqrt(2/26) * 26 * ln(1e-10) = -166.04...
  static double FloorC0() noexcept;

  explicit MfccNormalizer(const NormalizerParams& params = {});

  // Normalises f in place and updates the level. REQUIRES: f is finite.
  void Apply(MfccFrame& f) noexcept;

  // The raw frame `raw` (as MfccExtractor gave it) expressed relative to the
  // level `level` (level() for today's), without changing any state: silence
  // (the fixed frame) if it is digital silence or more than `range` below
  // `level`, otherwise c0' and the faded c1..c12 of the formula above. Apply
  // gives Render(f, level()) for the level it leaves, except when f itself was
  // gated as silence. For a frame heard earlier this re-gates it: low noise
  // heard after a long pause sets the level, so Apply passes it as sound; once
  // a word has raised the level, Render gives it back as silence.
  // REQUIRES: raw is finite; out != nullptr (it may alias nothing else).
  void Render(const MfccFrame& raw, double level, MfccFrame* out) const noexcept;

  // The lowest level, FloorC0() + silence_margin, also the initial one.
  double MinLevel() const noexcept;

  // Back to the initial state (level = MinLevel()).
  void Reset() noexcept;

  // The current speech-level estimate of c0.
  double level() const noexcept { return level_; }
  const NormalizerParams& params() const noexcept { return params_; }

  // Feeds the level and the frame count (and the parameters) into h.
  void HashState(Hasher& h) const;
  // The level and frame count as bytes, and back (the parameters come from
  // the configuration). LoadState returns false (unchanged) on short bytes.
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

 private:
  NormalizerParams params_;
  double level_;
  uint64_t frames_ = 0;
};

}  // namespace sail::audio

#endif  // SAIL_AUDIO_NORMALIZER_H_
