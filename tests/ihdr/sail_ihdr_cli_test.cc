// Runs the real sail-ihdr binary (found at $SAIL_BINARY_DIR/tools/sail-ihdr,
// or the path given as the first argument) on good and bad input (item 5).
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "tests/ihdr/test_util.h"

namespace {

using sail::engine::ihdr::testing::TempDir;

std::string g_binary;

struct CliRun {
  int code;
  std::string out, err;
};

std::string Slurp(const std::string& path) {
  std::ifstream f(path);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

CliRun Exec(const TempDir& tmp, const std::string& args) {
  const std::string out = tmp.sub("stdout"), err = tmp.sub("stderr");
  const std::string cmd = g_binary + " " + args + " >" + out + " 2>" + err;
  const int st = std::system(cmd.c_str());
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, Slurp(out), Slurp(err)};
}

// Writes a .npy with the given dtype descriptor and shape text; data are the raw bytes.
void WriteNpyRaw(const std::string& path, const std::string& descr, const std::string& shape,
                 const std::string& data) {
  std::string h = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + shape + ", }";
  h.append((64 - (10 + h.size() + 1) % 64) % 64, ' ');
  h.push_back('\n');
  std::string out = "\x93NUMPY";
  out.push_back('\x01');
  out.push_back('\x00');
  out.push_back(static_cast<char>(h.size() & 0xff));
  out.push_back(static_cast<char>(h.size() >> 8));
  std::ofstream(path, std::ios::binary) << out << h << data;
}

void WriteF32(const std::string& path, size_t rows, size_t cols, const std::vector<float>& v) {
  WriteNpyRaw(path, "<f4", "(" + std::to_string(rows) + ", " + std::to_string(cols) + ")",
              std::string(reinterpret_cast<const char*>(v.data()), v.size() * 4));
}

std::vector<float> ReadF32(const std::string& path, size_t count) {
  const std::string s = Slurp(path);
  std::vector<float> v(count);
  if (s.size() >= count * 4) std::memcpy(v.data(), s.data() + s.size() - count * 4, count * 4);
  return v;
}

class SailIhdrCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ASSERT_FALSE(g_binary.empty()) << "set SAIL_BINARY_DIR or pass the sail-ihdr path";
    std::mt19937_64 rng(3);
    std::normal_distribution<float> g(0.0f, 1.0f);
    x_.resize(rows_ * 8);
    y_.resize(rows_ * 2);
    for (float& f : x_) f = g(rng);
    for (float& f : y_) f = g(rng);
    WriteF32(tmp_.sub("x.npy"), rows_, 8, x_);
    WriteF32(tmp_.sub("y.npy"), rows_, 2, y_);
  }
  static void ExpectOneLineError(const CliRun& r, const std::string& needle) {
    EXPECT_NE(r.code, 0);
    EXPECT_NE(r.err.find("sail-ihdr: error:"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  }
  TempDir tmp_;
  const size_t rows_ = 300;
  std::vector<float> x_, y_;
};

TEST_F(SailIhdrCliTest, TrainPredictStreamRoundTrip) {
  for (const char* kind : {"ihdr", "nn"}) {
    const std::string model = tmp_.sub(std::string("model_") + kind);
    CliRun t = Exec(tmp_, "train --x " + tmp_.sub("x.npy") + " --y " + tmp_.sub("y.npy") + " --model " + model +
                           " --regressor " + kind + " --delta-x 0.1");
    ASSERT_EQ(t.code, 0) << t.err;
    for (const char* key : {"\"samples\":300", "\"seconds\"", "\"prototypes\":300", "\"nodes\"", "\"depth\""}) {
      EXPECT_NE(t.out.find(key), std::string::npos) << t.out;
    }
    CliRun p = Exec(tmp_, "predict --model " + model + " --x " + tmp_.sub("x.npy") + " --out " + tmp_.sub("p.npy"));
    ASSERT_EQ(p.code, 0) << p.err;
    // One-instance recall through the tool: every training row predicts its own y.
    EXPECT_EQ(ReadF32(tmp_.sub("p.npy"), rows_ * 2), y_) << kind;
    CliRun s = Exec(tmp_, "stream --x " + tmp_.sub("x.npy") + " --y " + tmp_.sub("y.npy") + " --out " +
                           tmp_.sub("s.npy") + " --regressor " + kind);
    ASSERT_EQ(s.code, 0) << s.err;
    EXPECT_NE(s.out.find("\"argmax_error\""), std::string::npos);
  }
}

// --backtrack (predict, stream) sets IHDR's retrieval backtracking for the
// run: with many leaves, held-out queries get the exact nearest neighbour's y
// more often than with none (it fails if the option is not applied); out of
// range is a usage error, and an nn model refuses it.
TEST_F(SailIhdrCliTest, BacktrackOption) {
  std::mt19937_64 rng(5);
  std::normal_distribution<float> g(0.0f, 1.0f);
  const size_t n = 4000, m = 400, d = 8;
  std::vector<float> x(n * d), y(n * 2), q(m * d);
  for (float& f : x) f = g(rng);
  for (float& f : y) f = g(rng);
  for (float& f : q) f = g(rng);
  WriteF32(tmp_.sub("bx.npy"), n, d, x);
  WriteF32(tmp_.sub("by.npy"), n, 2, y);
  WriteF32(tmp_.sub("bq.npy"), m, d, q);
  const std::string model = tmp_.sub("model_bt");
  ASSERT_EQ(Exec(tmp_, "train --x " + tmp_.sub("bx.npy") + " --y " + tmp_.sub("by.npy") + " --model " + model +
                           " --delta-x 0")
                .code,
            0);
  // The exact nearest training row of every query.
  std::vector<size_t> nn(m);
  for (size_t i = 0; i < m; ++i) {
    double best = 1e300;
    for (size_t j = 0; j < n; ++j) {
      double s = 0;
      for (size_t k = 0; k < d; ++k) s += (q[i * d + k] - x[j * d + k]) * (q[i * d + k] - x[j * d + k]);
      if (s < best) best = s, nn[i] = j;
    }
  }
  auto exact = [&](const std::string& flag) {
    CliRun p = Exec(tmp_, "predict --model " + model + " --x " + tmp_.sub("bq.npy") + " --out " +
                              tmp_.sub("bp.npy") + " " + flag);
    EXPECT_EQ(p.code, 0) << p.err;
    const std::vector<float> got = ReadF32(tmp_.sub("bp.npy"), m * 2);
    int hits = 0;
    for (size_t i = 0; i < m; ++i) hits += got[i * 2] == y[nn[i] * 2] && got[i * 2 + 1] == y[nn[i] * 2 + 1];
    return hits;
  };
  const int off = exact("--backtrack 0"), many = exact("--backtrack 256");
  std::printf("exact nearest neighbour for %d (backtrack 0) and %d (256) of %zu queries\n", off, many, m);
  EXPECT_GT(many, off);
  CliRun bad = Exec(tmp_, "predict --model " + model + " --x " + tmp_.sub("bq.npy") + " --out " +
                              tmp_.sub("bp.npy") + " --backtrack -1");
  EXPECT_EQ(bad.code, 2) << bad.err;
  const std::string nn_model = tmp_.sub("model_bt_nn");
  ASSERT_EQ(Exec(tmp_, "train --x " + tmp_.sub("x.npy") + " --y " + tmp_.sub("y.npy") + " --model " + nn_model +
                           " --regressor nn")
                .code,
            0);
  ExpectOneLineError(Exec(tmp_, "predict --model " + nn_model + " --x " + tmp_.sub("x.npy") + " --out " +
                                    tmp_.sub("bp.npy") + " --backtrack 4"),
                     "--backtrack applies to ihdr models only");
}

// --temporal on|off: a stream of walks replayed with noise is answered from
// its earlier pass more often with IHDR's temporal candidates than without
// (docs/ihdr.md "Session 19"); bad values and nn models are refused.
TEST_F(SailIhdrCliTest, TemporalOption) {
  std::mt19937_64 rng(9);
  std::normal_distribution<float> g(0.0f, 1.0f);
  const size_t seqs = 40, len = 40, d = 16, n = seqs * len;
  std::vector<float> x(2 * n * d), y(2 * n * 2);
  for (size_t s = 0; s < seqs; ++s) {
    std::vector<float> at(d);
    for (float& f : at) f = g(rng);
    for (size_t t = 0; t < len; ++t) {
      const size_t i = s * len + t;
      for (size_t k = 0; k < d; ++k) at[k] += 0.3f * g(rng), x[i * d + k] = at[k];
      y[i * 2] = g(rng), y[i * 2 + 1] = g(rng);
    }
  }
  for (size_t i = 0; i < n; ++i) {  // pass 1: the same walks with noise
    for (size_t k = 0; k < d; ++k) x[(n + i) * d + k] = x[i * d + k] + 0.3f * g(rng);
    y[(n + i) * 2] = g(rng), y[(n + i) * 2 + 1] = g(rng);
  }
  WriteF32(tmp_.sub("tx.npy"), 2 * n, d, x);
  WriteF32(tmp_.sub("ty.npy"), 2 * n, 2, y);
  auto earlier_pass = [&](const std::string& flag) {
    CliRun p = Exec(tmp_, "stream --x " + tmp_.sub("tx.npy") + " --y " + tmp_.sub("ty.npy") + " --out " +
                              tmp_.sub("tp.npy") + " --delta-x 0 --backtrack 0 " + flag);
    EXPECT_EQ(p.code, 0) << p.err;
    const std::vector<float> got = ReadF32(tmp_.sub("tp.npy"), 2 * n * 2);
    int hits = 0;
    for (size_t i = 0; i < n; ++i) hits += got[(n + i) * 2] == y[i * 2] && got[(n + i) * 2 + 1] == y[i * 2 + 1];
    return hits;
  };
  const int off = earlier_pass("--temporal off"), on = earlier_pass("--temporal on");
  std::printf("earlier pass answered for %d (temporal off) and %d (on) of %zu replays\n", off, on, n);
  EXPECT_GT(on, off + static_cast<int>(n / 20));
  CliRun bad = Exec(tmp_, "stream --x " + tmp_.sub("tx.npy") + " --y " + tmp_.sub("ty.npy") + " --out " +
                              tmp_.sub("tp.npy") + " --temporal maybe");
  EXPECT_EQ(bad.code, 2) << bad.err;
  ExpectOneLineError(Exec(tmp_, "stream --x " + tmp_.sub("tx.npy") + " --y " + tmp_.sub("ty.npy") + " --out " +
                                    tmp_.sub("tp.npy") + " --regressor nn --temporal on"),
                     "--temporal applies to ihdr models only");
}

TEST_F(SailIhdrCliTest, WrongDtype) {
  std::vector<double> d(rows_ * 8, 0.5);
  WriteNpyRaw(tmp_.sub("x64.npy"), "<f8", "(300, 8)", std::string(reinterpret_cast<const char*>(d.data()), d.size() * 8));
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("x64.npy") + " --y " + tmp_.sub("y.npy") + " --model " +
                                    tmp_.sub("m")),
                     "wrong dtype");
  WriteNpyRaw(tmp_.sub("xbe.npy"), ">f4", "(300, 8)", std::string(rows_ * 8 * 4, '\0'));
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("xbe.npy") + " --y " + tmp_.sub("y.npy") + " --model " +
                                    tmp_.sub("m")),
                     "wrong dtype");
}

