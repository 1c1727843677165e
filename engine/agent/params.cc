#include "engine/agent/params.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <string>
#include <string_view>
#include <variant>

namespace sail::engine {

AgentParams DefaultAgentParams() {
  AgentParams p;
  // Level 1 sees the 30-frame context; level 2 the 3-block primed sensation,
  // whose noise is averaged over 10 frames, and groups more coarsely (§IV).
  p.trees.l1.delta_x = 1.5f;
  p.trees.l2.delta_x = 2.0f;
  // 64 microclusters per leaf (IHDR's own default was 64 then 256 from
  // session 21; the agent's figures were measured with 64): the agent's
  // decisions hinge on the nearest prototype, and with 24-32 per leaf the beam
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
    if (q->lookahead < 0 || q->lookahead > 2) return bad("puq.lookahead");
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
  if (!(v.action_share >= 0 && v.action_share <= 1)) return bad("value.action_share");
  if (!(v.rival_margin >= 0 && std::isfinite(v.rival_margin))) return bad("value.rival_margin");
  if (!std::isfinite(v.gate)) return bad("value.gate");
  if (!(v.credit_weight >= 0 && v.credit_weight <= 1)) return bad("value.credit_weight");
  if (!(v.internal_weight >= 0 && v.internal_weight <= 1)) return bad("value.internal_weight");
  if (!(v.r_action_floor >= 0 && v.r_action_floor <= 1)) return bad("value.r_action_floor");
  if (!(v.confirm_ticks >= 0 && v.confirm_ticks <= kMaxConfirmTicks)) return bad("value.confirm_ticks");
  if (!(v.max_run_ticks >= 0 && v.max_run_ticks <= kMaxRunTicks)) return bad("value.max_run_ticks");
  if (!(v.min_run_ticks >= 0 && v.min_run_ticks <= kMaxRunTicks)) return bad("value.min_run_ticks");
  if (!(v.evidence_decay >= 0 && v.evidence_decay < 1)) return bad("value.evidence_decay");
  if (!(v.evidence_theta > 0 && std::isfinite(v.evidence_theta))) return bad("value.evidence_theta");
  if (!(p.trees.backtrack >= 0 && p.trees.backtrack <= kMaxBacktrackLeaves)) return bad("trees.backtrack");
  if (v.internal_rtree != 0 && v.internal_rtree != 1) return bad("value.internal_rtree");
  if (v.blur_rival != 0 && v.blur_rival != 1) return bad("value.blur_rival");
  if (v.r_support != 0 && v.r_support != 1) return bad("value.r_support");
  if (v.inherit < 0 || v.inherit > 2) return bad("value.inherit");
  if (p.context.attention_in_action != 0 && p.context.attention_in_action != 1) return bad("context.attention_in_action");
  if (p.context.action_history != 0 && p.context.action_history != 1) return bad("context.action_history");
  if (!(p.context.regate_depth == 0 ||
        (p.context.regate_depth >= kMinRegateDepth && p.context.regate_depth <= kMaxRegateDepth))) {
    return bad("context.regate_depth");
  }
  if (!(p.attention.beta > 0 && p.attention.beta <= 1)) return bad("attention.beta");
  if (!(p.attention.beta_mean > 0 && p.attention.beta_mean <= 1)) return bad("attention.beta_mean");
  if (!(p.attention.audio_scale > 0)) return bad("attention.audio_scale");
  if (!(p.attention.action_scale > 0)) return bad("attention.action_scale");
  if (!(p.attention.salience_floor >= 0 && std::isfinite(p.attention.salience_floor))) {
    return bad("attention.salience_floor");
  }
  const ContextParams& c = p.context;
  for (double g : {c.audio_gain, c.reward_gain, c.action_gain, c.attention_gain, c.mfcc_scale}) {
    if (!(g >= 0 && std::isfinite(g))) return bad("context gains");
  }
  return Status::Ok();
}

namespace {

using FieldPtr = std::variant<double*, float*, int*, uint32_t*>;

// The one list of settable fields; names follow the struct members.
std::vector<std::pair<std::string, FieldPtr>> Fields(AgentParams& p) {
  std::vector<std::pair<std::string, FieldPtr>> f;
  for (auto [pre, q] : {std::pair{"puq1.", &p.puq1}, std::pair{"puq2.", &p.puq2}}) {
    f.emplace_back(std::string(pre) + "length", &q->length);
    f.emplace_back(std::string(pre) + "gamma", &q->gamma);
    f.emplace_back(std::string(pre) + "mu", &q->mu);
    f.emplace_back(std::string(pre) + "n_cap", &q->n_cap);
    f.emplace_back(std::string(pre) + "lookahead", &q->lookahead);
  }
  f.emplace_back("primed.capacity", &p.primed.capacity);
  f.emplace_back("primed.sensation_blocks", &p.primed.sensation_blocks);
  f.emplace_back("primed.action_match", &p.primed.action_match);
  f.emplace_back("primed.sensation_floor", &p.primed.sensation_floor);
  f.emplace_back("value.epsilon", &p.value.epsilon);
  f.emplace_back("value.theta", &p.value.theta);
  f.emplace_back("value.action_min", &p.value.action_min);
  f.emplace_back("value.action_share", &p.value.action_share);
  f.emplace_back("value.rival_margin", &p.value.rival_margin);
  f.emplace_back("value.gate", &p.value.gate);
  f.emplace_back("value.credit_weight", &p.value.credit_weight);
  f.emplace_back("value.internal_weight", &p.value.internal_weight);
  f.emplace_back("value.internal_rtree", &p.value.internal_rtree);
  f.emplace_back("value.blur_rival", &p.value.blur_rival);
  f.emplace_back("value.r_support", &p.value.r_support);
  f.emplace_back("value.inherit", &p.value.inherit);
  f.emplace_back("value.r_action_floor", &p.value.r_action_floor);
  f.emplace_back("value.confirm_ticks", &p.value.confirm_ticks);
  f.emplace_back("value.max_run_ticks", &p.value.max_run_ticks);
  f.emplace_back("value.min_run_ticks", &p.value.min_run_ticks);
  f.emplace_back("value.evidence_decay", &p.value.evidence_decay);
  f.emplace_back("value.evidence_theta", &p.value.evidence_theta);
  f.emplace_back("attention.beta", &p.attention.beta);
  f.emplace_back("attention.beta_mean", &p.attention.beta_mean);
  f.emplace_back("attention.audio_scale", &p.attention.audio_scale);
  f.emplace_back("attention.action_scale", &p.attention.action_scale);
  f.emplace_back("attention.salience_floor", &p.attention.salience_floor);
  f.emplace_back("context.audio_gain", &p.context.audio_gain);
  f.emplace_back("context.reward_gain", &p.context.reward_gain);
  f.emplace_back("context.action_gain", &p.context.action_gain);
  f.emplace_back("context.attention_gain", &p.context.attention_gain);
  f.emplace_back("context.attention_in_action", &p.context.attention_in_action);
  f.emplace_back("context.action_history", &p.context.action_history);
  f.emplace_back("context.mfcc_scale", &p.context.mfcc_scale);
  f.emplace_back("context.regate_depth", &p.context.regate_depth);
  for (auto [pre, t] : {std::pair{"trees.l1.", &p.trees.l1}, std::pair{"trees.l2.", &p.trees.l2}}) {
    f.emplace_back(std::string(pre) + "delta_x", &t->delta_x);
    f.emplace_back(std::string(pre) + "delta_y", &t->delta_y);
    f.emplace_back(std::string(pre) + "q", &t->q);
    f.emplace_back(std::string(pre) + "leaf_capacity", &t->leaf_capacity);
    f.emplace_back(std::string(pre) + "spawn_nspp", &t->spawn_nspp);
    f.emplace_back(std::string(pre) + "beam", &t->beam);
  }
  f.emplace_back("trees.backtrack", &p.trees.backtrack);
  return f;
}

}  // namespace

Status SetParam(AgentParams* p, const std::string& name, const std::string& value) {
  for (auto& [n, field] : Fields(*p)) {
    if (n != name) continue;
    const char* b = value.c_str();
    char* e = nullptr;
    errno = 0;
    const bool integral = !std::holds_alternative<double*>(field) && !std::holds_alternative<float*>(field);
    const double d = integral ? 0.0 : std::strtod(b, &e);
    const long long i = integral ? std::strtoll(b, &e, 10) : 0;
    // strtod also takes "inf", "nan", hex floats and leading blanks; none is
    // a parameter value (value.epsilon=inf would silently stop every action).
    const bool plain = !value.empty() && (std::isdigit(static_cast<unsigned char>(value[0])) || value[0] == '-' ||
                                          value[0] == '+' || value[0] == '.') &&
                       value.find_first_of("xXnNiI") == std::string::npos;
    if (!plain || e == nullptr || *e != '\0' || errno != 0 || !std::isfinite(d)) {
      return Status::InvalidArgument("agent parameter " + name + ": '" + value + "' is not a finite number of its type");
    }
    if (auto* pd = std::get_if<double*>(&field)) **pd = d;
    else if (auto* pf = std::get_if<float*>(&field)) {
      if (std::fabs(d) > 3.0e38) return Status::InvalidArgument("agent parameter " + name + " out of range");
      **pf = static_cast<float>(d);
    }
    else if (auto* pi = std::get_if<int*>(&field)) {
      if (i < -1000000000LL || i > 1000000000LL) return Status::InvalidArgument("agent parameter " + name + " out of range");
      **pi = static_cast<int>(i);
    } else {
      if (i < 0 || i > 1000000000LL) return Status::InvalidArgument("agent parameter " + name + " out of range");
      *std::get<uint32_t*>(field) = static_cast<uint32_t>(i);
    }
    return Status::Ok();
  }
  return Status::InvalidArgument("unknown agent parameter '" + name + "'");
}

std::vector<std::string> ParamNames() {
  AgentParams p;
  std::vector<std::string> names;
  for (auto& [n, f] : Fields(p)) names.push_back(n);
  return names;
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
  h.UpdateI64(p.value.internal_rtree);
  h.UpdateI64(p.value.r_support);
  h.UpdateI64(p.value.inherit);
  h.UpdateI64(p.context.attention_in_action);
  // Hashed only when set, so that every state hash of the default agent is
  // the one it was before this experiment existed.
  if (p.context.action_history != 0) h.UpdateI64(p.context.action_history);
  for (const PuqParams* q : {&p.puq1, &p.puq2}) {
    if (q->lookahead != 0) h.UpdateI64(q->lookahead + 100);
  }
  if (p.value.action_share != 0) h.UpdateF64(p.value.action_share);
  // A named optional value: hashed with its name, only when set.
  auto tagged_i64 = [&h](std::string_view name, int64_t v) {
    if (v == 0) return;
    h.UpdateString(name);
    h.UpdateI64(v);
  };
  auto tagged_f64 = [&h](std::string_view name, double v) {
    if (v == 0) return;
    h.UpdateString(name);
    h.UpdateF64(v);
  };
  tagged_f64("rival_margin", p.value.rival_margin);
  tagged_i64("blur_rival", p.value.blur_rival);
  tagged_i64("confirm_ticks", p.value.confirm_ticks);
  tagged_i64("max_run_ticks", p.value.max_run_ticks);
  tagged_i64("min_run_ticks", p.value.min_run_ticks);
  if (p.value.evidence_decay != 0) {
    h.UpdateString("evidence");
    h.UpdateF64(p.value.evidence_decay);
    h.UpdateF64(p.value.evidence_theta);
  }
  tagged_i64("backtrack", p.trees.backtrack);
  tagged_f64("salience_floor", p.attention.salience_floor);
  tagged_f64("regate_depth", p.context.regate_depth);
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
