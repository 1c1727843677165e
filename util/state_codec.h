// StateWriter / StateReader: a tiny little-endian byte codec for the
// in-memory (non-file) state of the agent and its front end, which the
// daemon stores as a snapshot's app_meta (docs/storage.md §9).
//
// Values are written in a fixed order by each component's SaveState and read
// back in the same order by its LoadState; there are no tags, so each
// component's layout is versioned by the enclosing blob's version number.
// Floating-point values are stored as their exact bit patterns, so a round
// trip is bit-identical (NaNs and signed zeros included).
//
// Thread-safety: none; one object per thread. Failure: a reader that runs out
// of bytes returns false from every further Get* and ok() becomes false; it
// never reads past the end.
#ifndef SAIL_UTIL_STATE_CODEC_H_
#define SAIL_UTIL_STATE_CODEC_H_

#include <bit>
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>

namespace sail {

class StateWriter {
 public:
  void PutU64(uint64_t v) {
    char b[8];
    for (int i = 0; i < 8; ++i) b[i] = static_cast<char>(v >> (8 * i));
    buf_.append(b, 8);
  }
  void PutU32(uint32_t v) {
    char b[4];
    for (int i = 0; i < 4; ++i) b[i] = static_cast<char>(v >> (8 * i));
    buf_.append(b, 4);
  }
  void PutI64(int64_t v) { PutU64(static_cast<uint64_t>(v)); }
  void PutBool(bool v) { buf_.push_back(v ? '\1' : '\0'); }
  void PutF64(double v) { PutU64(std::bit_cast<uint64_t>(v)); }
  void PutF32(float v) { PutU32(std::bit_cast<uint32_t>(v)); }
  // A length (u64) followed by the values.
  void PutF32s(std::span<const float> v) {
    PutU64(v.size());
    for (float f : v) PutF32(f);
  }
  void PutF64s(std::span<const double> v) {
    PutU64(v.size());
    for (double d : v) PutF64(d);
  }
  void PutBytes(std::string_view s) {
    PutU64(s.size());
    buf_.append(s);
  }

  const std::string& data() const noexcept { return buf_; }
  std::string Release() noexcept { return std::move(buf_); }

 private:
  std::string buf_;
};

class StateReader {
 public:
  // `data` must outlive the reader.
  explicit StateReader(std::string_view data) noexcept : p_(data) {}

  bool GetU64(uint64_t* v) noexcept {
    if (!Need(8)) return false;
    uint64_t r = 0;
    for (int i = 0; i < 8; ++i) r |= static_cast<uint64_t>(static_cast<unsigned char>(p_[i])) << (8 * i);
    p_.remove_prefix(8);
    *v = r;
    return true;
  }
  bool GetU32(uint32_t* v) noexcept {
    if (!Need(4)) return false;
    uint32_t r = 0;
    for (int i = 0; i < 4; ++i) r |= static_cast<uint32_t>(static_cast<unsigned char>(p_[i])) << (8 * i);
    p_.remove_prefix(4);
    *v = r;
    return true;
  }
  bool GetI64(int64_t* v) noexcept {
    uint64_t u;
    if (!GetU64(&u)) return false;
    *v = static_cast<int64_t>(u);
    return true;
  }
  // Only 0 and 1 are booleans; anything else marks the reader failed.
  bool GetBool(bool* v) noexcept {
    if (!Need(1)) return false;
    const char c = p_[0];
    if (c != '\0' && c != '\1') return Fail();
    p_.remove_prefix(1);
    *v = c == '\1';
    return true;
  }
  bool GetF64(double* v) noexcept {
    uint64_t u;
    if (!GetU64(&u)) return false;
    *v = std::bit_cast<double>(u);
    return true;
  }
  bool GetF32(float* v) noexcept {
    uint32_t u;
    if (!GetU32(&u)) return false;
    *v = std::bit_cast<float>(u);
    return true;
  }
  // Reads a length-prefixed array whose length must equal out.size().
  bool GetF32s(std::span<float> out) noexcept {
    uint64_t n;
    if (!GetU64(&n)) return false;
    if (n != out.size()) return Fail();
    for (float& f : out) {
      if (!GetF32(&f)) return false;
    }
    return true;
  }
  bool GetF64s(std::span<double> out) noexcept {
    uint64_t n;
    if (!GetU64(&n)) return false;
    if (n != out.size()) return Fail();
    for (double& d : out) {
      if (!GetF64(&d)) return false;
    }
    return true;
  }
  bool GetBytes(std::string* out) {
    uint64_t n;
    if (!GetU64(&n)) return false;
    if (!Need(n)) return false;
    out->assign(p_.data(), static_cast<size_t>(n));
    p_.remove_prefix(static_cast<size_t>(n));
    return true;
  }

  bool ok() const noexcept { return ok_; }
  size_t remaining() const noexcept { return p_.size(); }
  // Marks the reader failed (a value read was out of range); returns false.
  bool Fail() noexcept {
    ok_ = false;
    p_ = {};
    return false;
  }

 private:
  bool Need(uint64_t n) noexcept {
    if (!ok_ || p_.size() < n) return Fail();
    return true;
  }
  std::string_view p_;
  bool ok_ = true;
};

}  // namespace sail

#endif  // SAIL_UTIL_STATE_CODEC_H_