TEST_F(SailIhdrCliTest, WrongShape) {
  WriteNpyRaw(tmp_.sub("x1.npy"), "<f4", "(2400,)", std::string(reinterpret_cast<const char*>(x_.data()), x_.size() * 4));
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("x1.npy") + " --y " + tmp_.sub("y.npy") + " --model " +
                                    tmp_.sub("m")),
                     "wrong shape");
  WriteNpyRaw(tmp_.sub("x3.npy"), "<f4", "(300, 4, 2)", std::string(reinterpret_cast<const char*>(x_.data()), x_.size() * 4));
  ExpectOneLineError(Exec(tmp_, "stream --x " + tmp_.sub("x3.npy") + " --y " + tmp_.sub("y.npy") + " --out " +
                                    tmp_.sub("o.npy")),
                     "wrong shape");
  // Truncated data.
  WriteNpyRaw(tmp_.sub("xt.npy"), "<f4", "(300, 8)", std::string(100, '\0'));
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("xt.npy") + " --y " + tmp_.sub("y.npy") + " --model " +
                                    tmp_.sub("m")),
                     "does not match shape");
}

TEST_F(SailIhdrCliTest, MismatchedRowCounts) {
  WriteF32(tmp_.sub("y_short.npy"), rows_ - 1, 2, std::vector<float>((rows_ - 1) * 2, 0.0f));
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("x.npy") + " --y " + tmp_.sub("y_short.npy") + " --model " +
                                    tmp_.sub("m")),
                     "row counts differ");
}

