// TwoLevelCore: the learning core of the agent, without audio. Its tick takes
// an already assembled sensory frame (13 auditory features, the reward sensor,
// K effector sensors) plus the teacher's imposed action and the reward, runs
// intermodal attention, the level-1 LBE (R-tree, P-tree + PUQ) on the last
// context and the level-2 LBE (P-tree + PUQ) on level 1's primed sensation
// (§IV-A), and returns the executed action. Tests drive it with synthetic
// sensory streams; sail::engine::Agent wraps it with the audio front end.
//
// Per tick (docs/agent.md "Tick"):
//   1. attention: eligibilities from the newest frame, winner-take-all;
//   2. the frame (with last tick's attention choice) enters the 30-frame
//      context window; the losing channel is zeroed -> x1(t);
//   3. level 1 recalls x1: best primed context p1 over both trees, proposal;
//   4. level 2 recalls p1's primed sensation: p2 = entry nearest the proposal;
//      the proposal passes iff v(p2) > gate (two-level only);
//   5. executed = imposed action, else the (gated) proposal;
//   6. unless frozen: both levels learn (Lbe::Learn); level 1 receives v(p2)
//      as internal reward, the external reward is credited to level 2 (or to
//      level 1 in the single-level agent) at the start of the latest action.
//
// Thread-safety: none. Deterministic: no clocks, no RNG, fixed iteration order.
#ifndef SAIL_ENGINE_AGENT_CORE_H_
#define SAIL_ENGINE_AGENT_CORE_H_

#include <array>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "audio/context.h"
#include "engine/agent/agent.h"
#include "engine/agent/attention.h"
#include "engine/agent/lbe.h"
#include "engine/agent/params.h"
#include "engine/regressor.h"
#include "util/status.h"

namespace sail::engine {

// What a tree is for, so a factory can place and size it.
struct TreeSpec {
  std::string name;           // "l1.r", "l1.p", "l2.p"
  RegressorShape shape;
  ihdr::IhdrParams params;
  bool brute_force = false;   // Ablations::ihdr
};
using RegressorFactory = std::function<StatusOr<std::unique_ptr<Regressor>>(const TreeSpec&)>;

struct CoreConfig {
  int effectors = 4;          // K in [1, 16]
  Ablations ablate;
  AgentParams params = DefaultAgentParams();
};

// One tick's sensory input. audio: 13 features (already scaled), finite.
// effectors: K values in [0, 1] (what the arm executed last tick), or empty =
// the core's own last executed action.
struct CoreInput {
  std::span<const float> audio;
  // Optional: the 13 features of all kFrames frames of the window, oldest
  // first, scaled as `audio` is (the agent's context.regate_depth). When
  // given, it replaces the audio components of the whole window after this
  // tick's frame is pushed; attention still hears `audio`. Empty: the
  // window's audio is left as it is (this tick's frame as pushed, older
  // frames as last set). Tick returns kInvalidArgument, state unchanged,
  // unless it is empty or kFrames * 13 finite values.
  std::span<const float> audio_window;
  std::span<const float> effectors;
  int imposed_action = 0;  // 0 or 1..K
  int reward = 0;          // −1, 0, +1
};

struct CoreTelemetry {
  int executed_action = 0;
  int proposed_action = 0;     // level 1's proposal before gating
  int candidate_action = 0;    // the winner's action before θ and value.evidence_decay's rule
  int r_action = 0;
  double r_confidence = 0;
  int p_action = 0;
  double p_confidence = 0;
  float r_value = 0, p_value = 0;        // the two winners' primed values
  float r_strength = 0, p_strength = 0;  // and their largest action components
  int winner_tree = -1;        // 0 = R, 1 = P, −1 none
  double l2_value = 0;
  bool gated = false;
  int attention = 0;           // 0 = audition, 1 = action sensation
  double eligibility_audio = 0;
  double eligibility_action = 0;
  uint32_t l1_prototype = kNoPrototype;  // P-tree prototype (R if no P-tree) recalled
};

class TwoLevelCore {
 public:
  static StatusOr<std::unique_ptr<TwoLevelCore>> Create(const CoreConfig& config,
                                                        const RegressorFactory& factory);

