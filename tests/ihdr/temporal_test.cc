// The temporal chain and the temporal candidates (docs/ihdr.md "Session 19"):
// a stream that repeats sequences it has seen is answered from the
// continuation of the earlier pass; the chain is state (hashed, persisted in
// format version 5), independent of Retrieve; older formats keep no chain.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <numeric>
#include <random>

#include "engine/ihdr/arena.h"
#include "engine/ihdr/file.h"
#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/open_regressor.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::HashOf;
using testing::OpenForTest;
using testing::RandomVector;
using testing::TempDir;

constexpr uint32_t kDim = 96, kY = 4;
// Walks start near each other (so they cross) and replays carry noise of
// about the step's size, so that the primary leaf misses the earlier pass for
// about a sixth of the replays (2,974 of 3,581 found without the temporal
// candidates, 3,562 with them, in the run that set these values).
constexpr float kStart = 1.0f, kNoise = 0.3f;

// Smooth random walks (one per sequence), pass 0; y is the sequence's class,
// one-hot over kY, so that the nodes split by class as well.
struct Walks {
  std::vector<std::vector<float>> x, y;  // sequence-major
  int sequences = 0, length = 0;
};
Walks MakeWalks(uint64_t seed, int sequences, int length) {
  std::mt19937_64 rng(seed);
  Walks w;
  w.sequences = sequences, w.length = length;
  for (int s = 0; s < sequences; ++s) {
    std::vector<float> at = RandomVector(rng, kDim, kStart);
    std::vector<float> y(kY, 0.0f);
    y[static_cast<size_t>(s) % kY] = 1.0f;
    for (int t = 0; t < length; ++t) {
      const std::vector<float> step = RandomVector(rng, kDim, 0.3f);
      for (uint32_t k = 0; k < kDim; ++k) at[k] += step[k];
      w.x.push_back(at);
      w.y.push_back(y);
    }
  }
  return w;
}

std::unique_ptr<Regressor> Tree(uint32_t version = 0, const std::string& dir = "") {
  IhdrParams p;
  p.delta_x = 0.0f;  // every sample its own prototype: ids follow the stream
  return OpenForTest(RegressorKind::kIhdr, {kDim, kY, 0}, p, dir, version);
}

IhdrRegressor* AsIhdr(Regressor* r) { return dynamic_cast<IhdrRegressor*>(r); }

// Arena header offsets (docs/ihdr.md "Storage formats"): format_version, and
// the tree metadata's version word (meta starts at 56: root u32, version u32).
constexpr long kFormatVersionAt = 8, kMetaVersionAt = 60;
uint32_t HeaderU32(const std::string& path, long at) {
  uint32_t v = 0;
  FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return 0xffffffffu;
  if (std::fseek(f, at, SEEK_SET) != 0 || std::fread(&v, 4, 1, f) != 1) v = 0xffffffffu;
  std::fclose(f);
  return v;
}

double Distance(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (size_t k = 0; k < a.size(); ++k) s += (double(a[k]) - b[k]) * (double(a[k]) - b[k]);
  return std::sqrt(s);
}

struct ReplayCounts {
  int queries = 0;
  int exact_on = 0, exact_off = 0;  // answers at the exact nearest prototype's distance
  int farther = 0;                  // temporal answer farther than the answer without it
  int nearer = 0;
  int margin_broken = 0;            // replacements not below 0.9 × the discriminant answer's squared distance
  int margin_one_differs = 0;       // answers that differ from the discriminant one at margin 1
};