TEST_F(SailIhdrCliTest, NanRow) {
  std::vector<float> bad = x_;
  bad[17 * 8 + 3] = std::nanf("");
  WriteF32(tmp_.sub("xnan.npy"), rows_, 8, bad);
  ExpectOneLineError(Exec(tmp_, "train --x " + tmp_.sub("xnan.npy") + " --y " + tmp_.sub("y.npy") + " --model " +
                                    tmp_.sub("m")),
                     "row 17");
}

TEST_F(SailIhdrCliTest, MissingOrForeignModelDirectory) {
  ExpectOneLineError(Exec(tmp_, "predict --model " + tmp_.sub("absent") + " --x " + tmp_.sub("x.npy") + " --out " +
                                    tmp_.sub("o.npy")),
                     "no sail model");
  // A directory of someone else's files.
  const std::string foreign = tmp_.sub("foreign");
  std::system(("mkdir -p " + foreign + " && echo hello > " + foreign + "/notes.txt").c_str());
  ExpectOneLineError(Exec(tmp_, "predict --model " + foreign + " --x " + tmp_.sub("x.npy") + " --out " +
                                    tmp_.sub("o.npy")),
                     "no sail model");
  // A foreign file under our file name.
  std::ofstream(foreign + "/prototypes.arena") << std::string(5000, 'z');
  ExpectOneLineError(Exec(tmp_, "predict --model " + foreign + " --x " + tmp_.sub("x.npy") + " --out " +
                                    tmp_.sub("o.npy")),
                     "Corruption");
  // Wrong input width for the model.
  const std::string model = tmp_.sub("m8");
  ASSERT_EQ(Exec(tmp_, "train --x " + tmp_.sub("x.npy") + " --y " + tmp_.sub("y.npy") + " --model " + model).code, 0);
  WriteF32(tmp_.sub("x5.npy"), 3, 5, std::vector<float>(15, 0.0f));
  ExpectOneLineError(Exec(tmp_, "predict --model " + model + " --x " + tmp_.sub("x5.npy") + " --out " + tmp_.sub("o.npy")),
                     "x_dim");
  // Missing input file.
  ExpectOneLineError(Exec(tmp_, "predict --model " + model + " --x " + tmp_.sub("nope.npy") + " --out " + tmp_.sub("o.npy")),
                     "nope.npy");
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  if (argc > 1) {
    g_binary = argv[1];
  } else if (const char* b = std::getenv("SAIL_BINARY_DIR")) {
    g_binary = std::string(b) + "/tools/sail-ihdr";
  }
  return RUN_ALL_TESTS();
}
