// sail::engine::AgentParams: every parameter of the developmental agent (the
// LBE of the paper's Fig. 10 and the two-level agent of §IV), with its default.
// The defaults, and the experiment that chose each one, are documented in
// docs/agent.md ("Parameters"). Units: "context units" are the Euclidean units
// of the last context vector (frames of [13 MFCC | reward | K effectors |
// attention], each block scaled by its gain below).
#ifndef SAIL_ENGINE_AGENT_PARAMS_H_
#define SAIL_ENGINE_AGENT_PARAMS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "engine/ihdr/params.h"
#include "util/hash.h"
#include "util/status.h"

namespace sail::engine {

// The prototype updating queue (PUQ) of a P-tree, eq. (13)/(14):
//   p(t) ← (1 − w)·p(t) + w·γ·p(t+1),  w = min(1, (1 + μ)/n),  n = min(updates, n_cap)
struct PuqParams {
  int length = 30;       // L: entries kept (the paper's Fig. 11 uses 30)
  double gamma = 0.98;   // γ: time discount
  double mu = 2.0;       // μ: amnesic parameter (larger = faster learning)
  // The update count n saturates here, so an entry keeps a learning rate of at
  // least (1 + μ)/n_cap (the amnesic mean's "plasticity floor"); without it an
  // entry updated thousands of times could never be re-taught or extinguished.
  uint32_t n_cap = 60;
  // 0: eq. (13)/(14) as above, every held entry updated on every tick (the
  // paper's kernel, Fig. 11). 1: "look-ahead" (docs/agent.md, session 4): each
  // entry is updated once per pass, when it is the oldest of a full queue:
  //   value  towards r_0 + γ·B_1,  B_j = max(v(j), r_j + γ·B_(j+1)),
  //          B_newest = v(newest): the best discounted value that followed
  //          it within the queue, so value crosses the whole queue in one
  //          pass (eq. 13's sweep moves it ~1.5 ticks per pass on speech);
  //   action towards γ^j·a_p(j) of the item j that maximises γ^j times its
  //          clear strength (the largest component of a_p(j) if it passes
  //          value.action_share, else 0), so an ambiguous context on the
  //          way (a word onset) does not blur a clear action behind it; with
  //          no clear item, a_p fades by (1 − w);
  //   n counts these updates. 2: as 1, and an entry's own later visits in
  //   the queue are not a source of its value or action (a long silence or a
  //   context shared by consecutive trials cannot sustain itself).
  //   Items still queued when the chain breaks (freeze, ResetChains) are
  //   dropped without their update, as eq. (13)'s last sweep would leave them.
  int lookahead = 0;
};

// Each prototype's list of primed contexts (its payload).
struct PrimedParams {
  int capacity = 3;             // entries per prototype (non-action + 2 actions)
  int sensation_blocks = 3;     // primed sensation = block means of the next context over B blocks
  double action_match = 0.75;   // an entry serves an executed action within this distance
  double sensation_floor = 0.1; // lowest learning rate of the deferred primed-sensation write
};

// Value system: confidence index (15) c = v / (d + ε) and the action selector.
// Bounds ValidateParams enforces on ValueParams::confirm_ticks and
// max_run_ticks, and the saturation of the core's run-length counter.
inline constexpr int kMaxConfirmTicks = 50;
inline constexpr int kMaxRunTicks = 100000;
inline constexpr int kRunTicksCap = 1 << 30;

struct ValueParams {
  double epsilon = 2.0;    // ε, context units (docs/agent.md "Speech": why not "a small number")
  double theta = 0.12;     // θ: an action fires iff the best c > θ
  double action_min = 0.3; // the winning entry's largest action component must reach this
  // The winning entry's largest action component must also be at least this
  // share of the sum of its positive components (0: off). An entry primed by
  // several different actions (a context shared by several words) is then
  // ambiguous and proposes nothing. 0.6 since session 5 (docs/agent.md
  // "Parameters": 20 speakers, four words).
  double action_share = 0.6;
  // An action is proposed only if its confidence is at least (1 + rival_margin)
  // times that of the best *rival*: any entry of the two recalled prototypes
  // (R-tree's and P-tree's) that proposes a different action (0: off). A
  // context two words share (the /t/ of "two" and "three") primes both
  // actions; firing the stronger one there guesses before the word is heard.
  // 0.5 since session 5 (docs/agent.md "Parameters").
  double rival_margin = 0.5;
  // 1: an entry of either recalled prototype that primes an action but fails
  // action_share (a blurred entry: an action follows, not clear which) is a
  // rival to every action under the rival rule. 0: only clear proposals are.
  int blur_rival = 0;
  double gate = -0.05;     // level 2 passes level 1's action iff v(p2) > gate
  // Reward credit (Fig. 15): weight with which a reward overwrites the value of
  // the entry where the most recent action started (then backpropagated).
  double credit_weight = 0.8;
  // Two-level: weight with which v(p2) (level 2's value) pulls the value of the
  // entry level 1 learns this tick ("internal reward").
  double internal_weight = 0.2;
  // The next two were added for the speech-transfer experiments (docs/agent.md
  // "Open problem: task transfer on speech"); the defaults keep the behaviour
  // every test was measured with.
  // 1: the internal reward also pulls level 1's R-tree entries; 0: only the P-tree's.
  int internal_rtree = 1;
  // 1: the PUQ's value target is γ·max(v(next P entry), support(next)), where
  // support is the value of the R-tree entry learned on that tick (level 2:
  // level 1's support of the same tick). 0: γ·v(next P entry), eq. (13).
  int r_support = 0;
  // A prototype a tree creates starts with a copy of the list of the prototype
  // the context was recalled as, values × ε/(d + ε). 0: off (the paper: an
  // empty list), 1: the R-tree, 2: both trees.
  int inherit = 0;
  // Weight of the R-tree's pull towards the executed action (its amnesic floor).
  double r_action_floor = 0.1;
  // An action the agent starts on its own (not imposed, not the one it is
  // already executing) is executed only once level 1 has proposed it, and
  // level 2 passed it, in confirm_ticks + 1 consecutive ticks (0: off, the
  // paper's rule: it fires on the first such tick).
  int confirm_ticks = 0;  // 0..kMaxConfirmTicks
  // An action the agent runs on its own stops once the run of that action
  // (imposed ticks included) has lasted max_run_ticks, and it cannot start
  // again until a tick on which level 1 does not propose it, or level 2 gates
  // it (0: off, the paper's rule: an action runs while it is proposed). An
  // imposed action is always executed, but imposing the stopped action does not
  // release it.
  int max_run_ticks = 0;  // 0..kMaxRunTicks
  // An action the agent runs (own or imposed) goes on while level 1 proposes
  // no action at all, until its run has lasted min_run_ticks (and never past
  // max_run_ticks when that is on), unless a punishment (reward < 0) came on
  // its second tick or later. Any proposal ends the carrying: one that level
  // 2 gates stops the run, and one of another action ends it and starts that
  // action (with confirm_ticks, once confirmed) (0: off, the paper's rule: an
  // action runs while it is proposed). In the session-15 transfer set (20,
  // the teacher's hold; docs/agent.md "Session 15"), whose teacher punishes
  // wrong actions: without such a teacher the carried runs of wrong guesses
  // are learned and basic skills fail.
  int min_run_ticks = 0;  // 0..kMaxRunTicks
  // Evidence accumulation (0: off, the paper's rule: an action is proposed
  // only on a tick whose confidence exceeds θ). With 0 < evidence_decay < 1,
  // while no action was executed the tick before, level 1 keeps per action a
  // leaky sum: every tick each sum is multiplied by evidence_decay, and the
  // winner's confidence max(c, 0) is added to the sum of the action it would
  // propose but for θ (after action_share and the rival rule). It also
  // proposes that action on a tick where c ≤ θ once its sum exceeds
  // evidence_theta. Level 2 gates it as any proposal, and a gated
  // proposal clears its action's sum; while an action runs every sum is 0. A
  // quiet word whose contexts all lie a little too far from training for
  // c > θ on any one tick still adds up to a decision. In the session-16 set
  // (0.9, 0.35, with θ = 0.12; docs/agent.md "Session 16").
  double evidence_decay = 0;  // 0, or in (0, 1)
  double evidence_theta = 0.35;  // > 0; used only with evidence_decay > 0
};

// Intermodal attention (§III-D): eligibility = amnesic (upper semi-)deviation
// σ of each channel's per-frame magnitude from its short-term mean, divided by
// the channel's scale; winner-take-all; the loser is zeroed in the context.
struct AttentionParams {
  double beta = 0.08;        // forgetting rate of σ² (~12 frames)
  double beta_mean = 0.3;    // forgetting rate of the mean m̄ the deviation is taken from (~3 frames)
  double audio_scale = 1.0;  // e_audio = σ_audio / audio_scale
  double action_scale = 1.0; // e_action = σ_action / action_scale
  // Salience floor (session 10): when both eligibilities are below it, neither
  // channel has changed lately (silence after an action ended), nothing is
  // salient and neither channel is zeroed in the context, so the trees see the
  // action that just ended. 0: off (the paper's rule: the loser is always
  // zeroed). The transfer sets use 0.3 (docs/agent.md "Session 10").
  double salience_floor = 0.0;
};

// The gains of the context blocks (the paper's context is the raw concatenation;
// the gains only matter relative to the trees' delta_x and θ).
struct ContextParams {
  double audio_gain = 1.0;
  double reward_gain = 1.0;
  double action_gain = 3.0;     // one frame of action sensation moves the context by 3
  double attention_gain = 1.0;
  // 1: the attention component (the internal effector's sensation) belongs to
  // the action channel and is zeroed with it when audition wins; 0: never zeroed.
  int attention_in_action = 0;
  // 1: the action channel of the context (the effector sensors, and the
  // attention bit when attention_in_action = 1) shows only the most recent
  // action run: when the window also holds an older run of another action,
  // every frame older than the recent run's first frame has those components
  // zeroed, so "action b running for k ticks" (and b's tail) looks the same
  // whatever action preceded b. A window whose runs are all of one action is
  // unchanged. 0: all 30 frames.
  int action_history = 0;
  // The agent (audio-facing wrapper) multiplies normalised MFCC by this before
  // the core sees them (normalised c0 spans ~[-40, 5]).
  double mfcc_scale = 0.1;
  // > 0: every tick, a frame of the window older than the newest is shown as
  // silence once its raw c0 <= (the highest level of the normaliser since it
  // was heard) - regate_depth (c0 units), and stays silent while it is in the
  // window; otherwise it is shown as heard. Low noise heard after a pause sets
  // the level and is heard as sound; once the word after it has raised the
  // level, the window shows it as the silence it was. 0: every frame as heard (the default). REQUIRES: 0 or in
  // [kMinRegateDepth, kMaxRegateDepth]; the lower bound is the normaliser's
  // range, so that no frame is re-gated at the level it was heard at. Alone
  // it cost the chain through the daemon more than it gave FSDD (docs/agent.md
  // "Session 14", where 40-56 were measured); the session-15 transfer set uses
  // 52 with value.action_share 0.7 and value.min_run_ticks 20 ("Session 15").
  double regate_depth = 0;
};

// The regressors of the three trees.
struct TreeParams {
  ihdr::IhdrParams l1;  // R-tree and P-tree of level 1 (input: the last context)
  ihdr::IhdrParams l2;  // P-tree of level 2 (input: level 1's primed sensation)
  // Leaves of IHDR's priority backtracking (IhdrRegressor::set_backtrack) in
  // every tree of the agent: 0..kMaxBacktrackLeaves. Retrieval only (not
  // stored in the trees; hashed only when set). The agent keeps 0, its
  // answer rule before session 13, whatever the regressor's own default
  // (docs/agent.md, "Session 13").
  int backtrack = 0;
};
inline constexpr int kMaxBacktrackLeaves = 256;
// Bounds of context.regate_depth when on: the normaliser's range (the agent's
// normaliser has the default parameters) and the full span of c0 above
// digital silence.
inline constexpr double kMinRegateDepth = 40.0;
inline constexpr double kMaxRegateDepth = 200.0;

struct AgentParams {
  PuqParams puq1;
  PuqParams puq2;
  PrimedParams primed;
  ValueParams value;
  AttentionParams attention;
  ContextParams context;
  TreeParams trees;
};

// The documented defaults (docs/agent.md), including the tree thresholds.
AgentParams DefaultAgentParams();

// kInvalidArgument naming the first bad field.
Status ValidateParams(const AgentParams& p);

// Sets one parameter by its dotted name, e.g. "value.theta", "puq1.mu",
// "trees.l1.delta_x" (ParamNames() lists them all), from its decimal text.
// kInvalidArgument for an unknown name or text that is not a number of the
// field's type; the range is checked by ValidateParams, not here.
Status SetParam(AgentParams* p, const std::string& name, const std::string& value);
// Every name SetParam accepts, in a fixed order.
std::vector<std::string> ParamNames();

// Feeds every parameter into h (part of the learned state's identity).
void HashParams(const AgentParams& p, Hasher& h);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_PARAMS_H_
