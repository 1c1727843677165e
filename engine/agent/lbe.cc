#include "engine/agent/lbe.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace sail::engine {

namespace {

// What an entry's primed action proposes: the action (1..K; 0 = none) and
// whether it is blurred: its largest component reaches action_min but fails
// action_share ("something follows, not clear which").
struct Proposal {
  int action = 0;
  bool blurred = false;
};

Proposal Propose(std::span<const float> a, double action_min, double action_share) {
  int best = -1;
  float bv = 0;
  double positive = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (a[i] > 0) positive += a[i];
    if (best < 0 || a[i] > bv) {
      best = static_cast<int>(i);
      bv = a[i];
    }
  }
  if (best < 0 || bv < action_min) return {};
  if (action_share > 0 && bv < action_share * positive) return {0, true};
  return {best + 1, false};
}

void Blend(std::span<float> dst, std::span<const float> src, double w) {
  for (size_t i = 0; i < dst.size(); ++i) {
    dst[i] = static_cast<float>((1.0 - w) * dst[i] + w * src[i]);
  }
}

}  // namespace

Lbe::Lbe(std::string name, const PrimedLayout& layout, const AgentParams& params,
         const PuqParams& puq, std::unique_ptr<Regressor> rtree, std::unique_ptr<Regressor> ptree)
    : name_(std::move(name)),
      layout_(layout),
      params_(params),
      puq_params_(puq),
      rtree_(std::move(rtree)),
      ptree_(std::move(ptree)),
      puq_(puq.length),
      y_(static_cast<size_t>(layout.effectors + layout.sensation_dim)) {}

bool Lbe::Resolve(Regressor* tree, const Ref& ref, PrimedEntry* out) {
  if (tree == nullptr || ref.prototype == kNoPrototype || ref.slot < 0) return false;
  if (ref.prototype >= tree->prototype_count()) return false;
  PrimedList list(tree->Payload(ref.prototype), layout_);
  if (ref.slot >= list.size()) return false;
  PrimedEntry e = list.at(ref.slot);
  if (e.stamp() != ref.stamp) return false;  // the slot was reused
  *out = e;
  return true;
}

void Lbe::RecallTree(Regressor* tree, std::span<const float> x, TreeRecall* out,
                     std::vector<float>* sensation, std::vector<double>* rival) {
  *out = TreeRecall{};
  sensation->clear();
  if (tree == nullptr) return;
  const Retrieval ret = tree->Retrieve(x);
  if (!ret.found()) return;
  PrimedList list(ret.payload, layout_);
  if (list.size() == 0) return;
  out->found = true;
  out->prototype = ret.prototype;
  out->distance = ret.distance;
  const double denom = static_cast<double>(ret.distance) + params_.value.epsilon;
  for (int s = 0; s < list.size(); ++s) {
    const PrimedEntry e = list.at(s);
    const double c = e.value() / denom;
    if (out->slot < 0 || c > out->confidence) {
      out->slot = s;
      out->confidence = c;
      out->value = e.value();
    }
  }
  const PrimedEntry best = list.at(out->slot);
  out->action = Propose(best.action(), params_.value.action_min, params_.value.action_share).action;
  for (float a : best.action()) out->strength = std::max(out->strength, a);
  if (params_.value.rival_margin > 0) {
    // Best c per proposed action, for Recall's rival rule.
    std::vector<double>& per = *rival;
    // Slot effectors + 1: the best c of a blurred entry (value.blur_rival).
    per.assign(static_cast<size_t>(layout_.effectors) + 2, 0.0);
    for (int s = 0; s < list.size(); ++s) {
      const PrimedEntry e = list.at(s);
      const Proposal pr = Propose(e.action(), params_.value.action_min, params_.value.action_share);
      const size_t slot = pr.blurred && params_.value.blur_rival != 0 ? per.size() - 1 : static_cast<size_t>(pr.action);
      per[slot] = std::max(per[slot], e.value() / denom);
    }
  }
  sensation->assign(best.sensation().begin(), best.sensation().end());
}

