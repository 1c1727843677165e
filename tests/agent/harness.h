// Synthetic sensory streams for the agent's tests (no audio): patterns are
// distinct 13-d feature trajectories over ~25 ticks plus Gaussian noise,
// silence is low-noise zeros, actions are imposed for N ticks, gaps ~190
// ticks (3.5 s). Everything is seeded: a stream is the same on every run.
#ifndef SAIL_TESTS_AGENT_HARNESS_H_
#define SAIL_TESTS_AGENT_HARNESS_H_

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <memory>
#include <random>
#include <vector>

#include "engine/agent/core.h"

namespace sail::engine::testing {

inline constexpr int kPatternTicks = 25;
inline constexpr int kActionTicks = 20;
inline constexpr int kGapTicks = 190;

// A pattern: 13 sinusoids with pattern-specific frequency, phase and offset.
struct Pattern {
  std::array<double, 13> freq{}, phase{}, offset{};
  int ticks = kPatternTicks;
  static Pattern Make(uint64_t id) {
    std::mt19937_64 g(0x9e3779b97f4a7c15ull * (id + 1));
    std::uniform_real_distribution<double> u(0.0, 1.0);
    Pattern p;
    for (int i = 0; i < 13; ++i) {
      p.freq[i] = 0.05 + 0.25 * u(g);
      p.phase[i] = 6.283185307179586 * u(g);
      p.offset[i] = 1.2 * (u(g) - 0.5);
    }
    return p;
  }
  std::array<float, 13> Frame(int t, double noise, std::mt19937_64& g) const {
    std::normal_distribution<double> n(0.0, 1.0);
    std::array<float, 13> f{};
    for (int i = 0; i < 13; ++i) {
      f[i] = static_cast<float>(offset[i] + std::sin(freq[i] * t * 6.283185307179586 + phase[i]) + noise * n(g));
    }
    return f;
  }
};

// The synthetic streams' units differ from speech's: a fresh noisy variant of
// a pattern lies d ~ 3.6 context units from what was learned (speech: ~1.5),
// and a near-silent context is not a trap here. The value system of these
// tests is the paper's literal form, c = v / (d + ε) with ε "a small number"
// (docs/agent.md "Speech" says why the speech defaults differ).
inline AgentParams SyntheticStreamParams() {
  AgentParams p = DefaultAgentParams();
  p.value.epsilon = 1e-3;
  p.value.theta = 0.05;
  return p;
}

struct Options {
  int effectors = 3;
  Ablations ablate;
  AgentParams params = SyntheticStreamParams();
  double pattern_noise = 0.15;
  double silence_noise = 0.02;
  uint64_t seed = 1;
};

class Harness {
 public:
  explicit Harness(const Options& o) : o_(o), rng_(o.seed) {
    CoreConfig c;
    c.effectors = o.effectors;
    c.ablate = o.ablate;
    // Exploration knob: SAIL_AGENT_REGRESSOR=ihdr|nn overrides the test's choice.
    if (const char* k = std::getenv("SAIL_AGENT_REGRESSOR")) c.ablate.ihdr = std::string(k) == "nn";
    c.params = o.params;
    if (const char* k = std::getenv("SAIL_AGENT_INTERNAL")) c.params.value.internal_weight = std::atof(k);
    if (const char* k = std::getenv("SAIL_AGENT_THETA")) c.params.value.theta = std::atof(k);
    if (const char* k = std::getenv("SAIL_AGENT_IHDR_Q")) {
      c.params.trees.l1.q = c.params.trees.l2.q = static_cast<uint32_t>(std::atoi(k));
    }
    if (const char* k = std::getenv("SAIL_AGENT_EPS")) c.params.value.epsilon = std::atof(k);
    if (const char* k = std::getenv("SAIL_AGENT_BEAM")) c.params.trees.l1.beam = c.params.trees.l2.beam = static_cast<uint32_t>(std::atoi(k));
    if (const char* k = std::getenv("SAIL_AGENT_LEAF")) c.params.trees.l1.leaf_capacity = c.params.trees.l2.leaf_capacity = static_cast<uint32_t>(std::atoi(k));
    // SAIL_AGENT_PARAMS="value.theta=0.1,puq1.mu=3": any SetParam name (exploration only).
    if (const char* k = std::getenv("SAIL_AGENT_PARAMS")) {
      std::string all = k;
      for (size_t b = 0; b < all.size();) {
        size_t e = all.find(',', b);
        if (e == std::string::npos) e = all.size();
        const std::string kv = all.substr(b, e - b);
        const size_t eq = kv.find('=');
        if (eq != std::string::npos) (void)SetParam(&c.params, kv.substr(0, eq), kv.substr(eq + 1));
        b = e + 1;
      }
    }
    auto core = TwoLevelCore::Create(c, MakeTreeFactory(""));
    status_ = core.status();
    if (core.ok()) core_ = std::move(core).value();
  }
  bool ok() const { return core_ != nullptr; }
  const Status& status() const { return status_; }
  TwoLevelCore& core() { return *core_; }

