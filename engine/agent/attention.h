// Intermodal attention (paper §III-D): the channel selector of Fig. 10.
//
// Each channel (audition, action sensation) has an eligibility: the amnesic
// (upper semi-)deviation σ of the magnitude m(t) of its newest frame, tracked
// with fixed-rate forgetting so that it measures *recent* change
// (../shared/design/algorithm.md §3.2, recon):
//   d = m − m̄;  σ² ← (1 − β)·σ² + β·max(d, 0)²;  m̄ ← m̄ + β_m·d;  e = σ / scale
// with a fast mean (β_m) and a slower σ² (β), so σ measures recent steps.
// Only rises count: with the two-sided σ an action's *end* (1 → 0) outweighs
// the onset of the next utterance and the hint of Fig. 13 is never heard.
// Winner-take-all: action sensation wins iff e_action > e_audio (ties go to
// audition, the external channel); the owner zeroes the losing channel in the
// last context and senses the choice in the next frame. With a salience floor
// (AttentionParams::salience_floor > 0) a tick on which both eligibilities are
// below it is not salient(): the owner then zeroes neither channel.
//
// Thread-safety: none. Deterministic (double arithmetic).
#ifndef SAIL_ENGINE_AGENT_ATTENTION_H_
#define SAIL_ENGINE_AGENT_ATTENTION_H_

#include "engine/agent/params.h"
#include "util/hash.h"
#include "util/state_codec.h"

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
  // Whether the last Update found a salient channel (always true with the
  // floor at 0). Derived from the eligibilities, so it adds no state.
  bool salient() const noexcept {
    return p_.salience_floor <= 0 || e_audio_ >= p_.salience_floor || e_action_ >= p_.salience_floor;
  }

  void HashState(Hasher& h) const;
  // The two tracks, eligibilities and winner as bytes, and back. LoadState
  // returns false (unchanged) on short or damaged bytes.
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

 private:
  struct Track {
    double mean = 0, var = 0;
    bool started = false;
    double Update(double m, double beta, double beta_mean) noexcept;
  };
  AttentionParams p_;
  Track audio_, action_;
  double e_audio_ = 0, e_action_ = 0;
  Winner winner_ = kAudition;
};

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_ATTENTION_H_
