// Lbe: the level-building element of the paper's Fig. 10 (one sensorimotor
// level): an R-tree and a P-tree over the level's input, each prototype
// carrying its list of primed contexts (engine/agent/primed.h), the P-tree's
// PUQ (engine/agent/puq.h) and the value system's confidence index (15).
//
// One tick of a level is Recall() (retrieve both trees, score every primed
// context, propose an action) followed, unless frozen, by Learn() (steps 5 and
// 7 of §III-E: store the executed action, run the PUQ). Timing: the entry
// learned at tick t receives its primed *sensation* at tick t + 1 (the compact
// form of the next input), a deferred write, since the next context is what
// "primed" means.
//
// Thread-safety: none; owned by the agent core. Deterministic.
#ifndef SAIL_ENGINE_AGENT_LBE_H_
#define SAIL_ENGINE_AGENT_LBE_H_

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "engine/agent/params.h"
#include "engine/agent/primed.h"
#include "engine/agent/puq.h"
#include "engine/regressor.h"
#include "util/hash.h"
#include "util/state_codec.h"
#include "util/status.h"

namespace sail::engine {

// One tree's best primed context for the input.
struct TreeRecall {
  bool found = false;          // the tree has a prototype with a non-empty list
  uint32_t prototype = kNoPrototype;
  double distance = 0;         // d of eq. (15)
  int slot = -1;               // entry with the highest confidence
  double confidence = 0;       // c = v / (d + ε)
  float value = 0;
  int action = 0;              // argmax of a_p (1..K) if it reaches action_min, else 0
  float strength = 0;          // that largest component of a_p
};

struct LbeRecall {
  TreeRecall r, p;
  int winner = -1;             // 0 = R-tree, 1 = P-tree, −1 = no entry anywhere
  double confidence = 0;       // the winner's c
  int action = 0;              // proposed action: winner's action if c > θ, else 0 (the core's
                               // value.evidence_decay rule may set it from candidate)
  int candidate = 0;           // the winner's action after the share and rival rules, before θ
  std::vector<float> primed_sensation;  // the winner's x_p (S floats); empty if none
};

struct LbeLearnInput {
  std::span<const float> x;          // the input recalled this tick
  std::span<const float> sensation;  // its compact form (S floats)
  std::span<const float> executed;   // K floats: the action executed this tick (0 = none)
  bool imposed = false;              // the teacher imposed it (value born/reset to 1)
  bool action_start = false;         // an action began this tick
  float reward = 0;                  // external reward to credit to this level (0 = none)
  bool internal = false;             // apply the internal reward below
  float internal_value = 0;          // v(p2) from level 2 (two-level agent)
  // Level 2 has no R-tree: with value.r_support its PUQ items carry this (level
  // 1's R-tree support of the same tick) instead.
  float support = 0;
};

class Lbe {
 public:
  // rtree may be null (level 2, or the ptree ablation keeps only R; ptree null
  // means no P-tree/PUQ). REQUIRES: each tree's shape is
  // {x_dim, K + S, layout.payload_bytes()}.
  Lbe(std::string name, const PrimedLayout& layout, const AgentParams& params,
      const PuqParams& puq, std::unique_ptr<Regressor> rtree, std::unique_ptr<Regressor> ptree);

  // Retrieves both trees and scores their primed contexts. Does not learn.
  void Recall(std::span<const float> x, LbeRecall* out);

  // The value of the entry of the P-tree prototype found by the last Recall()
  // whose primed action is nearest to `action`; 0 when there is none.
  // REQUIRES: no Learn() since that Recall().
  float PValueNearest(const LbeRecall& rec, std::span<const float> action);

  // Makes room in both trees for this tick's Learn (Regressor::PrepareLearn).
  // Failure (kNoSpace/kIOError): nothing changes.
  Status PrepareLearn();
  // Learns the tick (see LbeLearnInput). Fails only if a tree cannot grow,
  // which after a successful PrepareLearn() does not happen (but for the
  // residual case of engine/regressor.h); a failure then leaves the tick
  // partly applied to the other tree.
  Status Learn(const LbeLearnInput& in);

  // Forgets the PUQ and the pending deferred writes (after a frozen spell the
  // queue's time chain is broken).
  // The R-tree support pushed with the newest PUQ item (0 before any Learn);
  // read by the core within the same tick (level 2 learns after level 1), so
  // it is not part of the saved state.
  float last_support() const noexcept { return last_support_; }
  void ResetChains();

  const std::string& name() const noexcept { return name_; }
  Regressor* rtree() noexcept { return rtree_.get(); }
  Regressor* ptree() noexcept { return ptree_.get(); }
  const Puq& puq() const noexcept { return puq_; }
  void HashState(Hasher& h) const;
  // Everything of this LBE that is not in its trees (the PUQ, the deferred
  // writes, the action-start reference) as bytes, and back. LoadState
  // returns false on short/damaged bytes (the LBE may then be partly loaded;
  // Agent::LoadState restores the whole agent in that case).
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

 private:
  struct Ref {
    uint32_t prototype = kNoPrototype;
    int32_t slot = -1;
    uint32_t stamp = 0;
  };
  // The entry a Ref points to, if it still holds the same occupant.
  bool Resolve(Regressor* tree, const Ref& ref, PrimedEntry* out);
  void RecallTree(Regressor* tree, std::span<const float> x, TreeRecall* out,
                  std::vector<float>* sensation,
                  std::vector<double>* rival);
  // Learns x in `tree`, returns the entry serving the executed action.
  StatusOr<Ref> LearnTree(Regressor* tree, bool is_p, const LbeLearnInput& in);
  void Sweep();
  // puq.lookahead = 1: updates the oldest item of a full queue (params.h).
  void SweepLookahead();

  std::string name_;
  PrimedLayout layout_;
  AgentParams params_;
  PuqParams puq_params_;
  std::unique_ptr<Regressor> rtree_, ptree_;
  float last_support_ = 0;
  // This tick's recall per tree (value.inherit), and a scratch copy of a payload.
  TreeRecall last_r_, last_p_;
  std::vector<std::byte> inherit_;
  Puq puq_;
  Ref pending_r_, pending_p_;     // deferred primed-sensation writes
  Ref r_action_start_;            // R-tree entry where the latest action began
  std::vector<float> y_;          // scratch: K + S
  std::vector<float> sens_r_, sens_p_;  // scratch: recall sensations
  // scratch: best c per proposed action (value.rival_margin), then one slot for
  // the best blurred entry (value.blur_rival)
  std::vector<double> rival_r_, rival_p_;
};

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_LBE_H_
