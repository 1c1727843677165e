// IdempotencyKeys: the keys of learning inputs already applied (contract:
// `--id KEY`; at least the last 10,000 are remembered). Each key maps to the
// tick at which its input was applied. FIFO eviction beyond capacity.
// Durable through the journal (each record carries its key) and snapshots
// (Encode() goes into the snapshot's catalog row: docs/storage.md §9c).
//
// Thread-safety: not thread-safe; owned by the tick loop.
#ifndef SAIL_DAEMON_IDEMPOTENCY_H_
#define SAIL_DAEMON_IDEMPOTENCY_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "util/status.h"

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

  // The remembered keys, oldest first, as a versioned, checksummed blob:
  // u32 version (1) | u64 count | count x {u16 len, key, u64 tick} |
  // u64 Checksum64(all before).
  std::string Encode() const;
  // Replaces the contents with a blob made by Encode(). kCorruption for any
  // damage (and then nothing changes). Keys beyond capacity: oldest dropped.
  Status Decode(std::string_view blob);

 private:
  size_t capacity_;
  // Lookup only; iteration order never matters (eviction follows order_).
  std::unordered_map<std::string, uint64_t> map_;
  std::deque<std::string> order_;
};

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_IDEMPOTENCY_H_
