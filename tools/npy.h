// Reading and writing .npy arrays as sail-ihdr uses them: little-endian
// float32, C order, 2-D (one row per sample). Anything else is rejected with a
// message naming what is wrong (dtype, order, shape, size, non-finite row).
#ifndef SAIL_TOOLS_NPY_H_
#define SAIL_TOOLS_NPY_H_

#include <cstdint>
#include <string>
#include <vector>

#include "util/status.h"

namespace sail::tools {

struct Matrix {
  uint64_t rows = 0;
  uint64_t cols = 0;
  std::vector<float> data;  // rows × cols, row-major
  const float* row(uint64_t r) const { return data.data() + r * cols; }
};

// Parses a .npy file. Errors: kNotFound (no file), kInvalidArgument (not a
// 2-D little-endian float32 C-order array, truncated, or a row holding NaN/Inf).
StatusOr<Matrix> ReadNpy(const std::string& path);
Status WriteNpy(const std::string& path, const Matrix& m);

}  // namespace sail::tools

#endif  // SAIL_TOOLS_NPY_H_
