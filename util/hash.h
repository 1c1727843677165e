// Hashing and checksums, on libxxhash (XXH3-64).
//
// Hasher: an incremental 64-bit hash for state_hash. Feed it learned state in a
// fixed, documented order; equal inputs in equal order give equal hashes on every
// build and machine (XXH3 is specified bit-exactly; we hash little-endian bytes).
// Checksum64(): the checksum used by every on-disk and on-wire format.
//
// Thread-safety: a Hasher is not shared between threads; Checksum64 is pure.
#ifndef SAIL_UTIL_HASH_H_
#define SAIL_UTIL_HASH_H_

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>

namespace sail {

uint64_t Checksum64(const void* data, size_t size) noexcept;

class Hasher {
 public:
  Hasher();
  ~Hasher();
  Hasher(const Hasher&) = delete;
  Hasher& operator=(const Hasher&) = delete;

  void Update(const void* data, size_t size) noexcept;
  void UpdateU64(uint64_t v) noexcept { Update(&v, sizeof v); }
  void UpdateI64(int64_t v) noexcept { Update(&v, sizeof v); }
  void UpdateF32(std::span<const float> v) noexcept { Update(v.data(), v.size_bytes()); }
  void UpdateF64(double v) noexcept { Update(&v, sizeof v); }
  void UpdateString(std::string_view s) noexcept { UpdateU64(s.size()); Update(s.data(), s.size()); }
  uint64_t Digest() const noexcept;

 private:
  void* state_;  // XXH3_state_t*, owned
};

// 16 lowercase hex digits.
std::string HexU64(uint64_t v);

}  // namespace sail

#endif  // SAIL_UTIL_HASH_H_
