#include "engine/agent/attention.h"

#include <cmath>

namespace sail::engine {

double IntermodalAttention::Track::Update(double m, double beta) noexcept {
  if (!started) {
    // The first frame sets the baseline: a channel that has always been at
    // its level has shown no change yet.
    started = true;
    mean = m;
    var = 0;
    return 0;
  }
  mean = (1 - beta) * mean + beta * m;
  const double d = m - mean;
  var = (1 - beta) * var + beta * d * d;
  return std::sqrt(var);
}

IntermodalAttention::Winner IntermodalAttention::Update(double audio_magnitude,
                                                        double action_magnitude) noexcept {
  e_audio_ = audio_.Update(audio_magnitude, p_.beta) / p_.audio_scale;
  e_action_ = action_.Update(action_magnitude, p_.beta) / p_.action_scale;
  winner_ = e_action_ > e_audio_ ? kAction : kAudition;
  return winner_;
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
