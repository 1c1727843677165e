#include "engine/agent/primed.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace sail::engine {

std::pair<int, double> PrimedList::Nearest(std::span<const float> action) const noexcept {
  int best = -1;
  double best_d2 = std::numeric_limits<double>::infinity();
  for (int s = 0; s < size(); ++s) {
    const std::span<float> a = at(s).action();
    double d2 = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      const double d = static_cast<double>(a[i]) - action[i];
      d2 += d * d;
    }
    if (d2 < best_d2) {
      best_d2 = d2;
      best = s;
    }
  }
  return {best, best < 0 ? best_d2 : std::sqrt(best_d2)};
}

int PrimedList::Add(std::span<const float> action, float value,
                    std::span<const float> sensation) noexcept {
  int slot;
  const int used = size();
  if (used < l_->capacity) {
    slot = used;
    const uint32_t u = static_cast<uint32_t>(used + 1);
    std::memcpy(p_, &u, 4);
  } else {
    slot = 0;
    for (int s = 1; s < used; ++s) {
      if (at(s).visits() < at(slot).visits()) slot = s;
    }
  }
  uint32_t stamp;
  std::memcpy(&stamp, p_ + 4, 4);
  ++stamp;  // stamps start at 1; 0 marks "no entry"
  std::memcpy(p_ + 4, &stamp, 4);
  PrimedEntry e = at(slot);
  e.set_stamp(stamp);
  e.set_visits(1);
  e.set_n(1);
  e.set_value(value);
  std::copy(action.begin(), action.end(), e.action().begin());
  std::copy(sensation.begin(), sensation.end(), e.sensation().begin());
  return slot;
}

}  // namespace sail::engine
