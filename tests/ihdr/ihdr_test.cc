#include "engine/ihdr/ihdr.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "engine/ihdr/model_config.h"
#include "engine/ihdr/open_regressor.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::Clustered;
using testing::HashOf;
using testing::RandomVector;
using testing::Stream;
using testing::TempDir;

std::unique_ptr<Regressor> Make(RegressorKind kind, RegressorShape shape, IhdrParams p,
                                const std::string& dir = "") {
  return testing::OpenForTest(kind, shape, p, dir);
}


TEST(IhdrTest, EmptyTreeRetrievesNothing) {
  auto r = Make(RegressorKind::kIhdr, {8, 2, 0}, {});
  ASSERT_NE(r, nullptr);
  EXPECT_FALSE(r->Retrieve(std::vector<float>(8, 0.0f)).found());
}

// Item 1: a sample learned once is recalled with its exact output: right after
// it is learned (every sample, always), and at the end of a long stream of
// distinct random samples (the worst case for a tree: no structure to route by;
// later learning moves the internal clusters, see docs/ihdr.md "Recall").
TEST(IhdrTest, OneInstanceRecallIsExact) {
  IhdrParams p;
  p.delta_x = 0.5f;
  auto r = Make(RegressorKind::kIhdr, {540, 20, 16}, p);
  ASSERT_NE(r, nullptr);
  std::mt19937_64 rng(11);
  std::vector<std::vector<float>> xs, ys;
  const int n = 3000;
  for (int i = 0; i < n; ++i) {
    xs.push_back(RandomVector(rng, 540));
    ys.push_back(RandomVector(rng, 20));
    auto l = r->Learn(xs.back(), ys.back());
    ASSERT_TRUE(l.ok()) << l.status().ToString();
    ASSERT_TRUE(l->created);
    ASSERT_EQ(l->prototype, static_cast<uint32_t>(i));
    Retrieval got = r->Retrieve(xs[i]);
    ASSERT_EQ(got.prototype, static_cast<uint32_t>(i));
    ASSERT_EQ(got.distance, 0.0f);
    ASSERT_TRUE(std::equal(ys[i].begin(), ys[i].end(), got.y_mean.begin()));
  }
  EXPECT_GT(r->Stats().depth, 2u);
  int exact = 0;
  for (int i = 0; i < n; ++i) {
    Retrieval got = r->Retrieve(xs[i]);
    if (got.prototype == static_cast<uint32_t>(i) && got.distance == 0.0f &&
        std::equal(ys[i].begin(), ys[i].end(), got.y_mean.begin())) {
      ++exact;
    }
  }
  std::printf("late recall of random samples: %d/%d\n", exact, n);
  EXPECT_GE(exact, n * 95 / 100);
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  ASSERT_NE(t, nullptr);
  EXPECT_TRUE(t->CheckInvariants().ok());
}

// Item 3: deterministic state.
TEST(IhdrTest, SameSamplesSameOrderSameHash) {
  const Stream s = Clustered(5, 3000, 64, 8, 40, 0.15f);
  IhdrParams p;
  p.delta_x = 2.0f;
  TempDir tmp;
  auto a = Make(RegressorKind::kIhdr, {64, 8, 4}, p);
  auto b = Make(RegressorKind::kIhdr, {64, 8, 4}, p, tmp.sub("m"));
  for (size_t i = 0; i < s.x.size(); ++i) {
    ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
    ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
  }
  EXPECT_EQ(HashOf(*a), HashOf(*b));
  EXPECT_GT(a->Stats().nodes, 1u);
  EXPECT_LT(a->prototype_count(), s.x.size());  // some samples updated prototypes
  // A different order gives a different state.
  auto c = Make(RegressorKind::kIhdr, {64, 8, 4}, p);
  for (size_t i = s.x.size(); i-- > 0;) ASSERT_TRUE(c->Learn(s.x[i], s.y[i]).ok());
  EXPECT_NE(HashOf(*a), HashOf(*c));
}

