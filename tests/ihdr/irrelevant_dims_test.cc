// Item 2 at a reduced size: 540-d inputs whose one-hot target (10 classes)
// depends on 10 dimensions while the other 530 carry noise of larger variance.
// Prequential (test-then-train). The full 20,000-sample figure comes from
// `sail-ihdr stream` / bench (docs/ihdr.md "Irrelevant dimensions").
#include <gtest/gtest.h>

#include <random>

#include "engine/ihdr/open_regressor.h"

namespace sail::engine::ihdr {
namespace {

struct Result {
  double error_all, error_late;
};

Result Prequential(RegressorKind kind, int n, int late) {
  RegressorOptions o;
  o.kind = kind;
  o.shape = {540, 10, 0};
  auto r = std::move(OpenRegressor(o)).value();
  std::mt19937_64 rng(42);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::uniform_int_distribution<int> pick(0, 9);
  int wrong = 0, wrong_late = 0;
  std::vector<float> x(540), y(10);
  for (int i = 0; i < n; ++i) {
    const int c = pick(rng);
    std::fill(y.begin(), y.end(), 0.0f);
    y[c] = 1.0f;
    // Relevant dims: 3·e_c + N(0, 0.5²) (variance ≈ 1.06 per dim over classes);
    // irrelevant dims: N(0, 2²) (variance 4).
    for (int k = 0; k < 10; ++k) x[k] = (k == c ? 3.0f : 0.0f) + 0.5f * g(rng);
    for (int k = 10; k < 540; ++k) x[k] = 2.0f * g(rng);
    const Retrieval got = r->Retrieve(x);
    int pred = -1;
    if (got.found()) pred = static_cast<int>(std::max_element(got.y_mean.begin(), got.y_mean.end()) - got.y_mean.begin());
    if (pred != c) {
      ++wrong;
      if (i >= n - late) ++wrong_late;
    }
    EXPECT_TRUE(r->Learn(x, y).ok());
  }
  return {wrong / static_cast<double>(n), wrong_late / static_cast<double>(late)};
}

TEST(IrrelevantDimensionsTest, IhdrErrorWellBelowNearestNeighbour) {
  const int n = 5000, late = 2000;
  const Result ihdr = Prequential(RegressorKind::kIhdr, n, late);
  const Result nn = Prequential(RegressorKind::kNearestNeighbor, n, late);
  std::printf("prequential error over %d samples: ihdr %.3f (last %d: %.3f), nn %.3f (last %d: %.3f)\n", n,
              ihdr.error_all, late, ihdr.error_late, nn.error_all, late, nn.error_late);
  EXPECT_GT(nn.error_late, 0.7);  // the noise dimensions defeat Euclidean matching
  EXPECT_LT(ihdr.error_late, nn.error_late - 0.2);
  EXPECT_LT(ihdr.error_all, nn.error_all);
}

}  // namespace
}  // namespace sail::engine::ihdr
