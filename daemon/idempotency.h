// IdempotencyKeys: the keys of learning inputs already applied (contract:
// `--id KEY`; at least the last 10,000 are remembered). Each key maps to the
// tick at which its input was applied. FIFO eviction beyond capacity.
// In memory for now; the storage layer (issue 6) makes it durable.
//
// Thread-safety: not thread-safe; owned by the tick loop.
#ifndef SAIL_DAEMON_IDEMPOTENCY_H_
#define SAIL_DAEMON_IDEMPOTENCY_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <unordered_map>

namespace sail::daemon {

class IdempotencyKeys {
 public:
  static constexpr size_t kDefaultCapacity = 65536;
  explicit IdempotencyKeys(size_t capacity = kDefaultCapacity) : capacity_(capacity) {}

  // The tick at which `key` was applied, if it is remembered.
  std::optional<uint64_t> Find(const std::string& key) const;
  // Remembers key (applied at `tick`), evicting the oldest key when full.
  // REQUIRES: !Find(key).
  void Insert(const std::string& key, uint64_t tick);
  size_t size() const noexcept { return map_.size(); }

 private:
  size_t capacity_;
  // Lookup only; iteration order never matters (eviction follows order_).
  std::unordered_map<std::string, uint64_t> map_;
  std::deque<std::string> order_;
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_IDEMPOTENCY_H_
