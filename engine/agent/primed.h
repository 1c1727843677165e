// The list of primed contexts a prototype carries (its regressor payload).
//
// Payload layout (little-endian host floats, docs/agent.md "Primed contexts"):
//   [0,4)  uint32 used        entries in use (0..capacity)
//   [4,8)  uint32 next_stamp  stamp the next born entry gets (never reused)
//   then `capacity` entries of entry_bytes() each:
//     [0,4)   uint32 stamp    identity of this occupant of the slot
//     [4,8)   uint32 visits   times the entry was learned (deferred writes)
//     [8,12)  uint32 n        PUQ update count (eq. 13's n), saturating
//     [12,16) float  value    primed value v
//     [16, 16+4K)             float primed action a_p (K effectors)
//     [.., +4S)               float primed sensation x_p (S = blocks × frame_dim)
// A new prototype's payload is all zeros = an empty list.
//
// Thread-safety: a view over someone else's bytes; no state of its own.
#ifndef SAIL_ENGINE_AGENT_PRIMED_H_
#define SAIL_ENGINE_AGENT_PRIMED_H_

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>

namespace sail::engine {

struct PrimedLayout {
  int effectors = 4;      // K
  int sensation_dim = 0;  // S
  int capacity = 3;
  static constexpr size_t kHeaderBytes = 8;
  static constexpr size_t kEntryHeaderBytes = 16;
  size_t entry_bytes() const noexcept {
    return kEntryHeaderBytes + 4u * static_cast<size_t>(effectors + sensation_dim);
  }
  size_t payload_bytes() const noexcept {
    return kHeaderBytes + static_cast<size_t>(capacity) * entry_bytes();
  }
};

// One entry, addressed inside a payload. Valid while the payload span is.
class PrimedEntry {
 public:
  PrimedEntry(std::byte* p, const PrimedLayout& l) noexcept : p_(p), l_(&l) {}
  uint32_t stamp() const noexcept { return U32(0); }
  uint32_t visits() const noexcept { return U32(4); }
  uint32_t n() const noexcept { return U32(8); }
  float value() const noexcept { float v; std::memcpy(&v, p_ + 12, 4); return v; }
  void set_stamp(uint32_t v) noexcept { std::memcpy(p_, &v, 4); }
  void set_visits(uint32_t v) noexcept { std::memcpy(p_ + 4, &v, 4); }
  void set_n(uint32_t v) noexcept { std::memcpy(p_ + 8, &v, 4); }
  void set_value(float v) noexcept { std::memcpy(p_ + 12, &v, 4); }
  // The payload sits 4-byte aligned in every regressor record (docs/ihdr.md).
  std::span<float> action() const noexcept {
    return {reinterpret_cast<float*>(p_ + PrimedLayout::kEntryHeaderBytes),
            static_cast<size_t>(l_->effectors)};
  }
  std::span<float> sensation() const noexcept {
    return {reinterpret_cast<float*>(p_ + PrimedLayout::kEntryHeaderBytes) + l_->effectors,
            static_cast<size_t>(l_->sensation_dim)};
  }

 private:
  uint32_t U32(size_t off) const noexcept { uint32_t v; std::memcpy(&v, p_ + off, 4); return v; }
  std::byte* p_;
  const PrimedLayout* l_;
};

// A prototype's list. REQUIRES: payload.size() >= layout.payload_bytes().
class PrimedList {
 public:
  PrimedList(std::span<std::byte> payload, const PrimedLayout& layout) noexcept
      : p_(payload.data()), l_(&layout) {}

  int size() const noexcept {
    uint32_t u; std::memcpy(&u, p_, 4);
    return static_cast<int>(u > static_cast<uint32_t>(l_->capacity) ? l_->capacity : u);
  }
  PrimedEntry at(int slot) const noexcept {
    return PrimedEntry(p_ + PrimedLayout::kHeaderBytes + static_cast<size_t>(slot) * l_->entry_bytes(), *l_);
  }
  // The slot whose primed action is nearest (Euclidean) to `action`, and that
  // distance; slot -1 when the list is empty. Ties go to the lowest slot.
  std::pair<int, double> Nearest(std::span<const float> action) const noexcept;

  // A new entry (stamp assigned, visits = n = 1) with the given contents. When
  // the list is full the slot with the fewest visits (lowest slot on ties) is
  // reused: its old occupant is forgotten (its stamp no longer matches).
  int Add(std::span<const float> action, float value, std::span<const float> sensation) noexcept;

 private:
  std::byte* p_;
  const PrimedLayout* l_;
};

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AGENT_PRIMED_H_
