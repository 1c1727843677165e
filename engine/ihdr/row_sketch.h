// RowSketch: a derived, in-memory lower-bound index over the x̄ rows of a
// PrototypeStore, so that a bounded nearest-prototype scan can skip rows
// without reading them (docs/ihdr.md, "Row sketches").
//
// A sketch of a row p is s_p = P·(p − μ), kDims floats, where P is an
// orthonormal kDims × x_dim basis (the leading principal directions of the
// first kMinRows rows, found once by randomized subspace iteration, when the
// store first holds them or at open) and μ their mean;
// ‖p − μ‖ is kept beside it. Because P is orthonormal, ‖s_x − s_p‖ ≤ ‖x − p‖,
// so a row whose sketch distance, less a rounding allowance, already exceeds
// the bound cannot be strictly nearer than the bound. Prunes() applies that
// test conservatively (float rounding of the sketches, the basis and the
// caller's own squared distance are all allowed for), so a scan that skips the
// rows it prunes gives exactly the answer, bit for bit, that it gives without
// them: the sketch changes no answer and no state. It is not persisted and not
// part of the state hash; it is rebuilt from the rows after every open.
//
// What the sketch saves is memory traffic: 128 bytes per row read instead of
// the first kilobytes of a 540-float row, which at 1e6 prototypes come from
// DRAM. The basis only decides how much is pruned, never what is answered.
//
// Thread-safety: none; owned by one regressor and used on its thread.
// Failure: allocation failure throws std::bad_alloc (as the regressor's
// scratch vectors do); nothing else fails. Non-finite rows or queries only
// make the sketch prune less (or switch it off), never wrongly.
// Memory: 128 bytes per row plus the basis (kDims × x_dim floats), in chunks
// (no reallocation copies as the store grows).
#ifndef SAIL_ENGINE_IHDR_ROW_SKETCH_H_
#define SAIL_ENGINE_IHDR_ROW_SKETCH_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace sail::engine::ihdr {

class PrototypeStore;

class RowSketch {
 public:
  static constexpr uint32_t kDims = 31;         // sketch coordinates per row
  static constexpr uint32_t kStride = 32;       // floats per row: the sketch, then ‖p − μ‖
  static constexpr uint64_t kMinRows = 1024;    // the basis is made from the first this many rows
  static constexpr uint32_t kMinDim = 128;      // x_dim below this: the sketch stays off
  // The basis must capture at least this share of the basis rows' variance,
  // else the sketch switches itself off for the life of the object: on data
  // with no dominant directions (the synthetic benchmark: 31 of 540 isotropic
  // dimensions) it would skip nothing and cost a GEMV and a sketch read per
  // row. Speech contexts: 0.87.
  static constexpr double kMinCaptured = 0.5;

  // x_dim: the store's. enabled = false (or x_dim < kMinDim, or a basis
  // below kMinCaptured): never ready, Prunes() is always false.
  RowSketch(uint32_t x_dim, bool enabled);
  ~RowSketch();
  RowSketch(const RowSketch&) = delete;
  RowSketch& operator=(const RowSketch&) = delete;

  // True once there is a basis (the store reached kMinRows rows) that
  // captures at least kMinCaptured of the variance.
  bool ready() const noexcept { return ready_; }
  // The share of the basis rows' variance the basis captures (0 before it is
  // made); for benchmarks and tests.
  double captured() const noexcept { return captured_; }
  // Rows sketched so far (ids [0, rows())).
  uint64_t rows() const noexcept { return rows_; }
  // Heap bytes held (rows, basis, mean and scratch).
  uint64_t bytes() const noexcept;

  // Brings the sketch up to store.size() rows: makes the basis when the store
  // first has kMinRows rows, then sketches every row not yet sketched. Cheap
  // when nothing is new. Invalidates the query sketch when it makes the basis.
  void CatchUp(const PrototypeStore& store);
  // Re-sketches row id after its x̄ changed in place (id < rows(); a no-op
  // otherwise, the next CatchUp sketches it).
  void Resketch(uint32_t id, const float* x);

  // Sketches row id, just appended with x̄ = the last Query's x, from the
  // query's sketch instead of a GEMV (any sketch within the rounding bound
  // serves). A no-op unless id == rows() < store.size() and the query is
  // valid; CatchUp sketches the row otherwise.
  void AppendQueryAsRow(const PrototypeStore& store, uint32_t id);
  // Sketches the query x (x_dim floats) for the Prunes calls that follow.
  // A non-finite x (or sketch) disables pruning until the next Query.
  void Query(const float* x);
  // True when row id's squared distance to the last Query's x, as the scans
  // compute it (SquaredDistanceBounded), is certainly > bound. False when not
  // ready, when id ≥ rows(), for a non-finite query, and for bound = +inf or
  // NaN. The query is the last Query's, unless has_query() is false (no
  // Query yet, a non-finite one, or a CatchUp that made the basis since).
  bool Prunes(uint32_t id, float bound) const noexcept { return LowerBoundOf(id) > bound; }
  // Conservative lower bound, in [0, FLT_MAX], of row id's squared distance
  // to the query as the scans compute it (0 when nothing is known: no query,
  // id ≥ rows(), a non-finite sketch). A scan skips a row only when this is
  // > its bound, which an inf or NaN bound never is.
  float LowerBoundOf(uint32_t id) const noexcept {
    if (!query_ok_ || id >= rows_) return 0.0f;
    return LowerBound(Row(id));
  }
  // True when the last Query can prune (ready, finite, not invalidated by a
  // CatchUp that made the basis).
  bool has_query() const noexcept { return query_ok_; }
  // Prefetches row id's sketch (a hint only).
  void Prefetch(uint32_t id) const noexcept {
    if (id < rows_) {
      __builtin_prefetch(Row(id));
      __builtin_prefetch(Row(id) + 16);
    }
  }

 private:
  static constexpr uint64_t kChunkRows = 16384;  // 2 MiB per chunk
  const float* Row(uint64_t id) const noexcept { return chunks_[id / kChunkRows].get() + (id % kChunkRows) * kStride; }
  float* MutableRow(uint64_t id) noexcept { return chunks_[id / kChunkRows].get() + (id % kChunkRows) * kStride; }
  float LowerBound(const float* s) const noexcept;
  void MakeBasis(const PrototypeStore& store);
  void AddChunk();
  void SketchRows(const PrototypeStore& store, uint64_t begin, uint64_t end);
  void SketchOne(const float* x, float* out);

  struct Deleter {
    void operator()(float* p) const noexcept;
  };
  const uint32_t x_dim_;
  bool enabled_;
  const double tau_per_norm_;  // LowerBound's allowances for this x_dim
  const double keep_;
  const double abs_;
  bool ready_ = false;
  double captured_ = 0;
  uint64_t rows_ = 0;
  std::vector<float> basis_;  // kDims × x_dim, row-major
  std::vector<float> mean_;   // x_dim
  std::vector<std::unique_ptr<float[], Deleter>> chunks_;
  alignas(64) float query_[kStride] = {};
  float query_norm_ = 0;
  bool query_ok_ = false;
  std::vector<float> scratch_;  // SketchRows' block of centred rows (freed after)
  std::vector<float> centred_;  // SketchOne's x − μ
};

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_ROW_SKETCH_H_