// Retrieve(x) before Learn(x) (what the agent does each tick) lets Learn reuse
// the search; the learned state must be exactly that of Learn alone, and a
// retrieval between two Learns of the same x must not leak a stale search.
TEST(IhdrTest, RetrieveBeforeLearnGivesTheSameState) {
  const Stream s = Clustered(9, 3000, 64, 8, 40, 0.15f);
  IhdrParams p;
  p.delta_x = 2.0f;
  auto a = Make(RegressorKind::kIhdr, {64, 8, 4}, p);
  auto b = Make(RegressorKind::kIhdr, {64, 8, 4}, p);
  for (size_t i = 0; i < s.x.size(); ++i) {
    ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
    (void)b->Retrieve(s.x[i]);
    ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
    if (i % 7 == 0) {  // the same x learned twice, with a retrieval of it in between
      ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
      (void)b->Retrieve(s.x[i]);
      ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
    }
  }
  EXPECT_EQ(HashOf(*a), HashOf(*b));
  EXPECT_GT(a->Stats().depth, 2u);
}

// Item 3: the leaf rule against a reference model (double-precision list of
// microclusters, create when farther than δx, else amnesic update of the
// nearest). A tree that never spawns is a single leaf.
TEST(IhdrTest, LeafMatchesReferenceModelRandomized) {
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    std::mt19937_64 rng(seed);
    const uint32_t xd = 12, yd = 3;
    IhdrParams p;
    p.delta_x = 1.5f + static_cast<float>(seed % 3);
    p.leaf_capacity = 4096;
    p.spawn_nspp = 1e18;
    p.leaf_amnesic = {3, 10, 2, 5};  // small t1/t2/m so every regime of μ(n) is exercised
    auto r = Make(RegressorKind::kIhdr, {xd, yd, 0}, p);
    auto nn = Make(RegressorKind::kNearestNeighbor, {xd, yd, 0}, p);
    struct Ref { std::vector<double> x, y; uint64_t n; };
    std::vector<Ref> ref;
    const Stream s = Clustered(seed, 1500, xd, yd, 30, 0.6f);
    for (size_t i = 0; i < s.x.size(); ++i) {
      // Reference step.
      size_t best = ref.size();
      double bd = 0;
      for (size_t k = 0; k < ref.size(); ++k) {
        double d = 0;
        for (uint32_t a = 0; a < xd; ++a) d += (ref[k].x[a] - s.x[i][a]) * (ref[k].x[a] - s.x[i][a]);
        if (best == ref.size() || d < bd) bd = d, best = k;
      }
      const bool create = best == ref.size() || std::sqrt(bd) > p.delta_x;
      if (create) {
        ref.push_back({std::vector<double>(s.x[i].begin(), s.x[i].end()),
                       std::vector<double>(s.y[i].begin(), s.y[i].end()), 1});
      } else {
        Ref& m = ref[best];
        ++m.n;
        const AmnesicWeights w = AmnesicWeightsFor(m.n, p.leaf_amnesic);
        for (uint32_t a = 0; a < xd; ++a) m.x[a] = w.w_old * m.x[a] + w.w_new * s.x[i][a];
        for (uint32_t a = 0; a < yd; ++a) m.y[a] = w.w_old * m.y[a] + w.w_new * s.y[i][a];
      }
      for (Regressor* reg : {r.get(), nn.get()}) {
        auto l = reg->Learn(s.x[i], s.y[i]);
        ASSERT_TRUE(l.ok());
        ASSERT_EQ(l->created, create) << reg->kind() << " sample " << i;
        ASSERT_EQ(l->prototype, create ? ref.size() - 1 : best) << reg->kind() << " sample " << i;
      }
    }
    for (Regressor* reg : {r.get(), nn.get()}) {
      ASSERT_EQ(reg->prototype_count(), ref.size());
      for (size_t k = 0; k < ref.size(); ++k) {
        for (uint32_t a = 0; a < xd; ++a) ASSERT_NEAR(reg->XMean(k)[a], ref[k].x[a], 1e-4);
        for (uint32_t a = 0; a < yd; ++a) ASSERT_NEAR(reg->YMean(k)[a], ref[k].y[a], 1e-4);
      }
    }
    EXPECT_GT(ref.size(), 30u);
    EXPECT_LT(ref.size(), 1500u);
  }
}

