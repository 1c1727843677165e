// Item 2: the C++ MFCC (`sailctl features --csv`) against the independent
// numpy reference (scripts/mfcc_ref.py) on the same 11025 Hz samples
// (`--dump-samples`), for (a) FSDD recordings (8 kHz, resampled by sail) when
// ../shared/fsdd exists beside the source tree, (b) espeak-ng words made here.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

using atest::RunCommand;
using atest::SailctlPath;
using atest::TempDir;

constexpr const char* kPython = "/usr/bin/python3";

std::vector<std::vector<double>> ParseCsv(const std::string& s) {
  std::vector<std::vector<double>> rows;
  std::istringstream in(s);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::istringstream ls(line);
    std::string cell;
    while (std::getline(ls, cell, ',')) r.push_back(std::stod(cell));
    rows.push_back(r);
  }
  return rows;
}

// Returns the max |C++ - reference| over all frames and coefficients of file.
double CompareOne(const std::string& file, const TempDir& d, int* frames) {
  const std::string raw = d.File("samples.raw");
  auto cpp = RunCommand(SailctlPath() + " features --csv --dump-samples " + raw + " '" + file + "'", d.path());
  EXPECT_EQ(cpp.exit_code, 0) << file << ": " << cpp.err;
  auto ref = RunCommand(std::string(kPython) + " " + atest::SourceDir() + "/scripts/mfcc_ref.py --raw " + raw,
                 d.path());
  EXPECT_EQ(ref.exit_code, 0) << file << ": " << ref.err;
  const auto a = ParseCsv(cpp.out), b = ParseCsv(ref.out);
  EXPECT_EQ(a.size(), b.size()) << file;
  EXPECT_GT(a.size(), 5u) << file;
  double worst = 0;
  for (size_t t = 0; t < std::min(a.size(), b.size()); ++t) {
    EXPECT_EQ(a[t].size(), 13u);
    EXPECT_EQ(b[t].size(), 13u);
    for (size_t i = 0; i < std::min(a[t].size(), b[t].size()); ++i) {
      worst = std::max(worst, std::fabs(a[t][i] - b[t][i]));
    }
  }
  *frames = static_cast<int>(a.size());
  return worst;
}

class MfccReferenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto r = RunCommand(std::string(kPython) + " -c 'import numpy'", d_.path());
    ASSERT_EQ(r.exit_code, 0) << "the reference needs Debian's python3-numpy at " << kPython
                              << " (scripts/install-deps.sh): " << r.err;
  }
  TempDir d_;
};

TEST_F(MfccReferenceTest, FsddRecordings) {
  const std::filesystem::path dir =
      std::filesystem::path(atest::SourceDir()) / ".." / "shared" / "fsdd" / "recordings";
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) GTEST_SKIP() << dir << " not present";
  // A fixed spread of speakers and digits (names sorted, every 97th file).
  std::vector<std::string> all;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".wav") all.push_back(e.path().string());
  }
  std::sort(all.begin(), all.end());
  ASSERT_FALSE(all.empty());
  int checked = 0;
  for (size_t i = 0; i < all.size() && checked < 16; i += std::max<size_t>(1, all.size() / 16)) {
    int frames = 0;
    const double worst = CompareOne(all[i], d_, &frames);
    std::printf("fsdd %s: %d frames, max |diff| %.3g\n",
                std::filesystem::path(all[i]).filename().c_str(), frames, worst);
    EXPECT_LE(worst, 1e-3) << all[i];
    ++checked;
  }
  EXPECT_GE(checked, 8);
}

TEST_F(MfccReferenceTest, SynthesizedWords) {
  const std::string corpus = d_.File("corpus");
  auto s = RunCommand(SailctlPath() + " corpus synth --out " + corpus +
                   " --speakers 4 --reps 1 --words one,start,upper,right --seed 9",
               d_.path());
  ASSERT_EQ(s.exit_code, 0) << s.err;
  int checked = 0;
  for (const auto& e : std::filesystem::directory_iterator(corpus)) {
    if (e.path().extension() != ".wav") continue;
    int frames = 0;
    const double worst = CompareOne(e.path().string(), d_, &frames);
    std::printf("espeak %s: %d frames, max |diff| %.3g\n", e.path().filename().c_str(), frames, worst);
    EXPECT_LE(worst, 1e-3) << e.path();
    // The WAV route of the reference (16-bit PCM read by Python's wave) agrees too.
    auto ref = RunCommand(std::string(kPython) + " " + atest::SourceDir() + "/scripts/mfcc_ref.py " +
                       e.path().string(),
                   d_.path());
    auto cpp = RunCommand(SailctlPath() + " features --csv " + e.path().string(), d_.path());
    const auto a = ParseCsv(cpp.out), b = ParseCsv(ref.out);
    ASSERT_EQ(a.size(), b.size());
    for (size_t t = 0; t < a.size(); ++t)
      for (size_t i = 0; i < 13; ++i) ASSERT_NEAR(a[t][i], b[t][i], 1e-3);
    ++checked;
  }
  EXPECT_EQ(checked, 16);
}

}  // namespace
}  // namespace sail::audio