void Lbe::Recall(std::span<const float> x, LbeRecall* out) {
  rival_r_.clear();
  rival_p_.clear();
  RecallTree(rtree_.get(), x, &out->r, &sens_r_, &rival_r_);
  RecallTree(ptree_.get(), x, &out->p, &sens_p_, &rival_p_);
  last_r_ = out->r;
  last_p_ = out->p;
  out->winner = -1;
  out->confidence = 0;
  out->action = 0;
  out->primed_sensation.clear();
  // Ties go to the R-tree (reality over priming).
  if (out->r.found && (!out->p.found || out->r.confidence >= out->p.confidence)) {
    out->winner = 0;
    out->confidence = out->r.confidence;
    out->action = out->r.action;
    out->primed_sensation = sens_r_;
  } else if (out->p.found) {
    out->winner = 1;
    out->confidence = out->p.confidence;
    out->action = out->p.action;
    out->primed_sensation = sens_p_;
  }
  if (params_.value.rival_margin > 0 && out->action != 0) {
    // Any entry of either recalled prototype that proposes another action is
    // a rival: the winner fires only if it is clearly ahead of all of them.
    double rival = 0;
    for (const std::vector<double>* per : {&rival_r_, &rival_p_}) {
      // The last slot (a blurred entry) is never the winner's own action, so
      // it rivals every action.
      for (size_t a = 1; a < per->size(); ++a) {
        if (static_cast<int>(a) != out->action) rival = std::max(rival, (*per)[a]);
      }
    }
    if (out->confidence < (1.0 + params_.value.rival_margin) * rival) out->action = 0;
  }
  out->candidate = out->action;
  if (!(out->confidence > params_.value.theta)) out->action = 0;
}

float Lbe::PValueNearest(const LbeRecall& rec, std::span<const float> action) {
  if (!rec.p.found || ptree_ == nullptr) return 0.0f;
  PrimedList list(ptree_->Payload(rec.p.prototype), layout_);
  const auto [slot, dist] = list.Nearest(action);
  (void)dist;
  return slot < 0 ? 0.0f : list.at(slot).value();
}

StatusOr<Lbe::Ref> Lbe::LearnTree(Regressor* tree, bool is_p, const LbeLearnInput& in) {
  const size_t k = static_cast<size_t>(layout_.effectors);
  std::copy(in.executed.begin(), in.executed.end(), y_.begin());
  std::copy(in.sensation.begin(), in.sensation.end(), y_.begin() + static_cast<std::ptrdiff_t>(k));
  SAIL_ASSIGN_OR_RETURN(const LearnResult res, tree->Learn(in.x, y_));
  PrimedList list(tree->Payload(res.prototype), layout_);
  const TreeRecall& recalled = is_p ? last_p_ : last_r_;
  if (res.created && recalled.found && (params_.value.inherit == 2 || (params_.value.inherit == 1 && !is_p)) &&
      recalled.prototype != res.prototype && recalled.prototype < tree->prototype_count()) {
    // A new prototype starts from the list of the prototype this context was
    // recalled as, each value scaled by ε/(d + ε): recalled at d ≈ 0, it gives
    // the confidence v/(d + ε) that the old match gave, so creating a
    // prototype never makes the agent less sure of what it was doing.
    const std::span<std::byte> src = tree->Payload(recalled.prototype);
    inherit_.assign(src.begin(), src.end());
    const PrimedList from(std::span<std::byte>(inherit_), layout_);
    const double scale = params_.value.epsilon / (static_cast<double>(recalled.distance) + params_.value.epsilon);
    for (int j = 0; j < from.size(); ++j) {
      const PrimedEntry f = from.at(j);
      list.Add(f.action(), static_cast<float>(f.value() * scale), f.sensation());
    }
  }
  auto [slot, dist] = list.Nearest(in.executed);
  if (slot < 0 || dist > params_.primed.action_match) {
    // Birth (§III-C): value 1 if the action was imposed, else 0.
    slot = list.Add(in.executed, in.imposed ? 1.0f : 0.0f, in.sensation);
  } else {
    PrimedEntry e = list.at(slot);
    const uint32_t visits = e.visits() == UINT32_MAX ? UINT32_MAX : e.visits() + 1;
    e.set_visits(visits);
    if (in.imposed) {
      // Step 5: the teacher's action and value 1.
      std::copy(in.executed.begin(), in.executed.end(), e.action().begin());
      e.set_value(1.0f);
    } else if (!is_p) {
      // The R-tree's immediate mapping is the amnesic mean of what followed;
      // the P-tree's action part is driven by its PUQ alone.
      const double w = std::max(1.0 / visits, params_.value.r_action_floor);
      Blend(e.action(), in.executed, w);
    }
  }
  PrimedEntry e = list.at(slot);
  if (in.internal && !in.imposed &&
      (is_p || params_.value.internal_rtree != 0)) {
    const double w = params_.value.internal_weight;
    e.set_value(static_cast<float>((1.0 - w) * e.value() + w * in.internal_value));
  }
  return Ref{res.prototype, slot, e.stamp()};
}

