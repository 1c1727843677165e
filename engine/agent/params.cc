#include "engine/agent/params.h"

#include <cmath>
#include <string>

namespace sail::engine {

AgentParams DefaultAgentParams() {
  AgentParams p;
  // Level 1 sees the 30-frame context; level 2 the 3-block primed sensation,
  // whose noise is averaged over 10 frames, and groups more coarsely (§IV).
  p.trees.l1.delta_x = 1.5f;
  p.trees.l2.delta_x = 2.0f;
  // Bigger leaves than the regressor's default: the agent's decisions hinge
  // on the nearest prototype, and with 24-32 microclusters per leaf the beam
  // search missed it often enough to break task transfer (docs/agent.md).
  p.trees.l1.leaf_capacity = 64;
  p.trees.l2.leaf_capacity = 64;
  return p;
}

Status ValidateParams(const AgentParams& p) {
  auto bad = [](const std::string& f) { return Status::InvalidArgument("agent parameter " + f + " out of range"); };
  for (const PuqParams* q : {&p.puq1, &p.puq2}) {
    if (q->length < 1 || q->length > 4096) return bad("puq.length");
    if (!(q->gamma > 0 && q->gamma <= 1)) return bad("puq.gamma");
    if (!(q->mu >= 0 && q->mu < 100)) return bad("puq.mu");
    if (q->n_cap < 1) return bad("puq.n_cap");
  }
  if (p.primed.capacity < 1 || p.primed.capacity > 64) return bad("primed.capacity");
  const int b = p.primed.sensation_blocks;
  if (b < 1 || b > 30 || 30 % b != 0) return bad("primed.sensation_blocks (must divide 30)");
  if (!(p.primed.action_match >= 0)) return bad("primed.action_match");
  if (!(p.primed.sensation_floor >= 0 && p.primed.sensation_floor <= 1)) return bad("primed.sensation_floor");
  const ValueParams& v = p.value;
  if (!(v.epsilon > 0)) return bad("value.epsilon");
  if (!std::isfinite(v.theta)) return bad("value.theta");
  if (!(v.action_min >= 0)) return bad("value.action_min");
  if (!std::isfinite(v.gate)) return bad("value.gate");
  if (!(v.credit_weight >= 0 && v.credit_weight <= 1)) return bad("value.credit_weight");
  if (!(v.internal_weight >= 0 && v.internal_weight <= 1)) return bad("value.internal_weight");
  if (!(v.r_action_floor >= 0 && v.r_action_floor <= 1)) return bad("value.r_action_floor");
  if (!(p.attention.beta > 0 && p.attention.beta <= 1)) return bad("attention.beta");
  if (!(p.attention.beta_mean > 0 && p.attention.beta_mean <= 1)) return bad("attention.beta_mean");
  if (!(p.attention.audio_scale > 0)) return bad("attention.audio_scale");
  if (!(p.attention.action_scale > 0)) return bad("attention.action_scale");
  const ContextParams& c = p.context;
  for (double g : {c.audio_gain, c.reward_gain, c.action_gain, c.attention_gain, c.mfcc_scale}) {
    if (!(g >= 0 && std::isfinite(g))) return bad("context gains");
  }
  return Status::Ok();
}

namespace {
void HashIhdr(const ihdr::IhdrParams& q, Hasher& h) {
  h.UpdateF64(q.delta_x);
  h.UpdateF64(q.delta_y);
  h.UpdateU64(q.q);
  h.UpdateU64(q.leaf_capacity);
  h.UpdateF64(q.spawn_nspp);
  h.UpdateU64(q.beam);
  h.UpdateF64(q.rho2);
  h.UpdateF64(q.n_s);
  for (const AmnesicParams* a : {&q.leaf_amnesic, &q.node_amnesic}) {
    h.UpdateF64(a->t1);
    h.UpdateF64(a->t2);
    h.UpdateF64(a->c);
    h.UpdateF64(a->m);
  }
}
}  // namespace

void HashParams(const AgentParams& p, Hasher& h) {
  h.UpdateString("agent.params.v1");
  for (const PuqParams* q : {&p.puq1, &p.puq2}) {
    h.UpdateI64(q->length);
    h.UpdateF64(q->gamma);
    h.UpdateF64(q->mu);
    h.UpdateU64(q->n_cap);
  }
  h.UpdateI64(p.primed.capacity);
  h.UpdateI64(p.primed.sensation_blocks);
  h.UpdateF64(p.primed.action_match);
  h.UpdateF64(p.primed.sensation_floor);
  for (double d : {p.value.epsilon, p.value.theta, p.value.action_min, p.value.gate, p.value.credit_weight,
                   p.value.internal_weight, p.value.r_action_floor, p.attention.beta, p.attention.beta_mean, p.attention.audio_scale,
                   p.attention.action_scale, p.context.audio_gain, p.context.reward_gain, p.context.action_gain,
                   p.context.attention_gain, p.context.mfcc_scale}) {
    h.UpdateF64(d);
  }
  HashIhdr(p.trees.l1, h);
  HashIhdr(p.trees.l2, h);
}

}  // namespace sail::engine
