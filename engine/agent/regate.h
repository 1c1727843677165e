// The window's re-gating (AgentParams context.regate_depth, docs/agent.md
// "Session 14"): which frames the agent shows the core as silence because a
// later, louder sound has shown them to be background.
//
// Thread-safety: pure functions. Deterministic.
#ifndef SAIL_ENGINE_AGENT_REGATE_H_
#define SAIL_ENGINE_AGENT_REGATE_H_

#include <array>
#include <limits>
#include <span>

#include "audio/context.h"

namespace sail::engine {

// One frame of the window as the agent heard it.
struct HeardFrame {
  // The 13 features as the core was given them (normalised, relative to
  // digital silence, scaled): the zero vector is silence.
  std::array<float, audio::ContextLayout::kMfcc> scaled{};
  // The extractor's raw c0; +inf for a tick without a frame of its own,
  // which is never re-gated.
  double c0 = std::numeric_limits<double>::infinity();
  // The normaliser's level right after this frame.
  double level = 0;
};

// Writes the window the core sees into `out` (heard.size() * 13 floats, oldest
// first): the newest frame as heard; every older frame as heard, or as
// silence (zeros) while its c0 <= max(level_now, its own level) - depth.
// REQUIRES: out.size() == heard.size() * 13; depth >= the normaliser's range,
// so that no frame is re-gated at the level it was heard at.
void RenderRegated(std::span<const HeardFrame> heard, double level_now, double depth, std::span<float> out);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_REGATE_H_
