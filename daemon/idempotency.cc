#include "daemon/idempotency.h"

namespace sail::daemon {

std::optional<uint64_t> IdempotencyKeys::Find(const std::string& key) const {
  auto it = map_.find(key);
  if (it == map_.end()) return std::nullopt;
  return it->second;
}

void IdempotencyKeys::Insert(const std::string& key, uint64_t tick) {
  if (capacity_ == 0) return;
  while (map_.size() >= capacity_ && !order_.empty()) {
    map_.erase(order_.front());
    order_.pop_front();
  }
  if (map_.emplace(key, tick).second) order_.push_back(key);
}

}  // namespace sail::daemon
