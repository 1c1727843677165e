#include "engine/agent/attention.h"

#include <cmath>

namespace sail::engine {

double IntermodalAttention::Track::Update(double m, double beta, double beta_mean) noexcept {
  if (!started) {
    // The first frame sets the baseline: a channel that has always been at
    // its level has shown no change yet.
    started = true;
    mean = m;
    var = 0;
    return 0;
  }
  // Upper semi-deviation: only a rise above the running mean counts as
  // salient change, so a channel going quiet (an action ending) does not hold
  // attention against a new utterance (docs/agent.md "Attention").
  const double d = m - mean;
  const double up = d > 0 ? d : 0.0;
  var = (1 - beta) * var + beta * up * up;
  // The mean follows faster than σ² forgets: a step up is salient for a few
  // frames, then remembered (decaying) for ~1/β frames.
  mean += beta_mean * d;
  return std::sqrt(var);
}

IntermodalAttention::Winner IntermodalAttention::Update(double audio_magnitude,
                                                        double action_magnitude) noexcept {
  e_audio_ = audio_.Update(audio_magnitude, p_.beta, p_.beta_mean) / p_.audio_scale;
  e_action_ = action_.Update(action_magnitude, p_.beta, p_.beta_mean) / p_.action_scale;
  winner_ = e_action_ > e_audio_ ? kAction : kAudition;
  return winner_;
}

void IntermodalAttention::SaveState(StateWriter& w) const {
  for (const Track* t : {&audio_, &action_}) {
    w.PutF64(t->mean);
    w.PutF64(t->var);
    w.PutBool(t->started);
  }
  w.PutF64(e_audio_);
  w.PutF64(e_action_);
  w.PutI64(winner_);
}

bool IntermodalAttention::LoadState(StateReader& r) {
  Track tracks[2];
  for (Track& t : tracks) {
    if (!r.GetF64(&t.mean) || !r.GetF64(&t.var) || !r.GetBool(&t.started)) return false;
  }
  double ea = 0, ex = 0;
  int64_t w = 0;
  if (!r.GetF64(&ea) || !r.GetF64(&ex) || !r.GetI64(&w)) return false;
  if (w != kAudition && w != kAction) return r.Fail();
  audio_ = tracks[0];
  action_ = tracks[1];
  e_audio_ = ea;
  e_action_ = ex;
  winner_ = static_cast<Winner>(w);
  return true;
}

void IntermodalAttention::HashState(Hasher& h) const {
  h.UpdateString("attention.v1");
  for (const Track* t : {&audio_, &action_}) {
    h.UpdateF64(t->mean);
    h.UpdateF64(t->var);
    h.UpdateU64(t->started ? 1 : 0);
  }
  h.UpdateI64(winner_);
}

}  // namespace sail::engine
