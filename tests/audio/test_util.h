// Helpers shared by the audio tests: temp dirs, running programs, signals.
#ifndef SAIL_TESTS_AUDIO_TEST_UTIL_H_
#define SAIL_TESTS_AUDIO_TEST_UTIL_H_

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <string>
#include <vector>

namespace sail::audio::atest {

class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string t = std::string(base && *base ? base : "/tmp") + "/sail-audio-test-XXXXXX";
    std::vector<char> buf(t.begin(), t.end());
    buf.push_back('\0');
    if (::mkdtemp(buf.data()) != nullptr) path_ = buf.data();
  }
  ~TempDir() {
    std::error_code ec;
    if (!path_.empty()) std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string File(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline void WriteFile(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

struct RunResult {
  int exit_code = -1;     // -1 if killed by a signal
  int signal = 0;
  std::string out;
  std::string err;
};

// Runs a shell command line with stdout/stderr captured into files in dir.
inline RunResult RunCommand(const std::string& cmdline, const std::string& dir) {
  const std::string o = dir + "/.stdout", e = dir + "/.stderr";
  const int ws = std::system((cmdline + " >" + o + " 2>" + e).c_str());
  RunResult r;
  if (WIFEXITED(ws)) r.exit_code = WEXITSTATUS(ws);
  if (WIFSIGNALED(ws)) r.signal = WTERMSIG(ws);
  r.out = ReadFile(o);
  r.err = ReadFile(e);
  return r;
}

inline std::string SailctlPath() {
  const char* b = std::getenv("SAIL_BINARY_DIR");
  return std::string(b ? b : ".") + "/client/sailctl";
}

inline std::string SourceDir() {
  const char* s = std::getenv("SAIL_SOURCE_DIR");
  return s ? s : ".";
}

inline std::vector<float> Tone(double hz, int rate, int n, double amp = 0.5) {
  std::vector<float> x(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    x[i] = static_cast<float>(amp * std::sin(2 * std::numbers::pi * hz * i / rate));
  }
  return x;
}

// Power of x at frequency f (Hann-windowed DFT at one frequency).
inline double PowerAt(const std::vector<double>& w, int rate, double f) {
  double re = 0, im = 0;
  for (size_t i = 0; i < w.size(); ++i) {
    const double ph = 2 * std::numbers::pi * f * static_cast<double>(i) / rate;
    re += w[i] * std::cos(ph);
    im -= w[i] * std::sin(ph);
  }
  return re * re + im * im;
}

// Frequency (Hz) of the strongest component of x at `rate` between lo and hi:
// a 2 Hz scan, then a 0.1 Hz refinement around the best point.
inline double PeakFrequency(const std::vector<float>& x, int rate, double lo, double hi) {
  const size_t n = x.size();
  std::vector<double> w(n);
  for (size_t i = 0; i < n; ++i) w[i] = x[i] * (0.5 - 0.5 * std::cos(2 * std::numbers::pi * i / (n - 1)));
  double best_f = lo, best = -1;
  for (double f = lo; f <= hi; f += 2.0) {
    const double p = PowerAt(w, rate, f);
    if (p > best) {
      best = p;
      best_f = f;
    }
  }
  const double c = best_f;
  for (double f = c - 2; f <= c + 2; f += 0.1) {
    const double p = PowerAt(w, rate, f);
    if (p > best) {
      best = p;
      best_f = f;
    }
  }
  return best_f;
}

}  // namespace sail::audio::atest

#endif  // SAIL_TESTS_AUDIO_TEST_UTIL_H_