void CheckInvariantsAndRecallUnderSpawning(uint32_t leaf_capacity) {
  const Stream s = Clustered(9, 6000, 96, 6, 300, 0.2f);
  IhdrParams p;
  p.delta_x = 1.0f;
  p.leaf_capacity = leaf_capacity;
  auto r = Make(RegressorKind::kIhdr, {96, 6, 0}, p);
  std::vector<uint32_t> last(s.x.size());
  for (size_t i = 0; i < s.x.size(); ++i) {
    auto l = r->Learn(s.x[i], s.y[i]);
    ASSERT_TRUE(l.ok());
    last[i] = l->prototype;
  }
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  ASSERT_TRUE(t->CheckInvariants().ok()) << t->CheckInvariants().ToString();
  const TreeStats st = r->Stats();
  EXPECT_GE(st.depth, 3u);
  uint64_t in_leaves = 0;
  for (uint64_t v : st.prototypes_per_depth) in_leaves += v;
  EXPECT_EQ(in_leaves, st.prototypes);
  // Each prototype's own mean retrieves itself.
  int self = 0;
  for (uint64_t k = 0; k < r->prototype_count(); ++k) {
    std::vector<float> xm(r->XMean(k).begin(), r->XMean(k).end());
    if (r->Retrieve(xm).prototype == k) ++self;
  }
  std::printf("self recall on clustered data: %d/%llu\n", self, static_cast<unsigned long long>(r->prototype_count()));
  EXPECT_GE(self, static_cast<int>(r->prototype_count() * 98 / 100));
}

// The tree keeps its invariants through spawning, and learned prototypes
// within δx of a query are found: for the default leaf capacity (256 since
// session 21) and the agent's (64).
TEST(IhdrTest, TreeInvariantsAndRecallUnderSpawning) {
  for (uint32_t leaf : {256u, 64u}) {
    SCOPED_TRACE("leaf_capacity " + std::to_string(leaf));
    CheckInvariantsAndRecallUnderSpawning(leaf);
  }
}

