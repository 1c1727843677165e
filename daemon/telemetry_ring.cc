#include "daemon/telemetry_ring.h"

#include <algorithm>

namespace sail::daemon {

TelemetryRing::TelemetryRing(size_t capacity) : cap_(std::max<size_t>(capacity, 1)), buf_(cap_) {}

uint64_t TelemetryRing::Push(TelemetryRecord r) {
  std::lock_guard lk(mu_);
  r.seq = next_seq_++;
  buf_[static_cast<size_t>(r.seq % cap_)] = r;
  return r.seq;
}

uint64_t TelemetryRing::latest() const {
  std::lock_guard lk(mu_);
  return next_seq_ - 1;
}

std::vector<TelemetryRecord> TelemetryRing::Since(uint64_t after, size_t max_records) const {
  std::lock_guard lk(mu_);
  const uint64_t newest = next_seq_ - 1;
  if (newest <= after) return {};
  uint64_t first = after + 1;
  const uint64_t oldest = newest >= cap_ ? newest - cap_ + 1 : 1;
  first = std::max(first, oldest);
  if (newest - first + 1 > max_records) first = newest - max_records + 1;
  std::vector<TelemetryRecord> out;
  out.reserve(static_cast<size_t>(newest - first + 1));
  for (uint64_t s = first; s <= newest; ++s) out.push_back(buf_[static_cast<size_t>(s % cap_)]);
  return out;
}

std::vector<TelemetryRecord> TelemetryRing::Last(size_t n) const {
  uint64_t newest = latest();
  return Since(newest > n ? newest - n : 0, n);
}

}  // namespace sail::daemon
