// Helpers shared by the IHDR tests: temporary directories and random data.
#ifndef SAIL_TESTS_IHDR_TEST_UTIL_H_
#define SAIL_TESTS_IHDR_TEST_UTIL_H_

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/ihdr/open_regressor.h"
#include "util/hash.h"

namespace sail::engine::ihdr::testing {

// A fresh directory under $TMPDIR, removed at destruction.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base != nullptr ? base : "/tmp") + "/sail_ihdr_XXXXXX";
    path_ = ::mkdtemp(tmpl.data()) != nullptr ? tmpl : std::string();
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string sub(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::vector<float> RandomVector(std::mt19937_64& rng, size_t n, float scale = 1.0f) {
  std::normal_distribution<float> g(0.0f, scale);
  std::vector<float> v(n);
  for (float& f : v) f = g(rng);
  return v;
}

// Opens a regressor (anonymous memory when dir is empty); a failure is a test
// failure and gives nullptr. format_version 0 writes the current format.
inline std::unique_ptr<Regressor> OpenForTest(RegressorKind kind, RegressorShape shape, IhdrParams p,
                                              const std::string& dir = "", uint32_t format_version = 0) {
  RegressorOptions o;
  o.kind = kind;
  o.shape = shape;
  o.directory = dir;
  o.params = p;
  o.format_version = format_version;
  auto r = OpenRegressor(o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? std::move(r).value() : nullptr;
}

// Reopens the model in dir, whatever its kind (the way a restarted process
// would).
inline StatusOr<std::unique_ptr<Regressor>> Reopen(const std::string& dir) {
  RegressorOptions o;
  o.kind = RegressorKind::kAny;
  o.directory = dir;
  return OpenRegressor(o);
}

inline uint64_t HashOf(const Regressor& r) {
  Hasher h;
  r.HashState(h);
  return h.Digest();
}

// Clustered samples: inputs near one of `clusters` centres (so that many are
// "seen before" within δx and update the clusters on their path), outputs a
// function of the centre.
struct Stream {
  std::vector<std::vector<float>> x, y;
};
inline Stream Clustered(uint64_t seed, int n, uint32_t xd, uint32_t yd, int clusters, float spread) {
  std::mt19937_64 rng(seed);
  std::vector<std::vector<float>> cx, cy;
  for (int c = 0; c < clusters; ++c) {
    cx.push_back(RandomVector(rng, xd, 1.0f));
    cy.push_back(RandomVector(rng, yd, 1.0f));
  }
  Stream s;
  std::uniform_int_distribution<int> pick(0, clusters - 1);
  for (int i = 0; i < n; ++i) {
    const int c = pick(rng);
    std::vector<float> x = RandomVector(rng, xd, spread);
    for (uint32_t k = 0; k < xd; ++k) x[k] += cx[c][k];
    s.x.push_back(std::move(x));
    s.y.push_back(cy[c]);
  }
  return s;
}

}  // namespace sail::engine::ihdr::testing

#endif  // SAIL_TESTS_IHDR_TEST_UTIL_H_
