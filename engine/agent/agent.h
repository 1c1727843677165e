// sail::engine::Agent: the developmental agent of Zhang & Weng (2007), run one
// tick (one 200-sample audio hop, 18.14 ms) at a time. It owns the audio front
// end's streaming state, the level-1 LBE (R-tree, P-tree + PUQ, value system,
// intermodal attention) and the level-2 LBE (P-tree + PUQ) that gates level 1.
//
// Thread-safety: not thread-safe; one thread (the daemon's tick loop, or a test)
// owns an Agent. All methods are deterministic: the same sequence of calls on
// the same initial state gives bit-identical state (StateHash()).
// Failure: Tick() returns kInvalidArgument for malformed input, and the state
// is then unchanged (bit for bit: StateHash() is equal). When a tree's storage
// cannot grow (kNoSpace/kIOError) the tick is refused before anything changes
// (every tree is prepared first, Regressor::PrepareLearn): the state is
// unchanged, tick() does not advance, and the same tick can be run again once
// there is room. (Only an IHDR Learn that restructures more than its headroom
// could still fail midway: engine/regressor.h.)
#ifndef SAIL_ENGINE_AGENT_AGENT_H_
#define SAIL_ENGINE_AGENT_AGENT_H_

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "engine/agent/params.h"
#include "engine/regressor.h"
#include "util/status.h"

namespace sail::engine {

namespace ihdr {
class FileSystem;  // engine/ihdr/file.h
}  // namespace ihdr

inline constexpr int kSampleRate = 11025;
inline constexpr int kHopSamples = 200;  // one tick

// Which parts of the architecture are switched off (contract `--ablate`).
struct Ablations {
  bool ptree = false;      // no P-tree / PUQ (R-tree only)
  bool attention = false;  // both channels always pass
  bool level2 = false;     // single-level agent
  bool ihdr = false;       // brute-force nearest prototype instead of IHDR
};

struct AgentConfig {
  int effectors = 4;  // K external effectors, K in [1, 16]
  Ablations ablate;
  // Memory directory for the trees' files; empty = anonymous memory (tests).
  std::string memory_dir;
  // The file system the trees' files go through (engine/ihdr/file.h);
  // nullptr = POSIX. saild passes one whose syncs do nothing
  // (storage/live_file_system.h): its live trees are a cache of snapshot +
  // journal. REQUIRES: outlives the agent.
  ihdr::FileSystem* fs = nullptr;
  // All algorithm parameters, with the defaults documented in docs/agent.md
  // (engine/agent/params.h).
  AgentParams params = DefaultAgentParams();
};

// What the teacher and the body do during one tick.
struct TickInput {
  // Exactly kHopSamples samples at 11025 Hz, finite, in [-1, 1].
  std::span<const float> audio;
  // 0 = none; 1..K = the teacher holds the arm in action k during this tick.
  int imposed_action = 0;
  // The reward sensor: -1, 0 or +1.
  int reward = 0;
  // What the arm actually executed last tick (K values in [0,1]); empty = take
  // the agent's own last output as executed.
  std::span<const float> effector_sensors;
};

// What happened in one tick (the telemetry `watch` streams and `plot` draws).
struct TickTelemetry {
  uint64_t tick = 0;             // index of this tick (0-based)
  int executed_action = 0;       // 0 = non-action, 1..K
  int r_action = 0;              // the R-tree's proposal (0 = none)
  double r_confidence = 0;
  int p_action = 0;              // the P-tree's proposal (0 = none)
  double p_confidence = 0;
  double l2_value = 0;           // level 2's value for the proposed action
  bool gated = false;            // level 2 blocked the action
  int attention = 0;             // 0 = audition, 1 = action sensation
  double eligibility_audio = 0;  // the two channels' eligibility (σ)
  double eligibility_action = 0;
  float energy = 0;              // audio energy of this hop (RMS, linear)
  int imposed_action = 0;
  int reward = 0;
  bool frozen = false;
  // Added by the agent engineer (extensions; the names above are unchanged):
  int proposed_action = 0;       // level 1's proposal before level 2's gate
  int candidate_action = 0;      // the winner's action before θ and value.evidence_decay's rule
  int winner_tree = -1;          // whose primed context won: 0 = R, 1 = P, -1 none
  float r_value = 0, p_value = 0;        // the two trees' best entries' primed values
  float r_strength = 0, p_strength = 0;  // and their largest primed-action components
  uint32_t l1_prototype = 0xffffffffu;   // level 1's recalled P-tree prototype (R if no P-tree)
};

class Agent {
 public:
  // Creates an agent, reopening the trees in config.memory_dir if present.
  static StatusOr<std::unique_ptr<Agent>> Open(const AgentConfig& config);
  virtual ~Agent() = default;

