#include "engine/agent/core.h"

#include <algorithm>
#include <cmath>

#include "engine/ihdr/ihdr.h"

namespace sail::engine {

namespace {

// The primary region of every tree the agent opens (session 4's values).
constexpr uint32_t kAgentRegionLevels = 1;
constexpr uint32_t kAgentRegionBudget = 192;
constexpr double kAgentRegionMargin = 0.1;

bool AllFinite(std::span<const float> v) {
  return std::all_of(v.begin(), v.end(), [](float f) { return std::isfinite(f); });
}

void OneHot(int action, std::vector<float>* v) {
  std::fill(v->begin(), v->end(), 0.0f);
  if (action > 0) (*v)[static_cast<size_t>(action - 1)] = 1.0f;
}

double Norm(std::span<const float> v) {
  double s = 0;
  for (float f : v) s += static_cast<double>(f) * f;
  return std::sqrt(s);
}

}  // namespace

int SensationDim(int effectors, const AgentParams& p) {
  return p.primed.sensation_blocks * (audio::ContextLayout::kMfcc + 2 + effectors);
}

StatusOr<std::unique_ptr<TwoLevelCore>> TwoLevelCore::Create(const CoreConfig& config,
                                                              const RegressorFactory& factory) {
  if (config.effectors < 1 || config.effectors > 16) {
    return Status::InvalidArgument("effectors must be in [1, 16], got " + std::to_string(config.effectors));
  }
  SAIL_RETURN_IF_ERROR(ValidateParams(config.params));
  const AgentParams& p = config.params;
  const int k = config.effectors;
  const audio::ContextLayout cl{k};
  const int s1 = SensationDim(k, p);
  const PrimedLayout layout{k, s1, p.primed.capacity};
  auto make = [&](const std::string& name, int x_dim, const ihdr::IhdrParams& ip)
      -> StatusOr<std::unique_ptr<Regressor>> {
    TreeSpec spec;
    spec.name = name;
    spec.shape = RegressorShape{static_cast<uint32_t>(x_dim), static_cast<uint32_t>(k + s1),
                                static_cast<uint32_t>(layout.payload_bytes())};
    spec.params = ip;
    spec.brute_force = config.ablate.ihdr;
    auto r = factory(spec);
    if (!r.ok()) return r.status().WithContext("tree " + name);
    const RegressorShape& got = r.value()->shape();
    if (got.x_dim != spec.shape.x_dim || got.y_dim != spec.shape.y_dim ||
        got.payload_bytes != spec.shape.payload_bytes) {
      return Status::FailedPrecondition("tree " + name + ": stored shape differs from this agent's (" +
                                        std::to_string(got.x_dim) + "/" + std::to_string(got.y_dim) + "/" +
                                        std::to_string(got.payload_bytes) + ")");
    }
    // Retrieval's backtracking is not part of a tree's stored parameters, so
    // the agent sets its own on every tree it opens. The same goes for the
    // temporal candidates (session 19), which the agent does not use: they
    // were measured on the IHDR benchmark only, and the agent's figures and
    // tests stand without them (docs/agent.md). And for the primary region:
    // the agent keeps session 4's (1 level, 192 rows, margin 0.1), which its
    // 64-row leaves and its figures were measured with; IHDR's default
    // budget grew with its default leaves in session 21.
    // underlying(): a wrapping factory (the benchmarks' timing wrapper) must
    // not keep these settings from the tree (it did until session 21).
    if (auto* t = dynamic_cast<ihdr::IhdrRegressor*>(r.value()->underlying())) {
      t->set_backtrack(static_cast<uint32_t>(p.trees.backtrack));
      t->set_temporal(false);
      t->set_primary_region(kAgentRegionLevels, kAgentRegionBudget, kAgentRegionMargin);
    }
    return std::move(r).value();
  };
  SAIL_ASSIGN_OR_RETURN(auto r1, make("l1.r", cl.dim(), p.trees.l1));
  std::unique_ptr<Regressor> p1;
  if (!config.ablate.ptree) {
    SAIL_ASSIGN_OR_RETURN(p1, make("l1.p", cl.dim(), p.trees.l1));
  }
  auto l1 = std::make_unique<Lbe>("l1", layout, p, p.puq1, std::move(r1), std::move(p1));
  std::unique_ptr<Lbe> l2;
  if (!config.ablate.level2) {
    SAIL_ASSIGN_OR_RETURN(auto p2, make("l2.p", s1, p.trees.l2));
    l2 = std::make_unique<Lbe>("l2", layout, p, p.puq2, nullptr, std::move(p2));
  }
  return std::unique_ptr<TwoLevelCore>(new TwoLevelCore(config, std::move(l1), std::move(l2)));
}

TwoLevelCore::TwoLevelCore(const CoreConfig& config, std::unique_ptr<Lbe> l1, std::unique_ptr<Lbe> l2)
    : k_(config.effectors),
      ablate_(config.ablate),
      params_(config.params),
      l1_(std::move(l1)),
      l2_(std::move(l2)),
      attention_(config.params.attention),
      window_(audio::ContextLayout{config.effectors}) {
  x1_.resize(static_cast<size_t>(window_.layout().dim()));
  compact1_.resize(static_cast<size_t>(SensationDim(k_, params_)));
  onehot_.resize(static_cast<size_t>(k_));
  proposal_.resize(static_cast<size_t>(k_));
  frame_effectors_.resize(static_cast<size_t>(k_));
  if (params_.value.evidence_decay > 0) evidence_.assign(static_cast<size_t>(k_) + 1, 0.0);
}

void TwoLevelCore::Compact(std::span<const float> ctx, std::vector<float>* out) const {
  const int fd = window_.layout().frame_dim();
  const int blocks = params_.primed.sensation_blocks;
  const int per = audio::ContextLayout::kFrames / blocks;
  out->assign(static_cast<size_t>(blocks * fd), 0.0f);
  for (int b = 0; b < blocks; ++b) {
    for (int j = 0; j < fd; ++j) {
      double s = 0;
      for (int f = b * per; f < (b + 1) * per; ++f) s += ctx[static_cast<size_t>(f * fd + j)];
      (*out)[static_cast<size_t>(b * fd + j)] = static_cast<float>(s / per);
    }
  }
}

namespace {
// The action a frame's effector sensors show: 1 + argmax, 0 if all are zero.
int FrameAction(std::span<const float> frame, const audio::ContextLayout& cl) {
  int best = 0;
  float best_v = 0.0f;
  for (int a = 0; a < cl.effectors; ++a) {
    const float v = frame[static_cast<size_t>(cl.effector_offset() + a)];
    if (v > best_v) {
      best_v = v;
      best = a + 1;
    }
  }
  return best;
}
}  // namespace

void TwoLevelCore::MaskOlderActionRuns(std::span<const float> ctx) {
  // The run is found in the raw window (x1_ may already have the action
  // channel zeroed): newest first, skip the idle frames after the run, then
  // the frames of the run's action. Everything older loses its action channel.
  const audio::ContextLayout& cl = window_.layout();
  const int fd = cl.frame_dim();
  int f = audio::ContextLayout::kFrames - 1;
  auto frame = [&](int i) { return ctx.subspan(static_cast<size_t>(i * fd), static_cast<size_t>(fd)); };
  while (f >= 0 && FrameAction(frame(f), cl) == 0) --f;
  if (f < 0) return;  // no action in the window: nothing to hide
  const int run = FrameAction(frame(f), cl);
  while (f >= 0 && FrameAction(frame(f), cl) == run) --f;
  // Only a window that also holds an older run of another action is changed:
  // a context with runs of one action only (basic training's) stays as it was.
  bool older_run = false;
  for (int g = f; g >= 0 && !older_run; --g) {
    const int a = FrameAction(frame(g), cl);
    older_run = a != 0 && a != run;
  }
  if (!older_run) return;
  const bool attention_too = params_.context.attention_in_action != 0;
  for (; f >= 0; --f) {
    for (int a = 0; a < cl.effectors; ++a) x1_[static_cast<size_t>(f * fd + cl.effector_offset() + a)] = 0.0f;
    if (attention_too) x1_[static_cast<size_t>(f * fd + cl.attention_offset())] = 0.0f;
  }
}

Status TwoLevelCore::PrepareTick() {
  if (frozen_) return Status::Ok();
  SAIL_RETURN_IF_ERROR(l1_->PrepareLearn());
  if (l2_ != nullptr) SAIL_RETURN_IF_ERROR(l2_->PrepareLearn());
  return Status::Ok();
}

Status TwoLevelCore::Tick(const CoreInput& in, CoreTelemetry* out) {
  // Validate everything before touching any state.
  if (in.audio.size() != static_cast<size_t>(audio::ContextLayout::kMfcc)) {
    return Status::InvalidArgument("audio frame must have 13 features, got " + std::to_string(in.audio.size()));
  }
  if (!AllFinite(in.audio)) return Status::InvalidArgument("audio frame is not finite");
  if (!in.audio_window.empty()) {
    if (in.audio_window.size() != static_cast<size_t>(audio::ContextLayout::kFrames * audio::ContextLayout::kMfcc)) {
      return Status::InvalidArgument("audio window must have 30 x 13 features, got " +
                                     std::to_string(in.audio_window.size()));
    }
    if (!AllFinite(in.audio_window)) return Status::InvalidArgument("audio window is not finite");
  }
  if (!in.effectors.empty()) {
    if (in.effectors.size() != static_cast<size_t>(k_)) {
      return Status::InvalidArgument("effector sensors must have K = " + std::to_string(k_) + " values");
    }
    for (float f : in.effectors) {
      if (!(f >= 0.0f && f <= 1.0f)) return Status::InvalidArgument("effector sensors must be in [0, 1]");
    }
  }
  if (in.imposed_action < 0 || in.imposed_action > k_) {
    return Status::InvalidArgument("imposed action must be in [0, " + std::to_string(k_) + "]");
  }
  if (in.reward < -1 || in.reward > 1) return Status::InvalidArgument("reward must be -1, 0 or +1");
  // Storage next: a tree that cannot grow refuses the tick before it changes.
  SAIL_RETURN_IF_ERROR(PrepareTick());

  const ContextParams& cp = params_.context;
  // 1. What the arm executed last tick.
  if (in.effectors.empty()) {
    OneHot(last_executed_, &frame_effectors_);
  } else {
    std::copy(in.effectors.begin(), in.effectors.end(), frame_effectors_.begin());
  }
  for (float& f : frame_effectors_) f = static_cast<float>(f * cp.action_gain);
  audio::MfccFrame mf{};
  for (size_t i = 0; i < mf.size(); ++i) mf[i] = static_cast<float>(in.audio[i] * cp.audio_gain);
  const auto winner = attention_.Update(Norm(mf), Norm(frame_effectors_));

  // 2. The last context, the losing channel replaced by zeros.
  window_.Push(mf, static_cast<float>(in.reward * cp.reward_gain), frame_effectors_,
               static_cast<float>(last_attention_ * cp.attention_gain));
  if (!in.audio_window.empty()) {
    for (int f = 0; f < audio::ContextLayout::kFrames; ++f) {
      audio::MfccFrame wf{};
      for (size_t i = 0; i < wf.size(); ++i) {
        wf[i] = static_cast<float>(in.audio_window[static_cast<size_t>(f) * wf.size() + i] * cp.audio_gain);
      }
      window_.SetMfcc(f, wf);
    }
  }
  const std::span<const float> ctx = window_.vector();
  std::copy(ctx.begin(), ctx.end(), x1_.begin());
  const int attended = ablate_.attention ? 0 : static_cast<int>(winner);
  // Below the salience floor nothing changed lately in either channel: hiding
  // one of them would only hide the action that just ended (docs/agent.md
  // "Session 10").
  if (!ablate_.attention && attention_.salient()) {
    audio::ZeroChannel(window_.layout(), x1_,
                       winner == IntermodalAttention::kAction ? audio::Channel::kAudition
                                                              : audio::Channel::kAction);
    if (winner != IntermodalAttention::kAction && params_.context.attention_in_action != 0) {
      const audio::ContextLayout& cl = window_.layout();
      for (int f = 0; f < audio::ContextLayout::kFrames; ++f) {
        x1_[static_cast<size_t>(f * cl.frame_dim() + cl.attention_offset())] = 0.0f;
      }
    }
  }
  if (cp.action_history != 0) MaskOlderActionRuns(ctx);

  // 3. Level 1.
  l1_->Recall(x1_, &rec1_);
  Compact(x1_, &compact1_);

  if (!evidence_.empty()) {
    // A quiet word's contexts can all lie a little too far from training for
    // c > θ on any one tick, yet agree on the action tick after tick
    // (docs/agent.md "Session 16"). Only from rest: while an action runs, the
    // next one's weak recall is the chain's business, and summing it would
    // cut the running action short.
    if (last_executed_ != 0) {
      std::fill(evidence_.begin(), evidence_.end(), 0.0);
    } else {
      for (double& e : evidence_) e *= params_.value.evidence_decay;
      if (rec1_.candidate != 0) {
        double& e = evidence_[static_cast<size_t>(rec1_.candidate)];
        // c < 0 (a punished entry, possible with value.rival_margin = 0) is
        // evidence against, which the rival rule and level 2 already weigh.
        e += std::max(0.0, rec1_.confidence);
        if (rec1_.action == 0 && e > params_.value.evidence_theta) rec1_.action = rec1_.candidate;
      }
    }
  }

  // 4. Level 2 on level 1's primed sensation.
  bool passed = rec1_.action != 0;
  double v2 = 0;
  std::vector<float>& l2_in = l2_in_;
  if (l2_ != nullptr) {
    l2_in = rec1_.primed_sensation.empty() ? compact1_ : rec1_.primed_sensation;
    l2_->Recall(l2_in, &rec2_);
    OneHot(rec1_.action, &proposal_);
    v2 = l2_->PValueNearest(rec2_, proposal_);
    if (rec1_.action != 0) passed = v2 > params_.value.gate;
    // Level 2's veto counts against the evidence too: else a gated onset guess
    // would still be summed into the next ticks' proposals.
    if (rec1_.action != 0 && !passed && !evidence_.empty()) evidence_[static_cast<size_t>(rec1_.action)] = 0;
  }

  // 5. The executed action.
  int own = passed ? rec1_.action : 0;
  if (params_.value.max_run_ticks > 0) {
    // A run longer than any the teacher showed meets contexts never learned,
    // whose nearest prototype keeps saying "continue"; a stopped action stays
    // stopped until its proposal lapses, so it cannot simply resume.
    if (own != blocked_action_) blocked_action_ = 0;
    if (own != 0 && own == last_executed_ && run_ticks_ >= params_.value.max_run_ticks) blocked_action_ = own;
    if (own == blocked_action_) own = 0;
  }
  if (params_.value.min_run_ticks > 0) {
    // A proposal that lapses for a tick or two within an action (the word
    // still sounding takes attention from the arm) would break the run into
    // pieces whose contexts training never had (docs/agent.md "Session 15").
    if (in.reward < 0 && last_executed_ != 0) run_punished_ = true;
    // Never past value.max_run_ticks: that rule's cap holds for a carried run too.
    const int cap = params_.value.max_run_ticks > 0
                        ? std::min(params_.value.min_run_ticks, params_.value.max_run_ticks)
                        : params_.value.min_run_ticks;
    if (rec1_.action == 0 && last_executed_ != 0 && !run_punished_ && run_ticks_ < cap) own = last_executed_;
  }
  if (params_.value.confirm_ticks > 0) {
    // One tick's proposal at a word onset is often a guess the next tick
    // withdraws (docs/agent.md "Session 12").
    if (own != 0 && own != last_executed_) {
      // Saturates at confirm_ticks + 1: a proposal other than an imposed action
      // can last indefinitely, and a larger count would mean nothing more.
      pending_run_ = own == pending_action_ ? std::min(pending_run_ + 1, params_.value.confirm_ticks + 1) : 1;
      pending_action_ = own;
      if (pending_run_ <= params_.value.confirm_ticks) own = 0;
    } else {
      pending_action_ = 0;
      pending_run_ = 0;
    }
  }
  const int executed = in.imposed_action > 0 ? in.imposed_action : own;
  run_ticks_ = executed == 0 ? 0 : (executed == last_executed_ ? std::min(run_ticks_ + 1, kRunTicksCap) : 1);
  if (executed != last_executed_) run_punished_ = false;
  const bool action_start = executed != 0 && executed != last_executed_;

  // 6. Learning.
  if (!frozen_) {
    OneHot(executed, &onehot_);
    LbeLearnInput li;
    li.x = x1_;
    li.sensation = compact1_;
    li.executed = onehot_;
    li.imposed = in.imposed_action > 0;
    li.action_start = action_start;
    if (l2_ != nullptr) {
      li.internal = true;
      li.internal_value = l2_->PValueNearest(rec2_, onehot_);
    } else {
      li.reward = static_cast<float>(in.reward);
    }
    SAIL_RETURN_IF_ERROR(l1_->Learn(li));
    if (l2_ != nullptr) {
      LbeLearnInput l2i;
      l2i.x = l2_in;
      l2i.sensation = l2_in;
      l2i.executed = onehot_;
      l2i.imposed = li.imposed;
      l2i.action_start = action_start;
      l2i.support = l1_->last_support();
      l2i.reward = static_cast<float>(in.reward);
      SAIL_RETURN_IF_ERROR(l2_->Learn(l2i));
    }
  }

  if (out != nullptr) {
    *out = CoreTelemetry{};
    out->executed_action = executed;
    out->proposed_action = rec1_.action;
    out->candidate_action = rec1_.candidate;
    out->r_action = rec1_.r.action;
    out->r_confidence = rec1_.r.confidence;
    out->p_action = rec1_.p.action;
    out->p_confidence = rec1_.p.confidence;
    out->winner_tree = rec1_.winner;
    out->r_value = rec1_.r.value;
    out->p_value = rec1_.p.value;
    out->r_strength = rec1_.r.strength;
    out->p_strength = rec1_.p.strength;
    out->l2_value = v2;
    out->gated = rec1_.action != 0 && !passed;
    out->attention = attended;
    out->eligibility_audio = attention_.eligibility_audio();
    out->eligibility_action = attention_.eligibility_action();
    out->l1_prototype = rec1_.p.found ? rec1_.p.prototype : rec1_.r.prototype;
  }
  last_executed_ = executed;
  last_attention_ = attended;
  ++tick_;
  return Status::Ok();
}

void TwoLevelCore::SetFrozen(bool frozen) {
  if (frozen_ && !frozen) {
    l1_->ResetChains();
    if (l2_) l2_->ResetChains();
  }
  frozen_ = frozen;
}

uint64_t TwoLevelCore::LearnedHash() const {
  Hasher h;
  h.UpdateString("sail.agent.learned.v2");
  h.UpdateI64(k_);
  h.UpdateU64((ablate_.ptree ? 1u : 0u) | (ablate_.attention ? 2u : 0u) | (ablate_.level2 ? 4u : 0u) |
              (ablate_.ihdr ? 8u : 0u));
  HashParams(params_, h);
  l1_->HashState(h);
  h.UpdateU64(l2_ ? 1 : 0);
  if (l2_) l2_->HashState(h);
  return h.Digest();
}

void TwoLevelCore::SaveState(StateWriter& w) const {
  attention_.SaveState(w);
  window_.SaveState(w);
  w.PutI64(last_executed_);
  w.PutI64(last_attention_);
  w.PutBool(frozen_);
  w.PutU64(tick_);
  w.PutI64(pending_action_);
  w.PutI64(pending_run_);
  w.PutI64(run_ticks_);
  w.PutI64(blocked_action_);
  // Only with value.min_run_ticks, so that other agents' blobs are the v4
  // body of before (docs/storage.md §9a).
  if (params_.value.min_run_ticks != 0) w.PutBool(run_punished_);
  for (double e : evidence_) w.PutF64(e);  // only with value.evidence_decay
  l1_->SaveState(w);
  w.PutBool(l2_ != nullptr);
  if (l2_) l2_->SaveState(w);
}

bool TwoLevelCore::LoadState(StateReader& r) {
  if (!attention_.LoadState(r) || !window_.LoadState(r)) return false;
  int64_t last_executed = 0, last_attention = 0;
  bool frozen = false, has_l2 = false;
  uint64_t tick = 0;
  int64_t pending_action = 0, pending_run = 0, run_ticks = 0, blocked_action = 0;
  if (!r.GetI64(&last_executed) || !r.GetI64(&last_attention) || !r.GetBool(&frozen) || !r.GetU64(&tick)) {
    return false;
  }
  if (!r.GetI64(&pending_action) || !r.GetI64(&pending_run) || !r.GetI64(&run_ticks) || !r.GetI64(&blocked_action)) {
    return false;
  }
  if (last_executed < 0 || last_executed > k_ || last_attention < 0 || last_attention > 1) return r.Fail();
  if (pending_action < 0 || pending_action > k_ || pending_run < 0 || pending_run > kMaxConfirmTicks + 1) {
    return r.Fail();
  }
  if (run_ticks < 0 || run_ticks > kRunTicksCap || blocked_action < 0 || blocked_action > k_) return r.Fail();
  bool run_punished = false;
  if (params_.value.min_run_ticks != 0 && !r.GetBool(&run_punished)) return false;
  std::vector<double> evidence(evidence_.size());
  for (double& e : evidence) {
    if (!r.GetF64(&e)) return false;
    if (!(e >= 0 && std::isfinite(e))) return r.Fail();
  }
  if (!l1_->LoadState(r) || !r.GetBool(&has_l2)) return false;
  if (has_l2 != (l2_ != nullptr)) return r.Fail();
  if (l2_ && !l2_->LoadState(r)) return false;
  last_executed_ = static_cast<int>(last_executed);
  last_attention_ = static_cast<int>(last_attention);
  pending_action_ = static_cast<int>(pending_action);
  pending_run_ = static_cast<int>(pending_run);
  run_ticks_ = static_cast<int>(run_ticks);
  blocked_action_ = static_cast<int>(blocked_action);
  run_punished_ = run_punished;
  evidence_ = std::move(evidence);
  frozen_ = frozen;
  tick_ = tick;
  return true;
}

void TwoLevelCore::HashState(Hasher& h) const {
  h.UpdateU64(LearnedHash());
  attention_.HashState(h);
  window_.HashState(h);
  h.UpdateI64(last_executed_);
  h.UpdateI64(last_attention_);
  h.UpdateU64(frozen_ ? 1 : 0);
  h.UpdateU64(tick_);
  // Hashed only with the rule on, so that the default agent's hashes are what
  // they were before the rules existed.
  if (params_.value.confirm_ticks != 0) {
    h.UpdateI64(pending_action_);
    h.UpdateI64(pending_run_);
  }
  if (params_.value.max_run_ticks != 0 || params_.value.min_run_ticks != 0) h.UpdateI64(run_ticks_);
  if (params_.value.max_run_ticks != 0) h.UpdateI64(blocked_action_);
  if (params_.value.min_run_ticks != 0) h.UpdateU64(run_punished_ ? 1 : 0);
  for (double e : evidence_) h.UpdateF64(e);
}

std::vector<std::pair<std::string, Regressor*>> TwoLevelCore::Trees() {
  std::vector<std::pair<std::string, Regressor*>> t;
  if (l1_->rtree()) t.emplace_back("l1.r", l1_->rtree());
  if (l1_->ptree()) t.emplace_back("l1.p", l1_->ptree());
  if (l2_ && l2_->ptree()) t.emplace_back("l2.p", l2_->ptree());
  return t;
}

Status TwoLevelCore::Flush() {
  for (auto& [name, tree] : Trees()) {
    Status s = tree->Flush();
    if (!s.ok()) return s.WithContext(name);
  }
  return Status::Ok();
}

}  // namespace sail::engine