// Item 4: reopen-after-write gives identical outputs; flipped bytes are corruption.
TEST(IhdrTest, ReopenGivesIdenticalPredictions) {
  TempDir tmp;
  const std::string dir = tmp.sub("model");
  const Stream s = Clustered(3, 4000, 540, 10, 200, 0.4f);
  const Stream q = Clustered(4, 300, 540, 10, 200, 0.4f);
  IhdrParams p;
  p.delta_x = 8.0f;
  std::vector<std::vector<float>> before;
  uint64_t h1;
  {
    auto r = Make(RegressorKind::kIhdr, {540, 10, 32}, p, dir);
    for (size_t i = 0; i < s.x.size(); ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
    for (const auto& x : q.x) {
      Retrieval got = r->Retrieve(x);
      before.emplace_back(got.y_mean.begin(), got.y_mean.end());
    }
    h1 = HashOf(*r);
    ASSERT_TRUE(r->Flush().ok());
  }
  auto r = testing::Reopen(dir);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ((*r)->kind(), "ihdr");
  EXPECT_EQ(HashOf(**r), h1);
  for (size_t i = 0; i < q.x.size(); ++i) {
    Retrieval got = (*r)->Retrieve(q.x[i]);
    ASSERT_TRUE(std::equal(before[i].begin(), before[i].end(), got.y_mean.begin())) << i;
  }
}

void FlipByte(const std::string& path, long offset) {
  FILE* f = std::fopen(path.c_str(), "r+b");
  ASSERT_NE(f, nullptr) << path;
  std::fseek(f, 0, SEEK_END);
  const long size = std::ftell(f);
  if (offset < 0) offset += size;
  std::fseek(f, offset, SEEK_SET);
  const int c = std::fgetc(f);
  std::fseek(f, offset, SEEK_SET);
  std::fputc(c ^ 0x01, f);
  std::fclose(f);
}

TEST(IhdrTest, FlippedByteAnywhereIsCorruption) {
  struct Case { const char* file; long offset; };
  const Case cases[] = {
      {"prototypes.arena", 4096 + 17},   {"prototypes.arena", 100},  {"internal.arena", 4096 + 999},
      {"internal.arena", 20},            {"leaves.arena", 4096 + 40}, {"leaves.arena.sum", 20},
      {"prototypes.arena.sum", -1},      {"owners.arena", 4096 + 3},  {"owners.arena", 30},
      {"owners.arena.sum", 17},
  };
  const Stream s = Clustered(8, 1500, 32, 4, 60, 0.3f);
  for (const Case& c : cases) {
    TempDir tmp;
    const std::string dir = tmp.sub("m");
    {
      IhdrParams p;
      p.delta_x = 0.5f;
      auto r = Make(RegressorKind::kIhdr, {32, 4, 8}, p, dir);
      for (size_t i = 0; i < s.x.size(); ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
    }
    FlipByte(dir + "/" + c.file, c.offset);
    RegressorOptions o;
    o.kind = RegressorKind::kAny;
    o.directory = dir;
    auto r = OpenRegressor(o);
    ASSERT_FALSE(r.ok()) << c.file << " @" << c.offset;
    EXPECT_EQ(r.status().code(), StatusCode::kCorruption) << r.status().ToString();
  }
}

TEST(IhdrTest, ForeignOrMissingDirectory) {
  TempDir tmp;
  RegressorOptions o;
  o.kind = RegressorKind::kAny;
  o.directory = tmp.sub("nothing");
  auto r = OpenRegressor(o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kNotFound);
  // A foreign file where the prototypes file should be.
  const std::string dir = tmp.sub("foreign");
  ASSERT_TRUE(DefaultFileSystem()->CreateDir(dir).ok());
  const std::string junk(5000, 'j');
  ASSERT_TRUE(WriteFileAtomically(DefaultFileSystem(), dir + "/prototypes.arena", junk.data(), junk.size()).ok());
  o.directory = dir;
  r = OpenRegressor(o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCorruption);
  // Kind and shape mismatches.
  const std::string m = tmp.sub("m");
  { auto a = Make(RegressorKind::kNearestNeighbor, {4, 1, 0}, {}, m); }
  o.directory = m;
  o.kind = RegressorKind::kIhdr;
  EXPECT_EQ(OpenRegressor(o).status().code(), StatusCode::kInvalidArgument);
  o.kind = RegressorKind::kNearestNeighbor;
  o.shape = {5, 1, 0};
  EXPECT_EQ(OpenRegressor(o).status().code(), StatusCode::kInvalidArgument);
}

TEST(IhdrTest, RejectsBadParams) {
  RegressorOptions o;
  o.shape = {4, 1, 0};
  o.params.q = 1;
  EXPECT_EQ(OpenRegressor(o).status().code(), StatusCode::kInvalidArgument);
  o.params = {};
  o.params.delta_x = -1;
  EXPECT_EQ(OpenRegressor(o).status().code(), StatusCode::kInvalidArgument);
}


// The δx-feasible beam prunes a child only when it cannot hold a prototype
// within δx of the query. Against brute force over the tree's own prototypes,
// with a beam wide enough to be exhaustive when nothing is pruned: whenever a
// prototype lies within δx, Retrieve must return the nearest one (else the
// next Learn would create a duplicate). The stream updates prototypes (x̄
// moves) and changes cluster counts (the routing factors move) between
// routing refits, which is what the pruning bound must survive.
int MissedMatches(bool prune, double margin_scale, uint32_t sw_live, uint64_t seed, float delta_x, int* updates,
                  uint64_t* prototypes) {
  const uint32_t xd = 48, yd = 4;
  const Stream s = Clustered(seed, 2500, xd, yd, 60, 0.3f);
  IhdrParams p;
  p.delta_x = delta_x;
  p.beam = 64;
  p.leaf_capacity = 40;
  p.sw_live = sw_live;
  auto r = Make(RegressorKind::kIhdr, {xd, yd, 0}, p);
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  if (t == nullptr) {
    ADD_FAILURE() << "not an IhdrRegressor";
    return -1;
  }
  t->set_beam_pruning(prune, margin_scale);
  int missed = 0;
  *updates = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    double bd = std::numeric_limits<double>::infinity();
    for (uint64_t k = 0; k < r->prototype_count(); ++k) {
      double d2 = 0;
      for (uint32_t a = 0; a < xd; ++a) {
        const double d = double(r->XMean(k)[a]) - s.x[i][a];
        d2 += d * d;
      }
      bd = std::min(bd, d2);
    }
    bd = std::sqrt(bd);
    const Retrieval got = r->Retrieve(s.x[i]);
    // A margin of 1e-3 keeps float-vs-double rounding at the δx edge out.
    if (bd <= delta_x - 1e-3 && !(got.found() && std::abs(got.distance - bd) <= 1e-3 * (1 + bd))) ++missed;
    auto l = r->Learn(s.x[i], s.y[i]);
    EXPECT_TRUE(l.ok());
    if (l.ok() && !l->created) ++*updates;
  }
  EXPECT_TRUE(t->CheckInvariants().ok());
  EXPECT_GE(r->Stats().depth, 3u);
  *prototypes = r->prototype_count();
  return missed;
}

TEST(IhdrTest, BeamPruningNeverMissesAMatchWithinDeltaX) {
  int unsound = 0;
  // sw_live 0: routing fixed between refits; 1: factors follow live counts and
  // the beam carries the factor-drift bounds.
  for (uint32_t sw : {0u, 1u}) {
    for (uint64_t seed : {21u, 22u, 23u}) {
      for (float dx : {2.3f, 2.6f}) {
        int up_off = 0, up_on = 0, up_bad = 0;
        uint64_t n_off = 0, n_on = 0, n_bad = 0;
        const int off = MissedMatches(false, 1.0, sw, seed, dx, &up_off, &n_off);
        const int on = MissedMatches(true, 1.0, sw, seed, dx, &up_on, &n_on);
        // Margin 0 (only ties with the best child): the greedy path alone, which
        // must miss matches, or this test could not see a broken bound.
        const int bad = MissedMatches(true, 0.0, sw, seed, dx, &up_bad, &n_bad);
        unsound += bad;
        std::printf("sw_live %u seed %llu dx %.1f: missed without pruning %d (%d updates, %llu prototypes), with "
                    "pruning %d (%d, %llu), with margin 0 %d (%d, %llu)\n",
                    sw, static_cast<unsigned long long>(seed), dx, off, up_off, static_cast<unsigned long long>(n_off),
                    on, up_on, static_cast<unsigned long long>(n_on), bad, up_bad,
                    static_cast<unsigned long long>(n_bad));
        EXPECT_GT(up_on, 200);  // the stream exercises updates
        EXPECT_EQ(off, 0) << "the beam is not exhaustive: the control is broken";
        EXPECT_EQ(on, 0) << "pruning dropped a child holding a prototype within delta_x";
      }
    }
  }
  EXPECT_GT(unsound, 0) << "an unsound margin went unnoticed";
}

// The answer-rule tests' tree: the first 4,000 samples of a 64-d clustered
// stream at δx = 0 (every sample a prototype, so no answer is ever "seen
// before"); the rest of the stream are the queries.
void TrainForAnswerTests(const Stream& s, std::unique_ptr<Regressor>* r) {
  IhdrParams p;
  p.delta_x = 0.0f;
  *r = Make(RegressorKind::kIhdr, {64, 4, 0}, p);
  for (size_t i = 0; i < 4000; ++i) ASSERT_TRUE((*r)->Learn(s.x[i], s.y[i]).ok());
  ASSERT_GE((*r)->Stats().depth, 3u);
}

// Retrieve's primary region (v4): an input not seen before is answered by the
// nearest prototype of the primary region when that is nearer than (1 −
// margin) × the primary leaf's nearest, else by the primary leaf's. So the
// region's answer is never farther than the primary leaf's, margin 1 gives
// back the primary leaf's answer exactly, and retrieval changes no state.
TEST(IhdrTest, PrimaryRegionAnswerIsNeverFartherAndChangesNoState) {
  const Stream s = Clustered(31, 4500, 64, 4, 150, 0.6f);
  std::unique_ptr<Regressor> r;
  ASSERT_NO_FATAL_FAILURE(TrainForAnswerTests(s, &r));
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  t->set_backtrack(0);  // the region alone; the backtracking test below covers the two together
  t->set_temporal(false);  // the temporal candidates have their own test (temporal_test.cc)
  const uint64_t before = HashOf(*r);
  int nearer = 0, farther = 0, margin_differs = 0, empty = 0;
  for (size_t i = 4000; i < s.x.size(); ++i) {
    t->set_primary_region(0, 0, 0.0);
    const Retrieval leaf = r->Retrieve(s.x[i]);
    t->set_primary_region(1, 384, 1.0);
    const Retrieval never = r->Retrieve(s.x[i]);
    t->set_primary_region(2, 1024, 0.0);
    const Retrieval region = r->Retrieve(s.x[i]);
    // An empty primary leaf (children may stay empty at a spawn) answers
    // nothing by itself; the region then answers.
    if (!leaf.found()) {
      ++empty;
      EXPECT_TRUE(region.found());
      continue;
    }
    ASSERT_TRUE(never.found() && region.found());
    if (never.prototype != leaf.prototype) ++margin_differs;
    if (region.distance > leaf.distance) ++farther;
    if (region.distance < leaf.distance) ++nearer;
  }
  std::printf("primary region: nearer for %d of 500 queries, %d with an empty primary leaf\n", nearer, empty);
  EXPECT_EQ(margin_differs, 0) << "margin 1 must keep the primary leaf's answer";
  EXPECT_EQ(farther, 0) << "the region's answer must never be farther than the primary leaf's";
  EXPECT_GT(nearer, 0) << "the region scan found nothing nearer: it is not searched";
  EXPECT_EQ(HashOf(*r), before) << "retrieval changed the state";
}
// Priority backtracking (session 13) scans further leaves after the region,
// by their summed SDNLL gap: its answer is never farther than the region's,
// margin 1 keeps the region's answer, it finds nearer answers (else it does
// not search), more leaves are never farther, and it changes no state.
TEST(IhdrTest, BacktrackingAnswerIsNeverFartherAndChangesNoState) {
  const Stream s = Clustered(37, 4500, 64, 4, 150, 0.6f);
  std::unique_ptr<Regressor> r;
  ASSERT_NO_FATAL_FAILURE(TrainForAnswerTests(s, &r));
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  t->set_temporal(false);  // as above
  const uint64_t before = HashOf(*r);
  int nearer = 0, farther = 0, more_farther = 0, margin_differs = 0;
  for (size_t i = 4000; i < s.x.size(); ++i) {
    // With an empty primary leaf there is no answer for the margin to keep:
    // the region's (and then backtracking's) nearest answers.
    t->set_primary_region(0, 0, 0.0);
    t->set_backtrack(0);
    if (!r->Retrieve(s.x[i]).found()) continue;
    t->set_primary_region(1, 192, 0.0);
    const Retrieval region = r->Retrieve(s.x[i]);
    t->set_backtrack(4);
    const Retrieval bt4 = r->Retrieve(s.x[i]);
    t->set_backtrack(32);
    const Retrieval bt32 = r->Retrieve(s.x[i]);
    t->set_primary_region(1, 192, 1.0);
    t->set_backtrack(0);
    const Retrieval region_never = r->Retrieve(s.x[i]);
    t->set_backtrack(32);
    const Retrieval bt_never = r->Retrieve(s.x[i]);
    ASSERT_TRUE(region.found() && bt4.found() && bt32.found() && bt_never.found());
    if (bt_never.prototype != region_never.prototype) ++margin_differs;
    if (bt4.distance > region.distance) ++farther;
    if (bt32.distance > bt4.distance) ++more_farther;
    if (bt4.distance < region.distance) ++nearer;
  }
  std::printf("backtracking (4 leaves): nearer for %d of 500 queries\n", nearer);
  EXPECT_EQ(margin_differs, 0) << "margin 1 must keep the region's answer";
  EXPECT_EQ(farther, 0) << "backtracking must never answer farther than the region";
  EXPECT_EQ(more_farther, 0) << "32 leaves must never answer farther than 4 (the same queue, further)";
  EXPECT_GT(nearer, 0) << "backtracking found nothing nearer: it is not searched";
  EXPECT_EQ(HashOf(*r), before) << "retrieval changed the state";
}
// The margin's reference when the primary leaf is empty (a review finding of
// session 17): at δx > 0 the beam is searched, and an empty primary leaf
// makes the beam's nearest the discriminant answer. The region and then
// backtracking may replace it only by a prototype below (1 − margin) × its
// squared distance; with margin 1, never. Before the fix, backtracking took
// any nearer prototype there, with no margin: on these 24 streams (fixed
// seeds, so the tree and the empty primary leaves are the same every run) the
// old code broke the margin-1 check on 28 queries and the 0.9 rule on 4.
TEST(IhdrTest, BacktrackingKeepsTheMarginWhenThePrimaryLeafIsEmpty) {
  int checked = 0, replaced = 0, margin_one_differs = 0, margin_broken = 0;
  for (uint64_t seed = 1; seed <= 24; ++seed) {
    const Stream s = Clustered(seed, 4500, 64, 4, 150, 0.6f);
    IhdrParams p;
    p.delta_x = 1.0f;
    auto r = Make(RegressorKind::kIhdr, {64, 4, 0}, p);
    for (size_t i = 0; i < 4000; ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
    auto* t = dynamic_cast<IhdrRegressor*>(r.get());
    t->set_temporal(false);  // as above
    for (size_t i = 4000; i < s.x.size(); ++i) {
      t->set_primary_region(0, 0, 0.0);
      t->set_backtrack(0);
      const Retrieval discriminant = r->Retrieve(s.x[i]);
      t->set_primary_region(1, 192, 1.0);
      t->set_backtrack(32);
      const Retrieval never = r->Retrieve(s.x[i]);
      t->set_primary_region(1, 192, 0.1);
      t->set_backtrack(4);
      const Retrieval answer = r->Retrieve(s.x[i]);
      if (!discriminant.found()) continue;
      ASSERT_TRUE(never.found() && answer.found());
      ++checked;
      if (never.prototype != discriminant.prototype) ++margin_one_differs;
      if (answer.prototype == discriminant.prototype) continue;
      ++replaced;
      const double a2 = double{discriminant.distance} * discriminant.distance;
      const double b2 = double{answer.distance} * answer.distance;
      if (!(b2 < 0.9 * a2 * (1 + 1e-6))) ++margin_broken;
    }
  }
  std::printf("margin with beam answers: %d queries, %d replaced\n", checked, replaced);
  EXPECT_EQ(margin_one_differs, 0) << "margin 1 must keep the discriminant answer, also the beam's";
  EXPECT_EQ(margin_broken, 0) << "a replacement must be below 0.9 x the discriminant answer's squared distance";
  EXPECT_GT(replaced, 0) << "nothing was replaced: the rule is not exercised";
}
// Incremental re-homing: a migration in progress is part of the persisted
// state. Closing and reopening the model between any two Learn calls (here
// every 700 samples and at some samples where a migration is in progress) gives the state of the uninterrupted run,
// bit for bit, and the tree keeps its invariants.
TEST(IhdrTest, ReopenMidMigrationGivesTheUninterruptedState) {
  const Stream s = Clustered(31, 7000, 64, 6, 500, 0.3f);
  IhdrParams p;
  p.delta_x = 0.5f;
  auto a = Make(RegressorKind::kIhdr, {64, 6, 0}, p);
  auto* ta = dynamic_cast<IhdrRegressor*>(a.get());
  ASSERT_NE(ta, nullptr);
  size_t mid_migration_closes = 0;
  TempDir tmp;
  const std::string dir = tmp.sub("m");
  std::unique_ptr<Regressor> b = Make(RegressorKind::kIhdr, {64, 6, 0}, p, dir);
  for (size_t i = 0; i < s.x.size(); ++i) {
    ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
    ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
    auto* tb = dynamic_cast<IhdrRegressor*>(b.get());
    ASSERT_NE(tb, nullptr);
    const bool migrating = tb->migration_queue() > 0;
    if (i % 700 == 699 || (migrating && mid_migration_closes < 8 && i % 50 == 0)) {
      if (migrating) ++mid_migration_closes;
      ASSERT_TRUE(b->Flush().ok());
      b.reset();
      RegressorOptions o;
      o.kind = RegressorKind::kAny;
      o.directory = dir;
      auto re = OpenRegressor(o);
      ASSERT_TRUE(re.ok()) << re.status().ToString();
      b = std::move(re).value();
      ASSERT_EQ(HashOf(*a), HashOf(*b)) << "after " << i + 1 << " samples";
    }
  }
  EXPECT_EQ(HashOf(*a), HashOf(*b));
  EXPECT_TRUE(ta->CheckInvariants().ok());
  std::printf("migrations %llu, synchronous re-homings %llu, closes mid-migration %zu\n",
              static_cast<unsigned long long>(ta->migrations()),
              static_cast<unsigned long long>(ta->sync_rehomes()), mid_migration_closes);
  EXPECT_GT(ta->migrations(), 3u);
  EXPECT_GT(mid_migration_closes, 0u);
}

// The config layout is named by the file's format version, not inferred from
// its size: versions 1 and 2 (no config_version field; without / with
// refit_cap) still decode, and a size that does not match the declared
// version is corruption.
TEST(IhdrTest, ConfigLayoutFollowsTheDeclaredFormatVersion) {
  ModelConfig c{"ihdr", {540, 13, 24}, {}};
  c.params.refit_cap = 4096;
  const std::vector<std::byte> v3 = EncodeConfig(c);
  auto d3 = DecodeConfig(v3, 3);
  ASSERT_TRUE(d3.ok()) << d3.status().ToString();
  EXPECT_EQ(d3->params.refit_cap, 4096u);
  EXPECT_EQ(d3->shape.payload_bytes, 24u);
  EXPECT_EQ(d3->params.sw_live, 0u);
  // Version 2: kind, then the fields up to refit_cap; version 1: without it.
  std::vector<std::byte> v2(v3.begin(), v3.begin() + 8);
  v2.insert(v2.end(), v3.begin() + 12, v3.end() - 4);
  std::vector<std::byte> v1(v2.begin(), v2.end() - 8);
  auto d2 = DecodeConfig(v2, 2);
  ASSERT_TRUE(d2.ok()) << d2.status().ToString();
  EXPECT_EQ(d2->params.refit_cap, 4096u);
  EXPECT_EQ(d2->params.q, c.params.q);
  EXPECT_EQ(d2->params.sw_live, 1u);  // versions 1 and 2 weighted S_w by live counts
  auto d1 = DecodeConfig(v1, 1);
  ASSERT_TRUE(d1.ok()) << d1.status().ToString();
  EXPECT_EQ(d1->params.refit_cap, 0u);  // version 1: no cap
  EXPECT_EQ(d1->params.delta_x, c.params.delta_x);
  // Sizes that do not match the declared version.
  EXPECT_EQ(DecodeConfig(v1, 2).status().code(), StatusCode::kCorruption);
  EXPECT_EQ(DecodeConfig(v2, 1).status().code(), StatusCode::kCorruption);
  EXPECT_EQ(DecodeConfig(v2, 3).status().code(), StatusCode::kCorruption);
  EXPECT_EQ(DecodeConfig(v3, 2).status().code(), StatusCode::kCorruption);
  EXPECT_TRUE(DecodeConfig(v3, 4).ok());  // version 4 changed the node layout only
  EXPECT_TRUE(DecodeConfig(v3, 5).ok());  // version 5 the tree metadata only
  EXPECT_EQ(DecodeConfig(v3, kModelFormatVersion + 1).status().code(), StatusCode::kUnsupported);
  std::vector<std::byte> bad = v3;
  bad[8] = std::byte{7};  // config_version 7 in a version-3 file
  EXPECT_EQ(DecodeConfig(bad, 3).status().code(), StatusCode::kCorruption);
}

}  // namespace
}  // namespace sail::engine::ihdr
