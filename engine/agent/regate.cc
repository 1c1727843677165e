#include "engine/agent/regate.h"

#include <algorithm>

namespace sail::engine {

void RenderRegated(std::span<HeardFrame> heard, double level_now, double depth, std::span<float> out) {
  constexpr size_t kM = audio::ContextLayout::kMfcc;
  for (size_t f = 0; f < heard.size(); ++f) {
    HeardFrame& h = heard[f];
    // The highest level since, not today's: the level falls again during the
    // word (it follows quieter speech), and the noise before the word must
    // not come back mid-word. A frame heard after the peak (the word's tail)
    // is judged against its own level, so it stays as heard.
    h.level = std::max(h.level, level_now);
    const bool regated = f + 1 < heard.size() && h.c0 <= h.level - depth;
    for (size_t i = 0; i < kM; ++i) out[f * kM + i] = regated ? 0.0f : h.scaled[i];
  }
}

}  // namespace sail::engine