  // Runs one tick. kInvalidArgument (state unchanged) for malformed input;
  // kNoSpace/kIOError (state unchanged: PrepareTick() fails first) if a tree
  // cannot grow.
  Status Tick(const CoreInput& in, CoreTelemetry* out);
  // Makes room in every tree for one tick's learning (nothing when frozen),
  // so that a caller with state of its own (the agent's front end) can find
  // out that storage cannot grow before it changes anything. Tick() calls it
  // too. Failure (kNoSpace/kIOError): nothing changes.
  Status PrepareTick();

  // Freeze: recall and behaviour go on, no tree, payload or PUQ changes.
  // Unfreezing forgets the PUQs (their time chains were broken).
  void SetFrozen(bool frozen);
  bool frozen() const noexcept { return frozen_; }
  int effectors() const noexcept { return k_; }
  uint64_t tick() const noexcept { return tick_; }

  // Hash of the learned state: parameters, the three trees (prototypes and
  // payloads), the PUQs and deferred writes. Constant while frozen.
  uint64_t LearnedHash() const;
  // Feeds everything (learned + behavioural: attention, context window, last
  // action, tick; the action-timing fields when their rules are on) into h.
  void HashState(Hasher& h) const;
  // Everything not in the trees' files (attention, context window, PUQs,
  // deferred writes, last action/attention, frozen, tick, the action awaiting
  // confirmation, the run length and the stopped action) as bytes, and back.
  // LoadState returns false on short/damaged bytes, possibly partly loaded.
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

  std::vector<std::pair<std::string, Regressor*>> Trees();
  const audio::ContextLayout& layout() const noexcept { return window_.layout(); }
  const AgentParams& params() const noexcept { return params_; }
  Lbe& l1() noexcept { return *l1_; }
  Lbe* l2() noexcept { return l2_.get(); }
  Status Flush();

  // The last context x1 of the latest tick (attention applied).
  std::span<const float> last_context() const noexcept { return x1_; }

 private:
  TwoLevelCore(const CoreConfig& config, std::unique_ptr<Lbe> l1, std::unique_ptr<Lbe> l2);
  // Block means of a context over params.primed.sensation_blocks blocks.
  void Compact(std::span<const float> ctx, std::vector<float>* out) const;
  // context.action_history = 1: zeroes, in x1_, the action channel of every
  // frame older than the most recent action run of the raw window ctx.
  void MaskOlderActionRuns(std::span<const float> ctx);

  int k_;
  Ablations ablate_;
  AgentParams params_;
  std::unique_ptr<Lbe> l1_, l2_;
  IntermodalAttention attention_;
  audio::ContextWindow window_;
  bool frozen_ = false;
  uint64_t tick_ = 0;
  int last_executed_ = 0;
  int last_attention_ = 0;
  // value.confirm_ticks: the action level 1 has proposed (and level 2 passed)
  // without being executed yet, and in how many consecutive ticks.
  int pending_action_ = 0;
  int pending_run_ = 0;
  // value.max_run_ticks: ticks the last executed action has run so far
  // (saturating at kRunTicksCap, so that an endless run cannot overflow), and
  // the action stopped for its length until level 1 stops proposing it.
  int run_ticks_ = 0;
  int blocked_action_ = 0;
  // value.min_run_ticks: a punishment came during the current run, which then
  // ends as soon as it is no longer proposed.
  bool run_punished_ = false;
  // value.evidence_decay: the leaky sum of confidence per action (index 0
  // unused); empty when the rule is off.
  std::vector<double> evidence_;
  // Scratch.
  std::vector<float> x1_, compact1_, onehot_, proposal_, frame_effectors_, l2_in_;
  LbeRecall rec1_, rec2_;
};

// The factory Agent::Open uses: IHDR (or brute force for Ablations::ihdr)
// through OpenRegressor, each tree in memory_dir/<name> (empty = anonymous).
RegressorFactory MakeTreeFactory(const std::string& memory_dir);

// The dimension of level 1's compact primed sensation for K effectors.
int SensationDim(int effectors, const AgentParams& p);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_CORE_H_
