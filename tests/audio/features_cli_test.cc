// sailctl features / corpus, run as a program: output format and bad input.
#include <gtest/gtest.h>
#include <sndfile.h>

#include <cmath>
#include <sstream>

#include "audio/audio_file.h"
#include "audio/mfcc.h"
#include "tests/audio/test_util.h"

namespace sail::audio {
namespace {

using atest::RunCommand;
using atest::SailctlPath;
using atest::TempDir;

int CountLines(const std::string& s) {
  int n = 0;
  for (const char c : s) n += c == '\n';
  return n;
}

// Exactly one error line, "sailctl: ...", a clean non-zero exit (no signal).
void ExpectCleanFailure(const atest::RunResult& r, const std::string& what) {
  EXPECT_EQ(r.signal, 0) << what;
  EXPECT_EQ(r.exit_code, 1) << what << ": " << r.err;
  EXPECT_EQ(CountLines(r.err), 1) << what << ": [" << r.err << "]";
  EXPECT_EQ(r.err.rfind("sailctl: ", 0), 0u) << what << ": " << r.err;
  EXPECT_TRUE(r.out.empty()) << what;
}

class FeaturesCliTest : public ::testing::Test {
 protected:
  std::string Features(const std::string& args) { return SailctlPath() + " features " + args; }
  TempDir d_;
};

TEST_F(FeaturesCliTest, CsvHasThirteenColumnsOneRowPerFrame) {
  const auto x = atest::Tone(500, kSampleRate, 11025, 0.3);
  ASSERT_TRUE(WriteWav16(d_.File("t.wav"), x, kSampleRate).ok());
  auto r = RunCommand(Features("--csv " + d_.File("t.wav")), d_.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  std::istringstream in(r.out);
  std::string line;
  int rows = 0;
  while (std::getline(in, line)) {
    int commas = 0;
    for (const char c : line) commas += c == ',';
    EXPECT_EQ(commas, 12) << line;
    ++rows;
  }
  EXPECT_EQ(rows, (11025 - 256) / 200 + 1);
  auto t = RunCommand(Features(d_.File("t.wav")), d_.path());
  ASSERT_EQ(t.exit_code, 0);
  EXPECT_NE(t.out.find("c12"), std::string::npos);
  EXPECT_EQ(CountLines(t.out), rows + 2);  // summary line + header + rows
  // Without --csv too: every non-comment row is exactly 13 numbers (contract).
  std::istringstream tin(t.out);
  int table_rows = 0;
  while (std::getline(tin, line)) {
    if (!line.empty() && line[0] == '#') continue;
    std::istringstream fields(line);
    double v = 0;
    int n = 0;
    while (fields >> v) ++n;
    EXPECT_TRUE(fields.eof()) << line;
    EXPECT_EQ(n, 13) << line;
    ++table_rows;
  }
  EXPECT_EQ(table_rows, rows);
}

TEST_F(FeaturesCliTest, MissingFile) {
  auto r = RunCommand(Features(d_.File("missing.wav")), d_.path());
  ExpectCleanFailure(r, "missing");
  EXPECT_NE(r.err.find("no such file"), std::string::npos) << r.err;
}

TEST_F(FeaturesCliTest, ZeroLengthFile) {
  atest::WriteFile(d_.File("zero.wav"), "");
  auto r = RunCommand(Features("--csv " + d_.File("zero.wav")), d_.path());
  ExpectCleanFailure(r, "zero-length");
  EXPECT_NE(r.err.find("empty"), std::string::npos) << r.err;
}

TEST_F(FeaturesCliTest, TextFile) {
  atest::WriteFile(d_.File("notes.txt"), "this is a text file, not audio\n1,2,3\n");
  auto r = RunCommand(Features(d_.File("notes.txt")), d_.path());
  ExpectCleanFailure(r, "text");
  EXPECT_NE(r.err.find("not a readable audio file"), std::string::npos) << r.err;
}

TEST_F(FeaturesCliTest, TruncatedWav) {
  const auto x = atest::Tone(500, 16000, 16000, 0.3);
  ASSERT_TRUE(WriteWav16(d_.File("full.wav"), x, 16000).ok());
  const std::string full = atest::ReadFile(d_.File("full.wav"));
  for (const size_t keep : {full.size() - 1, full.size() / 2, size_t{60}, size_t{20}}) {
    atest::WriteFile(d_.File("cut.wav"), full.substr(0, keep));
    auto r = RunCommand(Features("--csv " + d_.File("cut.wav")), d_.path());
    ExpectCleanFailure(r, "truncated to " + std::to_string(keep));
  }
}

TEST_F(FeaturesCliTest, NanSamples) {
  SF_INFO info{};
  info.samplerate = 8000;
  info.channels = 1;
  info.format = SF_FORMAT_WAV | SF_FORMAT_FLOAT;
  SNDFILE* f = sf_open(d_.File("nan.wav").c_str(), SFM_WRITE, &info);
  ASSERT_NE(f, nullptr);
  std::vector<float> x = atest::Tone(300, 8000, 4000, 0.2);
  x[2000] = std::nanf("");
  ASSERT_EQ(sf_writef_float(f, x.data(), 4000), 4000);
  sf_close(f);
  auto r = RunCommand(Features("--csv " + d_.File("nan.wav")), d_.path());
  ExpectCleanFailure(r, "nan");
  EXPECT_NE(r.err.find("non-finite"), std::string::npos) << r.err;
}

// Usage errors exit 2 with one line on stderr, like every other error
// (contract); an unknown command is named.
TEST_F(FeaturesCliTest, UsageErrors) {
  for (const std::string args : {" features", " impose", " bogus", " status --no-such-flag", ""}) {
    auto r = RunCommand(SailctlPath() + args, d_.path());
    EXPECT_EQ(r.exit_code, 2) << args;
    EXPECT_EQ(r.signal, 0) << args;
    EXPECT_EQ(CountLines(r.err), 1) << args << ": [" << r.err << "]";
    EXPECT_EQ(r.err.rfind("sailctl: ", 0), 0u) << args << ": " << r.err;
  }
  auto r = RunCommand(SailctlPath() + " bogus", d_.path());
  EXPECT_NE(r.err.find("unknown command 'bogus'"), std::string::npos) << r.err;
}

TEST(CorpusCliTest, SynthTwiceIsByteIdenticalAndSummaryReadsIt) {
  TempDir d;
  const std::string a = d.File("a"), b = d.File("b");
  const std::string synth = SailctlPath() + " corpus synth --speakers 2 --reps 2 --words one,ten --seed 3 --out ";
  auto ra = RunCommand(synth + a, d.path());
  ASSERT_EQ(ra.exit_code, 0) << ra.err;
  auto rb = RunCommand(synth + b, d.path());
  ASSERT_EQ(rb.exit_code, 0) << rb.err;
  auto cmp = RunCommand("cmp -s " + a + "/one_s01_0.wav " + b + "/one_s01_0.wav && diff -r " + a + " " + b, d.path());
  EXPECT_EQ(cmp.exit_code, 0) << cmp.out;
  auto s = RunCommand(SailctlPath() + " corpus summary " + a, d.path());
  ASSERT_EQ(s.exit_code, 0) << s.err;
  EXPECT_NE(s.out.find("ten_s02_1.wav"), std::string::npos);
  EXPECT_NE(s.out.find("8 files, 2 labels, 2 speakers"), std::string::npos) << s.out;
  auto j = RunCommand(SailctlPath() + " corpus summary --json " + a, d.path());
  ASSERT_EQ(j.exit_code, 0);
  EXPECT_NE(j.out.find("\"count\":8"), std::string::npos) << j.out;
  auto bad = RunCommand(SailctlPath() + " corpus synth --out " + d.File("c") + " --words bad_word", d.path());
  ExpectCleanFailure(bad, "bad word");
  auto empty = RunCommand(SailctlPath() + " corpus summary " + d.path() + "/nonexistent", d.path());
  ExpectCleanFailure(empty, "no dir");
}

}  // namespace
}  // namespace sail::audio
