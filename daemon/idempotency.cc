#include "daemon/idempotency.h"

#include "util/hash.h"
#include "util/state_codec.h"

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

namespace {
constexpr uint32_t kKeysVersion = 1;
}  // namespace

std::string IdempotencyKeys::Encode() const {
  StateWriter w;
  w.PutU32(kKeysVersion);
  w.PutU64(order_.size());
  for (const std::string& k : order_) {
    w.PutBytes(k);
    w.PutU64(map_.at(k));
  }
  std::string out = w.Release();
  StateWriter c;
  c.PutU64(Checksum64(out.data(), out.size()));
  out += c.data();
  return out;
}

Status IdempotencyKeys::Decode(std::string_view blob) {
  if (blob.size() < 8 + 4 + 8) return Status::Corruption("idempotency keys: blob too short");
  const std::string_view body = blob.substr(0, blob.size() - 8);
  StateReader tail(blob.substr(blob.size() - 8));
  uint64_t sum = 0;
  tail.GetU64(&sum);
  if (sum != Checksum64(body.data(), body.size())) return Status::Corruption("idempotency keys: bad checksum");
  StateReader r(body);
  uint32_t version = 0;
  uint64_t n = 0;
  if (!r.GetU32(&version) || version != kKeysVersion) return Status::Corruption("idempotency keys: unknown version");
  if (!r.GetU64(&n) || n > body.size()) return Status::Corruption("idempotency keys: bad count");
  IdempotencyKeys fresh(capacity_);
  for (uint64_t i = 0; i < n; ++i) {
    std::string k;
    uint64_t t = 0;
    if (!r.GetBytes(&k) || !r.GetU64(&t)) return Status::Corruption("idempotency keys: truncated entry");
    if (fresh.Find(k)) return Status::Corruption("idempotency keys: duplicate key");
    fresh.Insert(k, t);
  }
  if (!r.ok() || r.remaining() != 0) return Status::Corruption("idempotency keys: trailing bytes");
  map_ = std::move(fresh.map_);
  order_ = std::move(fresh.order_);
  return Status::Ok();
}

}  // namespace sail::daemon
