#include "engine/agent/puq.h"

#include <algorithm>
#include <cassert>
#include <cstdint>

namespace sail::engine {

Puq::Puq(int length) : ring_(static_cast<size_t>(std::max(1, length))) {}

void Puq::Push(const PuqItem& item) {
  if (size_ == length()) {
    ring_[head_] = item;  // the oldest leaves, the newest takes its place
    head_ = (head_ + 1) % ring_.size();
  } else {
    ring_[(head_ + static_cast<size_t>(size_)) % ring_.size()] = item;
    ++size_;
  }
}

int Puq::CreditActionStart(float r) noexcept {
  for (int i = size_ - 1; i >= 0; --i) {
    if (at(i).action_start) {
      at(i).reward += r;
      return i;
    }
  }
  return -1;
}

void Puq::HashState(Hasher& h) const {
  h.UpdateString("puq.v2");
  h.UpdateU64(static_cast<uint64_t>(size_));
  for (int i = 0; i < size_; ++i) {
    const PuqItem& it = at(i);
    h.UpdateU64(it.prototype);
    h.UpdateI64(it.slot);
    h.UpdateU64(it.stamp);
    h.Update(&it.reward, sizeof it.reward);
    h.UpdateU64(it.action_start ? 1 : 0);
    h.Update(&it.support, sizeof it.support);
  }
}

void Puq::SaveState(StateWriter& w) const {
  w.PutU64(static_cast<uint64_t>(size_));
  for (int i = 0; i < size_; ++i) {
    const PuqItem& it = at(i);
    w.PutU32(it.prototype);
    w.PutI64(it.slot);
    w.PutU32(it.stamp);
    w.PutF32(it.reward);
    w.PutBool(it.action_start);
    w.PutF32(it.support);
  }
}

bool Puq::LoadState(StateReader& r) {
  uint64_t n = 0;
  if (!r.GetU64(&n)) return false;
  if (n > ring_.size()) return r.Fail();
  std::vector<PuqItem> items(static_cast<size_t>(n));
  for (PuqItem& it : items) {
    int64_t slot = 0;
    if (!r.GetU32(&it.prototype) || !r.GetI64(&slot) || !r.GetU32(&it.stamp) || !r.GetF32(&it.reward) ||
        !r.GetBool(&it.action_start) || !r.GetF32(&it.support)) {
      return false;
    }
    if (slot < INT32_MIN || slot > INT32_MAX) return r.Fail();
    it.slot = static_cast<int32_t>(slot);
  }
  // Stored from ring index 0: the order of the items, not their ring
  // position, is what behaviour (and HashState) depends on.
  head_ = 0;
  size_ = static_cast<int>(n);
  for (size_t i = 0; i < items.size(); ++i) ring_[i] = items[i];
  return true;
}

void PuqBlend(std::span<float> dst, std::span<const float> src, double gamma, double w) noexcept {
  assert(dst.size() == src.size());
  const double keep = 1.0 - w, take = w * gamma;
  for (size_t i = 0; i < dst.size(); ++i) {
    dst[i] = static_cast<float>(keep * dst[i] + take * src[i]);
  }
}

std::vector<double> SimulatePulse(const PuqParams& p, int T, int t0, int width) {
  std::vector<double> v(static_cast<size_t>(std::max(0, T)), 0.0);
  std::vector<uint32_t> n(v.size(), 1);
  for (int t = t0; t < t0 + width && t < T; ++t) {
    if (t >= 0) v[static_cast<size_t>(t)] = 1.0;
  }
  Puq q(p.length);
  for (int t = 0; t < T; ++t) {
    q.Push(PuqItem{static_cast<uint32_t>(t), 0, 1, 0, false});
    for (int i = q.size() - 2; i >= 0; --i) {
      const uint32_t k = q.at(i).prototype, j = q.at(i + 1).prototype;
      n[k] = std::min(n[k] + 1, p.n_cap);
      const double w = PuqWeight(n[k], p);
      v[k] = (1.0 - w) * v[k] + w * p.gamma * v[j];
    }
  }
  return v;
}

}  // namespace sail::engine
