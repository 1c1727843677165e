// Helpers shared by the IHDR tests: temporary directories and random data.
#ifndef SAIL_TESTS_IHDR_TEST_UTIL_H_
#define SAIL_TESTS_IHDR_TEST_UTIL_H_

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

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

}  // namespace sail::engine::ihdr::testing

#endif  // SAIL_TESTS_IHDR_TEST_UTIL_H_
