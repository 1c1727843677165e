#include "engine/ihdr/row_sketch.h"

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <new>

#include "engine/ihdr/prototype_store.h"

namespace sail::engine::ihdr {
namespace {

using RowMajorF = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Rounding allowances (docs/ihdr.md, "Session 18"). A float dot product of
// length n errs by at most γ_n·Σ|aᵢbᵢ| ≤ γ_n·‖v‖ for a unit basis row
// (Cauchy–Schwarz; γ_n = n·u/(1 − n·u), u = 2⁻²⁴), whatever the summation
// order, so GEMV and blocked GEMM alike; a kDims-vector of them errs by
// √kDims·γ_n·‖v‖, 1.8e-4·‖v‖ at n = 540. kGemvRelPer540 allows about twice
// that per 540 of x_dim (the +1 covers the rounding of v = x − μ itself), for
// the query and the row alike. kBasisSlack covers the float basis's loss of
// orthonormality (‖P̂‖₂ ≤ 1 + √kDims·u ≈ 1 + 3.3e-7). The scans'
// SquaredDistanceBounded adds blocks of 64 one after another, so its relative
// error is at most about (64 + n/64 + 8)·u: DistanceSlack. Denormals void the
// relative bounds; the absolute terms (kAbsPerDim per dimension) cover them.
constexpr double kGemvRelPer540 = 4.0e-4;
constexpr double kBasisSlack = 1.0e-5;
constexpr double kAbsPerDim = 0x1p-144;
double DistanceSlack(uint32_t n) { return 2.0e-4 + (n / 64.0 + 80.0) * 0x1p-23; }
constexpr uint32_t kOversample = 9;   // randomized range finder: kDims + 9 columns
// One: a second gave 0.868 of speech's variance instead of 0.866 and one more
// skipped row in 218, for 2 ms more in the one-off step (docs/ihdr.md).
constexpr int kPowerIterations = 1;
constexpr uint32_t kBlockRows = 256;  // SketchRows' GEMM block

// splitmix64: a fixed, portable sequence (std:: distributions are not), so the
// basis is the same on every build. The basis only changes what is pruned.
uint64_t SplitMix(uint64_t& s) {
  uint64_t z = (s += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// Selects the sketch coordinates of a row (its last float is the norm).
struct alignas(64) Mask {
  float m[RowSketch::kStride];
};
constexpr Mask MakeMask() {
  Mask k{};
  for (uint32_t i = 0; i < RowSketch::kStride; ++i) k.m[i] = i < RowSketch::kDims ? 1.0f : 0.0f;
  return k;
}
constexpr Mask kMask = MakeMask();

}  // namespace

void RowSketch::Deleter::operator()(float* p) const noexcept { std::free(p); }

RowSketch::RowSketch(uint32_t x_dim, bool enabled)
    : x_dim_(x_dim),
      enabled_(enabled && x_dim >= kMinDim),
      tau_per_norm_(kGemvRelPer540 * (x_dim + 1.0) / 540.0),
      keep_(1.0 - DistanceSlack(x_dim)),
      abs_(kAbsPerDim * x_dim) {}

RowSketch::~RowSketch() = default;

uint64_t RowSketch::bytes() const noexcept {
  return chunks_.size() * kChunkRows * kStride * 4 +
         4ull * (basis_.capacity() + mean_.capacity() + scratch_.capacity() + centred_.capacity());
}

float RowSketch::LowerBound(const float* s) const noexcept {
  using V = Eigen::Map<const Eigen::Array<float, kStride, 1>>;
  const float d2 = ((V(s) - V(query_)) * V(kMask.m)).square().sum();
  // In double from here: no overflow of the square, and an inf or NaN sketch
  // distance or norm gives 0 (nothing is known).
  const double tau = tau_per_norm_ * (static_cast<double>(query_norm_) + s[kDims]) + abs_;
  const double lb = std::sqrt(static_cast<double>(d2)) * (1.0 - kBasisSlack) - tau;
  if (!(lb > 0.0) || !std::isfinite(lb)) return 0.0f;
  const double sq = lb * lb * keep_ - abs_;
  if (!(sq > 0.0)) return 0.0f;
  // Beyond FLT_MAX the scan's own distance is +inf, which no bound accepts.
  return sq >= std::numeric_limits<float>::max() ? std::numeric_limits<float>::max() : static_cast<float>(sq);
}

void RowSketch::CatchUp(const PrototypeStore& store) {
  if (!enabled_) return;
  const uint64_t n = store.size();
  if (!ready_) {
    if (n < kMinRows) return;
    MakeBasis(store);
    query_ok_ = false;
    if (!(captured_ >= kMinCaptured)) {  // NaN rows give a NaN share: off as well
      enabled_ = false;
      basis_ = {};
      mean_ = {};
      scratch_ = {};
      return;
    }
    ready_ = true;
    centred_.resize(x_dim_);
  }
  if (rows_ < n) SketchRows(store, rows_, n);
}

void RowSketch::MakeBasis(const PrototypeStore& store) {
  const uint32_t X = x_dim_;
  // Always the first kMinRows rows, so that a tree grown in one process and
  // one reopened get the same basis (up to in-place updates of those rows).
  const uint64_t n = kMinRows;
  Eigen::VectorXd mu = Eigen::VectorXd::Zero(X);
  for (uint64_t i = 0; i < n; ++i) mu += Eigen::Map<const Eigen::VectorXf>(store.x(i), X).cast<double>();
  mu /= static_cast<double>(n);
  mean_.resize(X);
  Eigen::Map<Eigen::VectorXf>(mean_.data(), X) = mu.cast<float>();
  const Eigen::Map<const Eigen::RowVectorXf> m(mean_.data(), X);
  // The centred rows D are visited in blocks of kBlockRows (the one scratch
  // block SketchRows uses next), not copied whole: a fresh 2.2 MB matrix cost
  // ~6 ms of page faults here, on the learning thread (a growing tree's one
  // tick; the agent's l1 trees grow in step and cross kMinRows together).
  scratch_.resize(size_t{X} * kBlockRows);
  auto for_blocks = [&](auto&& f) {
    for (uint64_t b = 0; b < n; b += kBlockRows) {
      const uint32_t nb = static_cast<uint32_t>(std::min<uint64_t>(kBlockRows, n - b));
      Eigen::Map<RowMajorF> C(scratch_.data(), nb, X);
      for (uint32_t j = 0; j < nb; ++j) C.row(j) = Eigen::Map<const Eigen::RowVectorXf>(store.x(b + j), X) - m;
      f(C);
    }
  };
  // Randomized subspace iteration (Halko, Martinsson & Tropp 2011, alg. 4.4:
  // the range finder and kPowerIterations power iterations, 1 + that many
  // products with DᵀD): a few passes over the rows instead of an eigensolver
  // on X × X, so the one-off cost stays a few milliseconds.
  const uint32_t l = std::min<uint32_t>(kDims + kOversample, X);
  Eigen::MatrixXf Q(X, l), Y(X, l);
  uint64_t seed = 0x5a11'5ce7'c400'0001ull;
  for (uint32_t j = 0; j < l; ++j)
    for (uint32_t i = 0; i < X; ++i) Q(i, j) = static_cast<float>(static_cast<double>(SplitMix(seed) >> 11) * 0x1p-53 * 2.0 - 1.0);
  for (int it = 0; it <= kPowerIterations; ++it) {
    Y.setZero();
    for_blocks([&](const Eigen::Map<RowMajorF>& C) { Y.noalias() += C.transpose() * (C * Q); });
    Eigen::HouseholderQR<Eigen::MatrixXf> qr(Y);
    Q = qr.householderQ() * Eigen::MatrixXf::Identity(X, l);
  }
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(l, l);
  double total = 0;
  for_blocks([&](const Eigen::Map<RowMajorF>& C) {
    const Eigen::MatrixXd B = (C * Q).cast<double>();
    G.noalias() += B.transpose() * B;
    total += static_cast<double>(C.squaredNorm());
  });
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(G);
  captured_ = total > 0 ? es.eigenvalues().tail(kDims).sum() / total : 0.0;
  // Eigenvalues ascend: the leading directions are the last columns.
  const Eigen::MatrixXd lead = Q.cast<double>() * es.eigenvectors().rightCols(kDims).rowwise().reverse();
  // Orthonormal in double before rounding to float: the lower bound rests on it.
  Eigen::HouseholderQR<Eigen::MatrixXd> qr(lead);
  const Eigen::MatrixXd P = qr.householderQ() * Eigen::MatrixXd::Identity(X, kDims);
  basis_.resize(size_t{kDims} * X);
  Eigen::Map<RowMajorF>(basis_.data(), kDims, X) = P.transpose().cast<float>();
}

void RowSketch::AddChunk() {
  void* p = std::aligned_alloc(64, kChunkRows * kStride * sizeof(float));
  if (p == nullptr) throw std::bad_alloc();
  chunks_.emplace_back(static_cast<float*>(p));
}

void RowSketch::SketchRows(const PrototypeStore& store, uint64_t begin, uint64_t end) {
  const uint32_t X = x_dim_;
  while (chunks_.size() * kChunkRows < end) AddChunk();
  scratch_.resize(size_t{X} * kBlockRows);
  // Rows × basisᵀ (nb × X times X × kDims): the long side as the GEMM's rows.
  const Eigen::Map<const RowMajorF> P(basis_.data(), kDims, X);
  const Eigen::Map<const Eigen::RowVectorXf> m(mean_.data(), X);
  Eigen::MatrixXf S(kBlockRows, kDims);
  for (uint64_t b = begin; b < end; b += kBlockRows) {
    const uint32_t nb = static_cast<uint32_t>(std::min<uint64_t>(kBlockRows, end - b));
    Eigen::Map<RowMajorF> C(scratch_.data(), nb, X);
    for (uint32_t j = 0; j < nb; ++j) C.row(j) = Eigen::Map<const Eigen::RowVectorXf>(store.x(b + j), X) - m;
    S.topRows(nb).noalias() = C * P.transpose();
    for (uint32_t j = 0; j < nb; ++j) {
      float* r = MutableRow(b + j);
      Eigen::Map<Eigen::RowVectorXf>(r, kDims) = S.row(j);
      r[kDims] = C.row(j).norm();
    }
  }
  rows_ = end;
  // An open sketches every row at once; a growing tree needs no block again.
  scratch_ = {};
}

void RowSketch::SketchOne(const float* x, float* out) {
  // No allocation: it runs on every uncached search (the agent's tick too).
  const uint32_t X = x_dim_;
  const Eigen::Map<const RowMajorF> P(basis_.data(), kDims, X);
  Eigen::Map<Eigen::VectorXf> v(centred_.data(), X);
  v = Eigen::Map<const Eigen::VectorXf>(x, X) - Eigen::Map<const Eigen::VectorXf>(mean_.data(), X);
  Eigen::Map<Eigen::VectorXf>(out, kDims).noalias() = P * v;
  out[kDims] = v.norm();
}

void RowSketch::Resketch(uint32_t id, const float* x) {
  if (id < rows_) SketchOne(x, MutableRow(id));
}

void RowSketch::AppendQueryAsRow(const PrototypeStore& store, uint32_t id) {
  if (!query_ok_ || id != rows_ || id >= store.size()) return;
  if (chunks_.size() * kChunkRows <= id) AddChunk();
  float* r = MutableRow(id);
  std::copy(query_, query_ + kDims, r);
  r[kDims] = query_norm_;
  rows_ = id + 1;
}

void RowSketch::Query(const float* x) {
  query_ok_ = false;
  if (!ready_) return;
  SketchOne(x, query_);
  query_norm_ = query_[kDims];
  query_[kDims] = 0.0f;
  bool finite = std::isfinite(query_norm_);
  for (uint32_t i = 0; i < kDims && finite; ++i) finite = std::isfinite(query_[i]);
  query_ok_ = finite;
}

}  // namespace sail::engine::ihdr
