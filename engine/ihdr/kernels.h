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
inline float Dot(const float* a, const float* b, uint32_t n) noexcept {
  return ConstVecMap(a, n).dot(ConstVecMap(b, n));
}

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_KERNELS_H_