// Pass 0 (each sample retrieved, then learned), then pass 1: the same walks
// in another order of sequences, each point with noise, retrieved with the
// temporal candidates off and on, then learned. Counts against the exact
// nearest prototype (brute force over everything learned so far).
ReplayCounts Replay(Regressor& r, const Walks& w, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::vector<std::vector<float>> learned;
  for (size_t i = 0; i < w.x.size(); ++i) {
    (void)r.Retrieve(w.x[i]);
    EXPECT_TRUE(r.Learn(w.x[i], w.y[i]).ok());
    learned.push_back(w.x[i]);
  }
  std::vector<int> order(static_cast<size_t>(w.sequences));
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), rng);
  IhdrRegressor* t = AsIhdr(&r);
  // The primary leaf's answer, so that the tree alone misses the earlier pass
  // often enough to show what the temporal candidates add.
  t->set_primary_region(0, 0, 0.1);
  t->set_backtrack(0);
  ReplayCounts c;
  for (int s : order) {
    for (int k = 0; k < w.length; ++k) {
      const size_t i = static_cast<size_t>(s) * static_cast<size_t>(w.length) + static_cast<size_t>(k);
      std::vector<float> q = w.x[i];
      const std::vector<float> noise = RandomVector(rng, kDim, kNoise);
      for (uint32_t j = 0; j < kDim; ++j) q[j] += noise[j];
      double exact = std::numeric_limits<double>::infinity();
      for (const auto& p : learned) exact = std::min(exact, Distance(p, q));
      t->set_temporal(false);
      const Retrieval off = r.Retrieve(q);
      t->set_temporal(true);
      const Retrieval on = r.Retrieve(q);
      t->set_primary_region(0, 0, 1.0);
      const Retrieval never = r.Retrieve(q);
      t->set_primary_region(0, 0, 0.1);
      EXPECT_TRUE(on.found());
      // An empty primary leaf answers nothing without the temporal candidates.
      if (off.found() && on.found()) {
        ++c.queries;
        const double tol = 1e-4 * exact + 1e-6;
        if (std::abs(on.distance - exact) <= tol) ++c.exact_on;
        if (std::abs(off.distance - exact) <= tol) ++c.exact_off;
        if (on.distance > off.distance) ++c.farther;
        if (on.distance < off.distance) ++c.nearer;
        // The margin rule, as for the region and backtracking (the sqrt of
        // Retrieval::distance rounds, hence the 1e-5).
        const double on2 = double(on.distance) * on.distance, off2 = double(off.distance) * off.distance;
        if (on.prototype != off.prototype && !(on2 < 0.9 * off2 * (1 + 1e-5))) ++c.margin_broken;
        if (never.prototype != off.prototype) ++c.margin_one_differs;
      }
      EXPECT_TRUE(r.Learn(q, w.y[i]).ok());
      learned.push_back(q);
    }
  }
  return c;
}

// A replayed sequence is answered from its earlier pass far more often with
// the temporal candidates than without, never farther, and the chain (not the
// newest prototype alone) does it: a version-4 tree, which keeps no chain,
// gains less.
TEST(IhdrTemporalTest, ReplayedSequencesAreAnsweredFromTheirEarlierPass) {
  const Walks w = MakeWalks(7, 60, 60);
  auto v5 = Tree();
  auto v4 = Tree(4);
  ASSERT_NE(v5, nullptr);
  ASSERT_NE(v4, nullptr);
  const ReplayCounts c5 = Replay(*v5, w, 11);
  const ReplayCounts c4 = Replay(*v4, w, 11);
  std::printf("replays: %d queries; exact NN with / without temporal: %d / %d (v5), %d / %d (v4); nearer %d\n",
              c5.queries, c5.exact_on, c5.exact_off, c4.exact_on, c4.exact_off, c5.nearer);
  EXPECT_EQ(c5.farther, 0) << "a temporal candidate only ever replaces the answer by a nearer one";
  EXPECT_EQ(c4.farther, 0);
  EXPECT_EQ(c5.margin_broken, 0) << "a temporal candidate must be below 0.9 x the discriminant answer's squared distance";
  EXPECT_EQ(c5.margin_one_differs, 0) << "margin 1 must keep the discriminant answer";
  // The trees are the same (the chain changes no Learn), so are the answers
  // without the temporal candidates.
  EXPECT_EQ(c5.exact_off, c4.exact_off);
  EXPECT_GE(c5.exact_on, c5.exact_off + c5.queries / 10) << "the chain found too few earlier passes";
  EXPECT_GE(c5.exact_on, c4.exact_on + c5.queries / 10) << "the chain did no better than the newest prototype";
  EXPECT_GE(c5.exact_on, c5.queries * 9 / 10);
}

