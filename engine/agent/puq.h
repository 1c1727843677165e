// The prototype updating queue (PUQ) of a P-tree (paper §III-B, eq. 13/14).
//
// The queue holds pointers (prototype id, list slot, stamp) to the primed
// contexts retrieved on consecutive ticks: the newest enters at the right, the
// oldest leaves at the left once `length` are held. Every tick, after the push,
// each entry still held is updated right to left towards the time-discounted
// version of its right neighbour (eq. 14, reconstructed in
// ../shared/design/algorithm.md §2.3):
//   n ← min(n + 1, n_cap);  w = min(1, (1 + μ)/n)
//   x_p ← (1 − w)·x_p + w·γ·x_p'      a_p ← (1 − w)·a_p + w·γ·a_p'
//   v   ← (1 − w)·v   + w·(r + γ·v')  (r: reward credited to this item, Fig. 15)
// The queue itself only orders items; the owner (Lbe) resolves them to entries.
//
// Thread-safety: none; owned by one Lbe.
#ifndef SAIL_ENGINE_AGENT_PUQ_H_
#define SAIL_ENGINE_AGENT_PUQ_H_

#include <cstdint>
#include <span>
#include <vector>

#include "engine/agent/params.h"
#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::engine {

struct PuqItem {
  uint32_t prototype = 0;
  int32_t slot = -1;
  uint32_t stamp = 0;         // the entry's stamp when pushed (stale if it changed)
  float reward = 0;           // reward credited to this item
  bool action_start = false;  // an action began on this tick
  // The value of the R-tree entry learned on this tick (level 1 only): what the
  // immediate mapping says the executed action is worth in this context.
  float support = 0;
};

class Puq {
 public:
  // REQUIRES: length >= 1.
  explicit Puq(int length);

  // Appends at the right; drops the leftmost item when full.
  void Push(const PuqItem& item);
  void Clear() noexcept { size_ = 0; head_ = 0; }
  int size() const noexcept { return size_; }
  int length() const noexcept { return static_cast<int>(ring_.size()); }
  // i = 0 is the oldest (leftmost), size() − 1 the newest.
  PuqItem& at(int i) noexcept { return ring_[(head_ + static_cast<size_t>(i)) % ring_.size()]; }
  const PuqItem& at(int i) const noexcept { return ring_[(head_ + static_cast<size_t>(i)) % ring_.size()]; }

  // Fig. 15's credit assignment: adds r to the newest item flagged
  // action_start and returns its index, or −1 (no action began while the
  // queue held it; the reward is then lost).
  int CreditActionStart(float r) noexcept;

  void HashState(Hasher& h) const;
  // The queued items (oldest first) as bytes, and back. LoadState returns
  // false (unchanged) on short bytes or more items than length().
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

 private:
  std::vector<PuqItem> ring_;
  size_t head_ = 0;
  int size_ = 0;
};

// The eq. (14) weight of the n-th update (n already incremented and capped).
inline double PuqWeight(uint32_t n, const PuqParams& p) noexcept {
  const double w = (1.0 + p.mu) / static_cast<double>(n == 0 ? 1 : n);
  return w > 1.0 ? 1.0 : w;
}

// dst ← (1 − w)·dst + w·γ·src (component-wise; float storage, double math).
void PuqBlend(std::span<float> dst, std::span<const float> src, double gamma, double w) noexcept;

// The scalar experiment of the paper's Fig. 11: a series of T primed contexts,
// 1 on [t0, t0 + width) and 0 elsewhere, each entering the PUQ once (count 1 at
// entry) and updated right to left on every tick by the same kernel the agent
// uses; returns the final value of every context.
std::vector<double> SimulatePulse(const PuqParams& p, int T, int t0, int width);

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_PUQ_H_