  // Runs one tick. REQUIRES: input.audio.size() == kHopSamples.
  virtual Status Tick(const TickInput& input, TickTelemetry* out) = 0;

  // Freeze (test mode): behaviour goes on, nothing learns.
  virtual void SetFrozen(bool frozen) = 0;
  virtual bool frozen() const = 0;
  virtual uint64_t tick() const = 0;
  virtual int effectors() const = 0;
  // A hash over all learned and behavioural state (trees, payloads, queues,
  // front-end state, tick); equal for equal states.
  virtual uint64_t StateHash() const = 0;
  // A hash over the learned state only (trees, payloads, PUQs, parameters):
  // constant while frozen, whereas StateHash() also covers what freeze keeps
  // changing (front end, attention, context window, last action, tick).
  virtual uint64_t LearnedStateHash() const = 0;
  // The trees, named "l1.r", "l1.p", "l2.p".
  struct Tree {
    std::string name;
    TreeStats stats;
  };
  virtual std::vector<Tree> Trees() const = 0;
  virtual Status Flush() = 0;

  // Everything of the agent's state that is NOT in the trees' files, as a
  // versioned, checksummed blob (format "SAILAGS1" v4, docs/storage.md §9a):
  // tick, frozen, both PUQs and the deferred primed writes, attention, the
  // context window, last action and attention, the action-timing state of
  // value.confirm_ticks and value.max_run_ticks, the MFCC extractor's
  // streaming state, the normaliser and the last MFCC frame, and with
  // context.regate_depth > 0 the window's frames as heard; plus the
  // StateHash() at the time of saving. Together with a copy of the trees'
  // files taken at the same moment (after Flush()), it is the whole state.
  virtual std::string SaveState() const = 0;
  // Loads a blob made by SaveState() into this agent, whose trees must be
  // the ones it was saved with (same files' content): afterwards StateHash()
  // equals the saved StateHash() and the agent behaves bit-identically.
  // Failure (and then the state is unchanged, bit for bit): kCorruption for
  // damaged/truncated bytes (also for a blob saved with the other setting of
  // context.regate_depth on or off, whose body has another length, and for
  // heard frames that are not finite), kInvalidArgument for a blob of another
  // version or agent shape (effectors, ablations), kFailedPrecondition when
  // the resulting StateHash() differs from the saved one (other trees or
  // other parameters).
  virtual Status LoadState(std::string_view blob) = 0;
};

// What a SaveState() blob says of itself, read without loading it: its
// format version, the agent's shape (effectors, ablation bits) and the
// StateHash() at saving. Lets a caller check a blob (a rollback target)
// before it changes anything, and get a snapshot's state hash for free.
// Failure: kCorruption for bytes that are not an intact blob (magic, length,
// checksum). The version is reported, not checked. Pure function, any thread.
struct AgentStateInfo {
  uint32_t version = 0;
  int effectors = 0;
  uint8_t ablation_bits = 0;
  uint64_t state_hash = 0;
  bool SameShape(const AgentStateInfo& o) const noexcept {
    return version == o.version && effectors == o.effectors && ablation_bits == o.ablation_bits;
  }
};
StatusOr<AgentStateInfo> PeekAgentState(std::string_view blob);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_AGENT_H_
