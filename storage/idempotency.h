// sail::storage::IdempotencyStore: the window of recently applied idempotency
// keys (contract `--id`) and the acknowledgement each one got, so that a
// client re-sending an input after a crash gets the original answer and the
// input is not applied twice.
//
// Durability: the store itself is memory; it is made durable by the two
// places the daemon already persists (docs/storage.md, "Idempotency"):
//  - every snapshot stores Encode() of the window at that moment (catalog
//    column `keys`), and
//  - every journal record carries its key, so replaying the journal after the
//    head snapshot re-Records exactly the keys applied since.
// Restart = Decode(head snapshot's keys) + Record() for each replayed record.
//
// Eviction: first in, first out by Record() order once more than capacity
// keys are held (deterministic: no hash-order iteration anywhere).
// Thread-safety: not thread-safe (owned by the daemon's tick thread).
#ifndef SAIL_STORAGE_IDEMPOTENCY_H_
#define SAIL_STORAGE_IDEMPOTENCY_H_

#include <cstddef>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>

#include "util/status.h"

namespace sail::storage {

inline constexpr uint32_t kKeyStoreVersion = 1;
inline constexpr size_t kDefaultKeyCapacity = 16384;  // contract: >= 10,000

// The original acknowledgement of an applied input.
struct InputAck {
  uint64_t seq = 0;   // its journal sequence number
  int64_t tick = 0;   // the agent tick after it was applied
  bool operator==(const InputAck&) const = default;
};

class IdempotencyStore {
 public:
  // REQUIRES: capacity >= 1.
  explicit IdempotencyStore(size_t capacity = kDefaultKeyCapacity);

  // The ack recorded for key, if it is in the window. Empty keys are never stored.
  std::optional<InputAck> Lookup(std::string_view key) const;
  // Remembers key -> ack. Returns false (and keeps the original ack) if the
  // key is already present, or if key is empty.
  bool Record(std::string_view key, InputAck ack);

  size_t size() const { return order_.size(); }
  size_t capacity() const { return capacity_; }
  void Clear();

  // Versioned, checksummed encoding of the window, oldest first:
  //   u32 version, u32 count, count x {u16 key_len, key, u64 seq, i64 tick}, u64 Checksum64(all before)
  std::string Encode() const;
  // Replaces the contents with a decoded window (keeping the newest
  // `capacity` entries). kCorruption / kUnsupported on bad input; unchanged then.
  Status Decode(std::string_view data);

 private:
  size_t capacity_;
  std::deque<std::string> order_;                      // FIFO of keys
  std::unordered_map<std::string, InputAck> acks_;     // lookup only, never iterated
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_IDEMPOTENCY_H_
