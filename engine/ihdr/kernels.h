// Small dense kernels on float32 records (Eigen maps over arena memory; no
// allocation). Internal to engine/ihdr.
#ifndef SAIL_ENGINE_IHDR_KERNELS_H_
#define SAIL_ENGINE_IHDR_KERNELS_H_

#include <Eigen/Core>
#include <cstdint>

namespace sail::engine::ihdr {

using ConstVecMap = Eigen::Map<const Eigen::VectorXf>;
using VecMap = Eigen::Map<Eigen::VectorXf>;

inline float SquaredDistance(const float* a, const float* b, uint32_t n) noexcept {
  return (ConstVecMap(a, n) - ConstVecMap(b, n)).squaredNorm();
}
// The squared distance, summed in blocks of 64; returns early, with a partial
// sum > bound, once the sum exceeds bound (the terms are ≥ 0, so the full sum
// would too). With bound = +inf it is the full distance.
inline float SquaredDistanceBounded(const float* a, const float* b, uint32_t n, float bound) noexcept {
  using Block = Eigen::Map<const Eigen::Matrix<float, 64, 1>>;
  float s = 0;
  uint32_t i = 0;
  for (; i + 64 <= n; i += 64) {
    s += (Block(a + i) - Block(b + i)).squaredNorm();
    if (s > bound) return s;
  }
  if (i < n) s += (ConstVecMap(a + i, n - i) - ConstVecMap(b + i, n - i)).squaredNorm();
  return s;
}
inline float Dot(const float* a, const float* b, uint32_t n) noexcept {
  return ConstVecMap(a, n).dot(ConstVecMap(b, n));
}

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_KERNELS_H_