// The chain depends on the tree and the samples only: a tree that learns the
// same samples without any Retrieve, or with the temporal candidates off for
// some of them, has the same state; and retrieval changes no state.
TEST(IhdrTemporalTest, ChainIsIndependentOfRetrieve) {
  const Walks w = MakeWalks(17, 20, 40);
  auto a = Tree(), b = Tree();
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  for (size_t i = 0; i < w.x.size(); ++i) {
    AsIhdr(a.get())->set_temporal(i % 3 != 0);
    (void)a->Retrieve(w.x[i]);
    ASSERT_TRUE(a->Learn(w.x[i], w.y[i]).ok());
    ASSERT_TRUE(b->Learn(w.x[i], w.y[i]).ok());
  }
  EXPECT_EQ(HashOf(*a), HashOf(*b));
  const uint64_t before = HashOf(*b);
  std::mt19937_64 rng(3);
  for (size_t i = 0; i < 200; ++i) {
    std::vector<float> q = w.x[i];
    const std::vector<float> noise = RandomVector(rng, kDim, kNoise);
    for (uint32_t j = 0; j < kDim; ++j) q[j] += noise[j];
    (void)b->Retrieve(q);
  }
  EXPECT_EQ(HashOf(*b), before) << "retrieval changed the state";
}

// Nor does it depend on the beam's pruning, which is not stored either (a
// review finding: with an empty primary leaf the beam's nearest beyond δx
// depends on it, and the chain once started from it). Clustered data at
// δx = 0, where spawns leave empty children.
TEST(IhdrTemporalTest, ChainIsIndependentOfBeamPruning) {
  const testing::Stream s = testing::Clustered(41, 4000, 64, 4, 60, 0.4f);
  IhdrParams p;
  p.delta_x = 0.0f;
  auto a = OpenForTest(RegressorKind::kIhdr, {64, 4, 0}, p);
  auto b = OpenForTest(RegressorKind::kIhdr, {64, 4, 0}, p);
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  IhdrRegressor* tb = AsIhdr(b.get());
  ASSERT_NE(tb, nullptr);
  tb->set_beam_pruning(false, 1.0);
  int differ = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
    ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
    if (HashOf(*a) != HashOf(*b)) ++differ;
  }
  EXPECT_EQ(differ, 0) << "the state depends on set_beam_pruning";
}

// Reopened mid-stream, a version-5 tree continues exactly as one never
// closed: the chain is in the tree metadata (version 4 there).
TEST(IhdrTemporalTest, ChainSurvivesReopen) {
  TempDir tmp;
  const std::string dir = tmp.sub("m");
  const Walks w = MakeWalks(23, 30, 50);
  auto ref = Tree();
  ASSERT_NE(ref, nullptr);
  const size_t half = w.x.size() / 2 + 7;
  {
    auto r = Tree(0, dir);
    ASSERT_NE(r, nullptr);
    for (size_t i = 0; i < half; ++i) {
      ASSERT_TRUE(r->Learn(w.x[i], w.y[i]).ok());
      ASSERT_TRUE(ref->Learn(w.x[i], w.y[i]).ok());
    }
    ASSERT_EQ(HashOf(*r), HashOf(*ref));
    ASSERT_TRUE(r->Flush().ok());
  }
  auto r = testing::Reopen(dir);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(HashOf(**r), HashOf(*ref));
  std::mt19937_64 rng(5);
  for (size_t i = half; i < w.x.size(); ++i) {
    // A noisy replay of an earlier point: the temporal candidates answer it
    // from the chain, which must be the same in both trees.
    std::vector<float> q = w.x[i - half];
    const std::vector<float> noise = RandomVector(rng, kDim, kNoise);
    for (uint32_t j = 0; j < kDim; ++j) q[j] += noise[j];
    const Retrieval a = (*r)->Retrieve(q), b = ref->Retrieve(q);
    ASSERT_EQ(a.prototype, b.prototype) << i;
    ASSERT_EQ(a.distance, b.distance) << i;
    ASSERT_TRUE((*r)->Learn(w.x[i], w.y[i]).ok());
    ASSERT_TRUE(ref->Learn(w.x[i], w.y[i]).ok());
  }
  EXPECT_EQ(HashOf(**r), HashOf(*ref));
  ASSERT_TRUE((*r)->Flush().ok());
  // Tree metadata version 4 (the chain) in the internal arena's header.
  EXPECT_EQ(HeaderU32(dir + "/internal.arena", kMetaVersionAt), 4u);
}