void Lbe::SweepLookahead() {
  if (puq_.size() < puq_.length() || puq_.size() < 2) return;
  PrimedEntry oldest(nullptr, layout_);
  const PuqItem& first = puq_.at(0);
  if (!Resolve(ptree_.get(), Ref{first.prototype, first.slot, first.stamp}, &oldest)) return;
  const double g = puq_params_.gamma;
  const bool support = params_.value.r_support != 0;
  const bool exclude_self = puq_params_.lookahead == 2;
  // Value, right to left: B_j = max(v(j), r_j + γ·B_(j+1)), B_newest =
  // v(newest): the best discounted value reachable from item j. Item 0's
  // target is r_0 + γ·B_1.
  double best = 0;
  // Action: the item j that maximises γ^j · (its clear strength), the largest
  // component of a_p(j) when it passes action_share (else 0). The value's
  // winner is often an ambiguous context (a word onset that precedes every
  // word): taking the action from it would blur a clear one behind it.
  // The entries below are views into the P-tree's payloads; nothing in this
  // sweep reallocates them, so they stay valid to the end.
  double clear_best = 0;
  int clear_from = -1;
  PrimedEntry clear_e(nullptr, layout_);
  // The sensation travels with the value's winner (−1: none).
  int from = -1;
  PrimedEntry from_e(nullptr, layout_);
  PrimedEntry e(nullptr, layout_);
  for (int j = puq_.size() - 1; j >= 1; --j) {
    const PuqItem& it = puq_.at(j);
    const bool ok = Resolve(ptree_.get(), Ref{it.prototype, it.slot, it.stamp}, &e);
    // lookahead = 2: the oldest entry's own later visits relay but are not a
    // source, so an entry cannot be its own future (a long silence would keep
    // whatever value it once had, and a context shared by consecutive trials
    // would close a loop from one trial to the next).
    const bool self =
        exclude_self && it.prototype == first.prototype && it.slot == first.slot && it.stamp == first.stamp;
    if (ok && !self) {
      double top = 0, positive = 0;
      for (float a : e.action()) {
        top = std::max<double>(top, a);
        if (a > 0) positive += a;
      }
      const double share = params_.value.action_share;
      const double clear = (share > 0 && top < share * positive) ? 0.0 : top * std::pow(g, j);
      if (clear > 0 && clear >= clear_best) {
        clear_best = clear;
        clear_from = j;
        clear_e = e;
      }
    }
    double v = ok && !self ? e.value() : -HUGE_VAL;
    if (support && !self) v = std::max<double>(v, it.support);
    if (j == puq_.size() - 1) {
      const bool source = v > -HUGE_VAL;
      best = source ? v : it.reward;
      from = source && ok ? j : -1;
      if (from >= 1) from_e = e;
      continue;
    }
    const double ahead = it.reward + g * best;
    if (v >= ahead) {
      best = v;
      from = ok ? j : -1;
      if (from >= 1) from_e = e;
    } else {
      best = ahead;
    }
  }
  const double target = first.reward + g * best;
  const uint32_t n = std::min(oldest.n() + 1, puq_params_.n_cap);
  oldest.set_n(n);
  const double w = PuqWeight(n, puq_params_);
  oldest.set_value(static_cast<float>((1.0 - w) * oldest.value() + w * target));
  if (from >= 1) PuqBlend(oldest.sensation(), from_e.sensation(), std::pow(g, from), w);
  if (clear_from >= 1) {
    PuqBlend(oldest.action(), clear_e.action(), std::pow(g, clear_from), w);
  } else {
    // Nothing clear follows within the queue: the primed action fades.
    for (float& a : oldest.action()) a = static_cast<float>((1.0 - w) * a);
  }
}

void Lbe::Sweep() {
  if (puq_params_.lookahead != 0) {
    SweepLookahead();
    return;
  }
  for (int i = puq_.size() - 2; i >= 0; --i) {
    const PuqItem& a = puq_.at(i);
    const PuqItem& b = puq_.at(i + 1);
    // A repeated entry is its own future: eq. (13) then decays it by γ per
    // tick of the run (long silence predicts nothing).
    PrimedEntry ea(nullptr, layout_), eb(nullptr, layout_);
    if (!Resolve(ptree_.get(), Ref{a.prototype, a.slot, a.stamp}, &ea)) continue;
    if (!Resolve(ptree_.get(), Ref{b.prototype, b.slot, b.stamp}, &eb)) continue;
    const uint32_t n = std::min(ea.n() + 1, puq_params_.n_cap);
    ea.set_n(n);
    const double w = PuqWeight(n, puq_params_);
    const double g = puq_params_.gamma;
    PuqBlend(ea.action(), eb.action(), g, w);
    PuqBlend(ea.sensation(), eb.sensation(), g, w);
    const double next = params_.value.r_support != 0 ? std::max<double>(eb.value(), b.support) : eb.value();
    ea.set_value(static_cast<float>((1.0 - w) * ea.value() + w * (a.reward + g * next)));
  }
}

