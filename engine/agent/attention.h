// Intermodal attention (paper §III-D): the channel selector of Fig. 10.
//
// Each channel (audition, action sensation) has an eligibility: the standard
// deviation σ of the magnitude m(t) of its newest frame, tracked with
// fixed-rate forgetting so that it measures *recent* change
// (../shared/design/algorithm.md §3.2, recon):
//   m̄ ← (1 − β)·m̄ + β·m;   σ² ← (1 − β)·σ² + β·(m − m̄)²;   e = σ / scale
// Winner-take-all: action sensation wins iff e_action > e_audio (ties go to
// audition, the external channel); the owner zeroes the losing channel in the
// last context and senses the choice in the next frame.
//
// Thread-safety: none. Deterministic (double arithmetic).
#ifndef SAIL_ENGINE_AGENT_ATTENTION_H_
#define SAIL_ENGINE_AGENT_ATTENTION_H_

#include "engine/agent/params.h"
#include "util/hash.h"

namespace sail::engine {

class IntermodalAttention {
 public:
  enum Winner : int { kAudition = 0, kAction = 1 };

  explicit IntermodalAttention(const AttentionParams& p) : p_(p) {}

  // Feeds the newest frame's channel magnitudes; returns the winner.
  Winner Update(double audio_magnitude, double action_magnitude) noexcept;

  double eligibility_audio() const noexcept { return e_audio_; }
  double eligibility_action() const noexcept { return e_action_; }
  Winner winner() const noexcept { return winner_; }

  void HashState(Hasher& h) const;

 private:
  struct Track {
    double mean = 0, var = 0;
    bool started = false;
    double Update(double m, double beta) noexcept;
  };
  AttentionParams p_;
  Track audio_, action_;
  double e_audio_ = 0, e_action_ = 0;
  Winner winner_ = kAudition;
};

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_ATTENTION_H_