// A version-4 tree keeps tree metadata version 3 and no chain, so a build of
// its time still reads it, and it reopens with the state it was closed with.
TEST(IhdrTemporalTest, VersionFourTreeKeepsNoChain) {
  TempDir tmp;
  const std::string dir = tmp.sub("v4");
  const Walks w = MakeWalks(29, 20, 40);
  uint64_t closed = 0;
  {
    auto r = Tree(4, dir);
    ASSERT_NE(r, nullptr);
    for (size_t i = 0; i < w.x.size(); ++i) ASSERT_TRUE(r->Learn(w.x[i], w.y[i]).ok());
    closed = HashOf(*r);
    ASSERT_TRUE(r->Flush().ok());
  }
  EXPECT_EQ(HeaderU32(dir + "/internal.arena", kFormatVersionAt), 4u);
  EXPECT_EQ(HeaderU32(dir + "/internal.arena", kMetaVersionAt), 3u);
  auto r = testing::Reopen(dir);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(HashOf(**r), closed);
}

// The chain is part of the state hash, and Open checks its ids: the stored
// chain rewritten (with valid checksums, through the arena) to other ids
// gives another hash, and to an id that is not a prototype, kCorruption.
TEST(IhdrTemporalTest, StoredChainIsHashedAndChecked) {
  TempDir tmp;
  const std::string dir = tmp.sub("m");
  const Walks w = MakeWalks(31, 10, 40);
  uint64_t closed = 0, count = 0;
  {
    auto r = Tree(0, dir);
    ASSERT_NE(r, nullptr);
    for (size_t i = 0; i < w.x.size(); ++i) ASSERT_TRUE(r->Learn(w.x[i], w.y[i]).ok());
    closed = HashOf(*r);
    count = r->Stats().prototypes;
    ASSERT_TRUE(r->Flush().ok());
  }
  // The chain is the last 8 u32 of the tree metadata (version 4).
  auto rewrite = [&](uint32_t first) {
    auto a = Arena::Open(DefaultFileSystem(), dir + "/" + kInternalFile, kInternalMagic, kModelFormatVersion);
    ASSERT_TRUE(a.ok()) << a.status().ToString();
    std::vector<std::byte> meta((*a)->meta().begin(), (*a)->meta().end());
    ASSERT_GE(meta.size(), 32u);
    std::memcpy(meta.data() + meta.size() - 32, &first, 4);
    (*a)->SetMeta(meta);
    ASSERT_TRUE((*a)->Flush().ok());
  };
  ASSERT_NO_FATAL_FAILURE(rewrite(3));  // the newest match is now prototype 3
  {
    auto r = testing::Reopen(dir);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    EXPECT_NE(HashOf(**r), closed) << "the chain is not in the state hash";
  }
  ASSERT_NO_FATAL_FAILURE(rewrite(static_cast<uint32_t>(count)));  // one past the last prototype
  auto r = testing::Reopen(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCorruption) << r.status().ToString();
}

}  // namespace
}  // namespace sail::engine::ihdr
