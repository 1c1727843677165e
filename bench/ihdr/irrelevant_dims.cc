// ihdr_irrelevant_dims: item 2 of issue 3 at full size. 540-d inputs, a
// one-hot target of 10 classes fixed by 10 dimensions (3·e_c + N(0, 0.5²)),
// 530 dimensions of N(0, 2²) noise (larger variance). Prequential
// (test-then-train) error over --samples samples, IHDR vs brute-force NN, both
// with their defaults. Same generator and seed as
// tests/ihdr/irrelevant_dims_test.cc. Prints one JSON line per regressor.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <random>

#include "bench/ihdr/region_env.h"
#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/open_regressor.h"

namespace {
using sail::bench::ApplyBacktrackEnv;
using sail::bench::ApplyParamsEnv;
using sail::bench::ApplyRegionEnv;
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"ihdr_irrelevant_dims: prequential error with 530 irrelevant noisy dimensions"};
  int n = 20000, late = 2000;
  std::vector<std::string> kinds{"ihdr", "nn"};
  app.add_option("--samples", n, "stream length");
  app.add_option("--late", late, "also report the error over the last this many samples");
  app.add_option("--regressors", kinds, "ihdr,nn")->delimiter(',');
  CLI11_PARSE(app, argc, argv);
  for (const std::string& kind : kinds) {
    sail::engine::RegressorOptions o;
    o.kind = std::move(sail::engine::ParseRegressorKind(kind)).value();
    o.shape = {540, 10, 0};
    if (o.kind == sail::engine::RegressorKind::kIhdr) ApplyParamsEnv(o.params);
    auto r = std::move(sail::engine::OpenRegressor(o)).value();
    ApplyRegionEnv(r.get());
    ApplyBacktrackEnv(r.get());
    std::mt19937_64 rng(42);
    std::normal_distribution<float> g(0.0f, 1.0f);
    std::uniform_int_distribution<int> pick(0, 9);
    int wrong = 0, wrong_late = 0;
    std::vector<float> x(540), y(10);
    const auto t0 = std::chrono::steady_clock::now();
    for (int i = 0; i < n; ++i) {
      const int c = pick(rng);
      std::fill(y.begin(), y.end(), 0.0f);
      y[c] = 1.0f;
      for (int k = 0; k < 10; ++k) x[k] = (k == c ? 3.0f : 0.0f) + 0.5f * g(rng);
      for (int k = 10; k < 540; ++k) x[k] = 2.0f * g(rng);
      const sail::engine::Retrieval got = r->Retrieve(x);
      int pred = -1;
      if (got.found()) pred = static_cast<int>(std::max_element(got.y_mean.begin(), got.y_mean.end()) - got.y_mean.begin());
      if (pred != c) {
        ++wrong;
        if (i >= n - late) ++wrong_late;
      }
      if (!r->Learn(x, y).ok()) return 1;
    }
    const auto st = r->Stats();
    nlohmann::json j = {{"regressor", kind}, {"samples", n}, {"error_rate", wrong / double(n)},
                        {"late_samples", late}, {"late_error_rate", wrong_late / double(late)},
                        {"prototypes", st.prototypes}, {"nodes", st.nodes}, {"depth", st.depth},
                        {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()}};
    std::printf("%s\n", j.dump().c_str());
  }
  return 0;
}