Status Lbe::PrepareLearn() {
  if (rtree_ != nullptr) SAIL_RETURN_IF_ERROR(rtree_->PrepareLearn());
  if (ptree_ != nullptr) SAIL_RETURN_IF_ERROR(ptree_->PrepareLearn());
  return Status::Ok();
}

Status Lbe::Learn(const LbeLearnInput& in) {
  // The deferred write: the entry learned last tick is primed with this input.
  PrimedEntry e(nullptr, layout_);
  for (auto [tree, pending] : {std::pair{rtree_.get(), &pending_r_}, std::pair{ptree_.get(), &pending_p_}}) {
    if (Resolve(tree, *pending, &e)) {
      const double w = std::max(1.0 / std::max<uint32_t>(e.visits(), 1), params_.primed.sensation_floor);
      Blend(e.sensation(), in.sensation, w);
    }
    *pending = Ref{};
  }
  const double rho = params_.value.credit_weight;
  // A reward sensed at this tick answers what the agent did before it: it is
  // credited to the newest action start of an earlier tick, never to an action
  // that begins on this very tick (a wrong action of one tick, followed at once
  // by the right one, must be the one punished).
  if (rtree_ != nullptr) {
    if (in.reward != 0 && Resolve(rtree_.get(), r_action_start_, &e)) {
      e.set_value(static_cast<float>((1.0 - rho) * e.value() + rho * in.reward));
    }
    SAIL_ASSIGN_OR_RETURN(pending_r_, LearnTree(rtree_.get(), false, in));
    if (in.action_start) r_action_start_ = pending_r_;
  }
  if (ptree_ != nullptr) {
    SAIL_ASSIGN_OR_RETURN(pending_p_, LearnTree(ptree_.get(), true, in));
    float support = in.support;
    if (rtree_ != nullptr && Resolve(rtree_.get(), pending_r_, &e)) support = e.value();
    last_support_ = support;
    // Credited before this tick's item enters: when the queue is full and the
    // action start is its oldest item, the push below evicts it, so the
    // reward reaches that entry's value here but not the sweep.
    if (in.reward != 0) {
      const int idx = puq_.CreditActionStart(in.reward);
      if (idx >= 0) {
        const PuqItem& it = puq_.at(idx);
        if (Resolve(ptree_.get(), Ref{it.prototype, it.slot, it.stamp}, &e)) {
          e.set_value(static_cast<float>((1.0 - rho) * e.value() + rho * in.reward));
        }
      }
    }
    puq_.Push(PuqItem{pending_p_.prototype, pending_p_.slot, pending_p_.stamp, 0.0f, in.action_start, support});
    Sweep();
  }
  return Status::Ok();
}

void Lbe::ResetChains() {
  puq_.Clear();
  pending_r_ = pending_p_ = r_action_start_ = Ref{};
}

void Lbe::SaveState(StateWriter& w) const {
  puq_.SaveState(w);
  for (const Ref* r : {&pending_r_, &pending_p_, &r_action_start_}) {
    w.PutU32(r->prototype);
    w.PutI64(r->slot);
    w.PutU32(r->stamp);
  }
}

bool Lbe::LoadState(StateReader& r) {
  Ref refs[3];
  if (!puq_.LoadState(r)) return false;
  for (Ref& ref : refs) {
    int64_t slot = 0;
    if (!r.GetU32(&ref.prototype) || !r.GetI64(&slot) || !r.GetU32(&ref.stamp)) return false;
    if (slot < INT32_MIN || slot > INT32_MAX) return r.Fail();
    ref.slot = static_cast<int32_t>(slot);
  }
  pending_r_ = refs[0];
  pending_p_ = refs[1];
  r_action_start_ = refs[2];
  return true;
}

void Lbe::HashState(Hasher& h) const {
  h.UpdateString("lbe.v1");
  h.UpdateString(name_);
  puq_.HashState(h);
  for (const Ref* r : {&pending_r_, &pending_p_, &r_action_start_}) {
    h.UpdateU64(r->prototype);
    h.UpdateI64(r->slot);
    h.UpdateU64(r->stamp);
  }
  h.UpdateU64(rtree_ ? 1 : 0);
  if (rtree_) rtree_->HashState(h);
  h.UpdateU64(ptree_ ? 1 : 0);
  if (ptree_) ptree_->HashState(h);
}

}  // namespace sail::engine
