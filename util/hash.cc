#include "util/hash.h"

#include <xxhash.h>

#include <cstdio>
#include <new>

namespace sail {

uint64_t Checksum64(const void* data, size_t size) noexcept { return XXH3_64bits(data, size); }

Hasher::Hasher() : state_(XXH3_createState()) {
  if (state_ == nullptr) throw std::bad_alloc();
  XXH3_64bits_reset(static_cast<XXH3_state_t*>(state_));
}

Hasher::~Hasher() { XXH3_freeState(static_cast<XXH3_state_t*>(state_)); }

void Hasher::Update(const void* data, size_t size) noexcept {
  XXH3_64bits_update(static_cast<XXH3_state_t*>(state_), data, size);
}

uint64_t Hasher::Digest() const noexcept { return XXH3_64bits_digest(static_cast<XXH3_state_t*>(state_)); }

std::string HexU64(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return std::string(buf, 16);
}

}  // namespace sail