  // One tick with the given audio frame.
  void Step(const std::array<float, 13>& audio, int imposed = 0, int reward = 0) {
    CoreInput in;
    in.audio = audio;
    in.imposed_action = imposed;
    in.reward = reward;
    CoreTelemetry t;
    Status s = core_->Tick(in, &t);
    if (!s.ok()) status_ = s;
    log_.push_back(t);
    double m = 0;
    for (float v : audio) m += static_cast<double>(v) * v;
    audio_magnitude_.push_back(static_cast<float>(std::sqrt(m)));
  }
  std::array<float, 13> SilenceFrame() {
    std::normal_distribution<double> n(0.0, 1.0);
    std::array<float, 13> f{};
    for (float& v : f) v = static_cast<float>(o_.silence_noise * n(rng_));
    return f;
  }
  void Silence(int ticks, int imposed = 0) {
    for (int i = 0; i < ticks; ++i) Step(SilenceFrame(), imposed);
  }
  void Play(const Pattern& p) {
    for (int t = 0; t < p.ticks; ++t) Step(p.Frame(t, o_.pattern_noise, rng_));
  }
  // Silence with the action imposed (the teacher holds the arm) so that the
  // action lasts `ticks` in all: if the agent already started it on its own,
  // the teacher only completes it (a petal has one length).
  void Impose(int action, int ticks = kActionTicks) {
    int running = 0;
    for (size_t i = log_.size(); i > 0 && log_[i - 1].executed_action == action; --i) ++running;
    Silence(std::max(0, ticks - running), action);
  }
  // Plays p; as soon as the agent starts `action` on its own (the hint worked)
  // the teacher holds the arm so that the action lasts `ticks` in all (the
  // rest of p, then silence, goes on meanwhile). Returns whether it started.
  bool PlayAndComplete(const Pattern& p, int action, int wait = 30, int ticks = kActionTicks) {
    int done = 0;
    bool started = false;
    for (int t = 0; t < p.ticks + wait; ++t) {
      if (!started && t >= p.ticks) {
        // Waiting for the response after the hint.
        Step(SilenceFrame());
      } else {
        const int imposed = started && done < ticks ? action : 0;
        Step(t < p.ticks ? p.Frame(t, o_.pattern_noise, rng_) : SilenceFrame(), imposed);
      }
      if (!started && log_.back().executed_action == action) started = true;
      if (started) {
        if (++done >= ticks && t >= p.ticks) break;
      }
    }
    return started;
  }
  // The agent's reward sensor for one silent tick.
  void Reward(int r) { Step(SilenceFrame(), 0, r); }

  const std::vector<CoreTelemetry>& log() const { return log_; }
  const std::vector<float>& audio_magnitude() const { return audio_magnitude_; }
  size_t now() const { return log_.size(); }
  // Ticks in [from, to) whose executed action equals `action` (0 = any action).
  int Count(size_t from, size_t to, int action) const {
    int c = 0;
    for (size_t i = from; i < to && i < log_.size(); ++i) {
      const int a = log_[i].executed_action;
      if (action == 0 ? a != 0 : a == action) ++c;
    }
    return c;
  }
  // First tick in [from, to) executing `action`, or −1.
  long First(size_t from, size_t to, int action) const {
    for (size_t i = from; i < to && i < log_.size(); ++i) {
      if (log_[i].executed_action == action) return static_cast<long>(i);
    }
    return -1;
  }

 private:
  Options o_;
  std::mt19937_64 rng_;
  std::unique_ptr<TwoLevelCore> core_;
  Status status_;
  std::vector<CoreTelemetry> log_;
  std::vector<float> audio_magnitude_;
};

// value.evidence_decay's rule recomputed from a harness's telemetry, tick by
// tick from its first: level 1's proposal is the winner's action before θ
// (candidate_action) when its confidence exceeds θ, or when, from rest (no
// action executed the tick before), the decayed sum of its confidence (≥ 0)
// on the ticks it was the candidate exceeds evidence_theta. `v` must be the
// parameters the core ran with (not those before a SAIL_AGENT_* override). The sums are cleared
// while an action runs, and an action's sum on a tick level 2 gates it.
// Returns the ticks whose proposal differs; `summed` counts the ticks that
// added to a sum and `gated_resets` the sums cleared by the gate.
struct EvidenceCheck {
  int mismatches = 0, summed = 0, gated_resets = 0, by_evidence = 0;
};
inline EvidenceCheck CheckEvidenceRule(const std::vector<CoreTelemetry>& log, const ValueParams& v) {
  EvidenceCheck r;
  int actions = 0;
  for (const CoreTelemetry& t : log) actions = std::max({actions, t.candidate_action, t.proposed_action});
  std::vector<double> e(static_cast<size_t>(actions) + 1, 0.0);
  int last = 0;
  for (const CoreTelemetry& t : log) {
    const double c = t.winner_tree == 0 ? t.r_confidence : t.winner_tree == 1 ? t.p_confidence : 0.0;
    int expect = c > v.theta ? t.candidate_action : 0;
    if (v.evidence_decay > 0) {
      if (last != 0) {
        std::fill(e.begin(), e.end(), 0.0);
      } else {
        for (double& x : e) x *= v.evidence_decay;
        if (t.candidate_action != 0) {
          double& x = e[static_cast<size_t>(t.candidate_action)];
          x += std::max(0.0, c);
          ++r.summed;
          if (expect == 0 && x > v.evidence_theta) {
            expect = t.candidate_action;
            ++r.by_evidence;
          }
        }
      }
    }
    r.mismatches += t.proposed_action != expect ? 1 : 0;
    if (t.gated && t.proposed_action != 0 && v.evidence_decay > 0) {
      e[static_cast<size_t>(t.proposed_action)] = 0;
      ++r.gated_resets;
    }
    last = t.executed_action;
  }
  return r;
}

}  // namespace sail::engine::testing

#endif  // SAIL_TESTS_AGENT_HARNESS_H_
