// PrototypeStore: the primitive prototypes (microclusters) of a regressor, as
// fixed-stride records in an Arena ("prototypes.arena" of a model directory).
//
// Record layout (little-endian, stride = RoundUp(16 + 4·x_dim + 4·y_dim +
// payload_bytes, 16)):
//   [0,8)   uint64 count      samples averaged into this prototype
//   [8,12)  uint32 leaf       owning leaf (IHDR format ≤ 3); 0 in a version-4
//                             IHDR model (its leaves are in owners.arena,
//                             IhdrRegressor::LeafOf) and for brute force
//   [12,16) float  drift      IHDR (v3): how far x̄ moved since its placement
//                             was last checked (0 in older files and for nn)
//   [16, 16+4x)        float x̄
//   [.., +4y)          float ȳ
//   [.., +payload)     payload bytes (the owner's)
// Ids are record indices: dense and never reused or renumbered.
#ifndef SAIL_ENGINE_IHDR_PROTOTYPE_STORE_H_
#define SAIL_ENGINE_IHDR_PROTOTYPE_STORE_H_

#include <cstring>
#include <memory>
#include <span>

#include "engine/amnesic.h"
#include "engine/ihdr/arena.h"
#include "engine/regressor.h"
#include "util/hash.h"

namespace sail::engine::ihdr {

class PrototypeStore {
 public:
  static constexpr uint32_t kHeaderBytes = 16;
  static uint32_t StrideFor(const RegressorShape& s) {
    const uint64_t raw = kHeaderBytes + 4ull * s.x_dim + 4ull * s.y_dim + s.payload_bytes;
    return static_cast<uint32_t>((raw + 15) / 16 * 16);
  }

  PrototypeStore(const RegressorShape& shape, std::unique_ptr<Arena> arena)
      : shape_(shape), arena_(std::move(arena)) {}

  Arena& arena() noexcept { return *arena_; }
  const Arena& arena() const noexcept { return *arena_; }
  uint64_t size() const noexcept { return arena_->size(); }

  const float* x(uint64_t id) const noexcept { return F(arena_->record(id)); }
  const float* y(uint64_t id) const noexcept { return F(arena_->record(id)) + shape_.x_dim; }
  uint64_t count(uint64_t id) const noexcept { uint64_t c; std::memcpy(&c, arena_->record(id), 8); return c; }
  uint32_t leaf(uint64_t id) const noexcept { uint32_t l; std::memcpy(&l, arena_->record(id) + 8, 4); return l; }
  void set_leaf(uint64_t id, uint32_t l) noexcept { std::memcpy(arena_->mutable_record(id) + 8, &l, 4); }
  float drift(uint64_t id) const noexcept { float d; std::memcpy(&d, arena_->record(id) + 12, 4); return d; }
  void set_drift(uint64_t id, float d) noexcept { std::memcpy(arena_->mutable_record(id) + 12, &d, 4); }
  // Writable payload; marks the record changed (the owner writes later).
  std::span<std::byte> payload(uint64_t id) noexcept {
    return {arena_->mutable_record(id) + PayloadOffset(), shape_.payload_bytes};
  }

  // Appends a prototype x̄ = x, ȳ = y, count 1, zero payload.
  StatusOr<uint32_t> Create(std::span<const float> xs, std::span<const float> ys, uint32_t leaf_id) {
    if (arena_->size() >= kNoPrototype) return Status::OutOfRange("prototype ids exhausted");
    SAIL_ASSIGN_OR_RETURN(uint64_t id, arena_->Append());
    std::byte* r = arena_->mutable_record(id);
    const uint64_t one = 1;
    std::memcpy(r, &one, 8);
    std::memcpy(r + 8, &leaf_id, 4);
    std::memcpy(r + kHeaderBytes, xs.data(), xs.size_bytes());
    if (!ys.empty()) std::memcpy(r + kHeaderBytes + xs.size_bytes(), ys.data(), ys.size_bytes());
    return static_cast<uint32_t>(id);
  }

  // Amnesic update of x̄ and ȳ with the count-th weights (count incremented).
  void Update(uint32_t id, std::span<const float> xs, std::span<const float> ys, const AmnesicParams& p) {
    std::byte* r = arena_->mutable_record(id);
    uint64_t n;
    std::memcpy(&n, r, 8);
    ++n;
    std::memcpy(r, &n, 8);
    const AmnesicWeights w = AmnesicWeightsFor(n, p);
    const float wo = static_cast<float>(w.w_old), wn = static_cast<float>(w.w_new);
    float* xm = F(r);
    for (uint32_t i = 0; i < shape_.x_dim; ++i) xm[i] = wo * xm[i] + wn * xs[i];
    float* ym = xm + shape_.x_dim;
    for (uint32_t i = 0; i < shape_.y_dim; ++i) ym[i] = wo * ym[i] + wn * ys[i];
  }

  // Hashes every record's bytes in id order, through the arena's chunk
  // checksums (Arena::HashContent: only chunks written since the last hash
  // are read again).
  void HashState(Hasher& h) const { arena_->HashContent(h); }

 private:
  static float* F(std::byte* r) noexcept { return reinterpret_cast<float*>(r + kHeaderBytes); }
  static const float* F(const std::byte* r) noexcept { return reinterpret_cast<const float*>(r + kHeaderBytes); }
  size_t PayloadOffset() const noexcept { return kHeaderBytes + 4ull * (shape_.x_dim + shape_.y_dim); }

  RegressorShape shape_;
  std::unique_ptr<Arena> arena_;
};

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_PROTOTYPE_STORE_H_
