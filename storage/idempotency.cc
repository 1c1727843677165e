#include "storage/idempotency.h"

#include <algorithm>
#include <cassert>
#include <utility>
#include <vector>

#include "storage/coding.h"
#include "util/hash.h"

namespace sail::storage {

IdempotencyStore::IdempotencyStore(size_t capacity) : capacity_(capacity) { assert(capacity >= 1); }

std::optional<InputAck> IdempotencyStore::Lookup(std::string_view key) const {
  auto it = acks_.find(std::string(key));
  if (it == acks_.end()) return std::nullopt;
  return it->second;
}

bool IdempotencyStore::Record(std::string_view key, InputAck ack) {
  if (key.empty()) return false;
  auto [it, inserted] = acks_.emplace(std::string(key), ack);
  if (!inserted) return false;
  order_.emplace_back(key);
  while (order_.size() > capacity_) {
    acks_.erase(order_.front());
    order_.pop_front();
  }
  return true;
}

void IdempotencyStore::Clear() {
  order_.clear();
  acks_.clear();
}

std::string IdempotencyStore::Encode() const {
  std::string out;
  PutFixed32(&out, kKeyStoreVersion);
  PutFixed32(&out, static_cast<uint32_t>(order_.size()));
  for (const std::string& k : order_) {
    const InputAck& a = acks_.at(k);
    PutFixed16(&out, static_cast<uint16_t>(k.size()));
    out.append(k);
    PutFixed64(&out, a.seq);
    PutFixed64(&out, static_cast<uint64_t>(a.tick));
  }
  PutFixed64(&out, Checksum64(out.data(), out.size()));
  return out;
}

Status IdempotencyStore::Decode(std::string_view data) {
  if (data.size() < 16) return Status::Corruption("idempotency keys: too short");
  const uint64_t want = DecodeFixed64(data.data() + data.size() - 8);
  if (Checksum64(data.data(), data.size() - 8) != want) return Status::Corruption("idempotency keys: checksum mismatch");
  Decoder d(data.substr(0, data.size() - 8));
  uint32_t version = 0, count = 0;
  (void)d.GetFixed32(&version);
  (void)d.GetFixed32(&count);
  if (version != kKeyStoreVersion) {
    return Status::Unsupported("idempotency keys: format version " + std::to_string(version));
  }
  std::vector<std::pair<std::string, InputAck>> entries;
  // count comes from the input: never reserve more than the bytes can hold
  // (an entry takes at least 18), or a damaged count would throw bad_alloc.
  entries.reserve(std::min<size_t>(count, d.remaining() / 18));
  for (uint32_t i = 0; i < count; ++i) {
    uint16_t klen = 0;
    std::string_view key;
    uint64_t seq = 0, tick = 0;
    if (!d.GetFixed16(&klen) || !d.GetBytes(klen, &key) || !d.GetFixed64(&seq) || !d.GetFixed64(&tick)) {
      return Status::Corruption("idempotency keys: truncated entry " + std::to_string(i));
    }
    entries.emplace_back(std::string(key), InputAck{seq, static_cast<int64_t>(tick)});
  }
  if (d.remaining() != 0) return Status::Corruption("idempotency keys: trailing bytes");
  Clear();
  for (auto& [k, a] : entries) Record(k, a);
  return Status::Ok();
}

}  // namespace sail::storage
