// sail::engine::Regressor: the interface every memory of the agent is built on
// (the R-tree and P-tree of each level). Two implementations:
//   - IhdrRegressor (engine/ihdr/ihdr.h): the incremental hierarchical discriminant
//     regressor of Weng & Hwang, the paper's engine;
//   - BruteForceRegressor (engine/ihdr/brute_force.h): nearest prototype by an exact
//     scan, the paper's "nearest neighbour" baseline (`--ablate ihdr`).
//
// Model. A regressor holds primitive prototypes (microclusters). Each has an
// input mean x̄ (x_dim floats), an output mean ȳ (y_dim floats), a sample count
// and an opaque, fixed-size payload (payload_bytes) that the owner (the cognitive
// mapping) rewrites in place, e.g. a list of primed contexts.
// Prototype ids are dense (0, 1, 2, ...) and stable for the life of the memory:
// restructuring a tree never renumbers them, so owners may keep ids.
//
// Thread-safety: not thread-safe. One thread (the agent's tick loop) owns a
// regressor; readers elsewhere must go through the owner.
// Failure: Learn() fails only if storage cannot grow (kNoSpace / kIOError); the
// memory is then unchanged (HashState is equal), because every Learn() first
// makes room for what it may append (PrepareLearn) and changes nothing when
// that fails. The one exception is an IHDR Learn() that restructures more of
// the tree than its headroom and then meets a full disk (docs/ihdr.md,
// "Storage failures"); it is counted (IhdrRegressor::unreserved_growths()).
// Retrieve() never fails.
#ifndef SAIL_ENGINE_REGRESSOR_H_
#define SAIL_ENGINE_REGRESSOR_H_

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <vector>

#include "util/hash.h"
#include "util/status.h"

namespace sail::engine {

inline constexpr uint32_t kNoPrototype = std::numeric_limits<uint32_t>::max();

struct RegressorShape {
  uint32_t x_dim = 0;
  uint32_t y_dim = 0;
  uint32_t payload_bytes = 0;  // 0 allowed
};

// The result of a retrieval. The spans point into the regressor's storage and
// stay valid until its next non-const call.
struct Retrieval {
  uint32_t prototype = kNoPrototype;  // kNoPrototype when the memory is empty
  float distance = std::numeric_limits<float>::infinity();  // Euclidean ‖x − x̄‖
  std::span<const float> x_mean;
  std::span<const float> y_mean;
  std::span<std::byte> payload;  // rewritable in place by the owner
  bool found() const noexcept { return prototype != kNoPrototype; }
};

struct LearnResult {
  uint32_t prototype = kNoPrototype;  // the prototype the sample created or updated
  bool created = false;               // true: a new prototype (payload zero-filled)
  float distance = 0;                 // distance to that prototype before the update
};

// Size of a memory, for status and the paper's Fig. 24.
struct TreeStats {
  uint64_t prototypes = 0;
  uint64_t nodes = 0;
  uint32_t depth = 0;                        // 1 for a single root leaf
  std::vector<uint64_t> nodes_per_depth;     // index 0 = root level
  std::vector<uint64_t> prototypes_per_depth;
  uint64_t memory_bytes = 0;                 // bytes held (arenas, mapped or not)
};

class Regressor {
 public:
  virtual ~Regressor() = default;

  virtual const RegressorShape& shape() const noexcept = 0;
  // "ihdr" or "nn".
  virtual std::string_view kind() const noexcept = 0;

  // Finds the best-matching prototype for x. Does not learn.
  // REQUIRES: x.size() == shape().x_dim, all finite.
  virtual Retrieval Retrieve(std::span<const float> x) = 0;

  // Learns one (x, y) sample incrementally: it either creates a prototype or
  // updates the nearest one (x̄ and ȳ together, amnesic average).
  // REQUIRES: sizes match shape(), all finite.
  virtual StatusOr<LearnResult> Learn(std::span<const float> x, std::span<const float> y) = 0;

  // Makes room for the next Learn() (Learn() does this itself first), so that
  // a caller that changes several memories as one step, as the agent's tick
  // does, can find out that storage cannot grow before it changes any of
  // them. Failure (kNoSpace / kIOError): nothing changes (HashState is equal;
  // the backing files may have grown).
  virtual Status PrepareLearn() = 0;

  // The payload of a prototype, rewritable in place.
  // REQUIRES: prototype < Stats().prototypes.
  virtual std::span<std::byte> Payload(uint32_t prototype) = 0;
  virtual std::span<const float> XMean(uint32_t prototype) const = 0;
  virtual std::span<const float> YMean(uint32_t prototype) const = 0;
  virtual uint64_t prototype_count() const noexcept = 0;

  // Feeds all learned state into h in a fixed order (for state_hash).
  virtual void HashState(Hasher& h) const = 0;
  virtual TreeStats Stats() const = 0;
  // Makes everything written so far durable in the backing files (no-op when
  // anonymous). Storage snapshots come in storage/.
  virtual Status Flush() = 0;

  // The regressor that does the work: itself, or for a decorator that only
  // forwards (a timing wrapper) the innermost one it wraps (decorators
  // return their inner tree's underlying()). Callers that set what is
  // not part of this interface (IHDR's retrieval settings) set it there, so
  // a wrapper cannot hide a tree from them. Never null; owned by this object
  // or by what it wraps, and valid as long as this object is.
  virtual Regressor* underlying() noexcept { return this; }
};

}  // namespace sail::engine

#endif  // SAIL_ENGINE_REGRESSOR_H_
