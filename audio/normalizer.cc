#include "audio/normalizer.h"

#include <algorithm>
#include <cmath>

namespace sail::audio {

double MfccNormalizer::FloorC0() noexcept {
  return std::sqrt(2.0 / MfccExtractor::kFilters) * MfccExtractor::kFilters *
         std::log(MfccExtractor::kLogFloor);
}

MfccNormalizer::MfccNormalizer(const NormalizerParams& params)
    : params_(params), level_(MinLevel()) {}

double MfccNormalizer::MinLevel() const noexcept { return FloorC0() + params_.silence_margin; }

void MfccNormalizer::Reset() noexcept {
  level_ = MinLevel();
  frames_ = 0;
}

void MfccNormalizer::Apply(MfccFrame& f) noexcept {
  const double c0 = f[0];
  const double range = params_.range;
  // Digital silence (within silence_margin of the all-floor value) is silence
  // whatever the level; it says nothing about a speaker's loudness.
  const bool digital_silence = c0 <= FloorC0() + params_.silence_margin;
  // Catch up with a frame far above the level at once (a new, louder source,
  // or speech after the level settled low): relative, so the state no longer
  // depends on the absolute level it came from.
  if (!digital_silence) level_ = std::max(level_, c0 - range);
  // Anything more than `range` below the level is silence too, and lowers the
  // level by a fixed step: the update never depends on how silent the silence
  // is (digital zero vs. a noise floor), so a gain cannot leak in through it.
  const bool silent = digital_silence || c0 <= level_ - range;
  if (silent) {
    level_ -= params_.release * range;
  } else if (c0 > level_) {
    level_ += params_.attack * (c0 - level_);
  } else {
    level_ += params_.follow * (c0 - level_);  // quieter speech
  }
  level_ = std::max(level_, MinLevel());
  ++frames_;

  if (silent) {
    f[0] = static_cast<float>(-params_.scale * range);
    for (int i = 1; i < MfccExtractor::kCoeffs; ++i) f[i] = 0.0f;
    return;
  }
  // A frame passed as sound lies above the new level's gate too (the level
  // moves toward c0, never past it, for attack <= 1), so Render gives it
  // exactly the formula's output.
  const MfccFrame raw = f;
  Render(raw, level_, &f);
}

void MfccNormalizer::Render(const MfccFrame& raw, double level, MfccFrame* out) const noexcept {
  const double c0 = raw[0];
  const double range = params_.range;
  if (c0 <= FloorC0() + params_.silence_margin || c0 <= level - range) {
    (*out)[0] = static_cast<float>(-params_.scale * range);
    for (int i = 1; i < MfccExtractor::kCoeffs; ++i) (*out)[i] = 0.0f;
    return;
  }
  const double rel = c0 - level;
  const double gate = std::clamp((rel + range) / params_.fade, 0.0, 1.0);
  (*out)[0] = static_cast<float>(params_.scale * std::max(rel, -range));
  for (int i = 1; i < MfccExtractor::kCoeffs; ++i) {
    (*out)[i] = static_cast<float>(params_.scale * gate * raw[i]);
  }
}

void MfccNormalizer::SaveState(StateWriter& w) const {
  w.PutF64(level_);
  w.PutU64(frames_);
}

bool MfccNormalizer::LoadState(StateReader& r) {
  double level = 0;
  uint64_t frames = 0;
  if (!r.GetF64(&level) || !r.GetU64(&frames)) return false;
  level_ = level;
  frames_ = frames;
  return true;
}

void MfccNormalizer::HashState(Hasher& h) const {
  h.UpdateString("mfccnorm.v1");
  h.UpdateF64(params_.attack);
  h.UpdateF64(params_.follow);
  h.UpdateF64(params_.release);
  h.UpdateF64(params_.range);
  h.UpdateF64(params_.fade);
  h.UpdateF64(params_.silence_margin);
  h.UpdateF64(params_.scale);
  h.UpdateF64(level_);
  h.UpdateU64(frames_);
}

}  // namespace sail::audio
