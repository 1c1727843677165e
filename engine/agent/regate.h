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
  // The highest level of the normaliser since this frame was heard (its own
  // level, right after it, included).
  double level = 0;
};

// One tick of the re-gating: raises every frame's `level` to level_now, then
// writes the window the core sees into `out` (heard.size() * 13 floats,
// oldest first): the newest frame as heard; every older frame as heard, or as
// silence (zeros) if its c0 <= its level - depth. Once silenced, a frame stays
// silent while it is in the window.
// REQUIRES: out.size() == heard.size() * 13; depth >= the normaliser's range,
// so that no frame is re-gated at the level it was heard at.
void RenderRegated(std::span<HeardFrame> heard, double level_now, double depth, std::span<float> out);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_REGATE_H_
