#include "engine/agent/regate.h"

#include <algorithm>

namespace sail::engine {

void RenderRegated(std::span<const HeardFrame> heard, double level_now, double depth, std::span<float> out) {
  constexpr size_t kM = audio::ContextLayout::kMfcc;
  for (size_t f = 0; f < heard.size(); ++f) {
    const HeardFrame& h = heard[f];
    // The higher level: a frame is judged against the loudest context it has
    // been part of only while that loudness lasts, and never against a level
    // that has since fallen below its own (the word's own tail stays).
    const bool regated = f + 1 < heard.size() && h.c0 <= std::max(level_now, h.level) - depth;
    for (size_t i = 0; i < kM; ++i) out[f * kM + i] = regated ? 0.0f : h.scaled[i];
  }
}

}  // namespace sail::engine
