// The row sketch (engine/ihdr/row_sketch.h): its lower bound never exceeds
// the distance the scans compute, it prunes on correlated data, and an IHDR
// tree answers bit for bit the same with it as without it.
#include "engine/ihdr/row_sketch.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/prototype_store.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::HashOf;
using testing::RandomVector;
using testing::TempDir;

constexpr uint32_t kX = 540;

std::unique_ptr<PrototypeStore> AnonymousStore(uint32_t x_dim) {
  const RegressorShape shape{x_dim, 1, 0};
  ArenaSpec spec{};
  std::memcpy(spec.magic, kPrototypeMagic, 8);
  spec.format_version = spec.oldest_readable = kModelFormatVersion;
  spec.stride = PrototypeStore::StrideFor(shape);
  auto arena = Arena::Create(DefaultFileSystem(), "", spec, {});
  EXPECT_TRUE(arena.ok()) << arena.status().ToString();
  return arena.ok() ? std::make_unique<PrototypeStore>(shape, std::move(arena).value()) : nullptr;
}

// Speech-like rows: a few strong directions (a low-rank part), weak noise in
// every dimension, and a large common offset, so that rounding in the centred
// sketches is tested where it is largest relative to the distances.
struct LowRank {
  explicit LowRank(uint64_t seed, uint32_t rank = 12) : rng(seed) {
    for (uint32_t r = 0; r < rank; ++r) dirs.push_back(RandomVector(rng, kX, 1.0f));
    offset = RandomVector(rng, kX, 1.0f);
    for (float& v : offset) v = 40.0f + 10.0f * v;
  }
  std::vector<float> Sample(float noise) {
    std::normal_distribution<float> g(0.0f, 1.0f);
    std::vector<float> x = offset;
    for (const auto& d : dirs) {
      const float a = 3.0f * g(rng);
      for (uint32_t i = 0; i < kX; ++i) x[i] += a * d[i];
    }
    for (float& v : x) v += noise * g(rng);
    return x;
  }
  std::mt19937_64 rng;
  std::vector<std::vector<float>> dirs;
  std::vector<float> offset;
};

TEST(RowSketchTest, NoPruningBelowTheMinimumRowsOrDimension) {
  auto store = AnonymousStore(kX);
  ASSERT_NE(store, nullptr);
  LowRank gen(1);
  const std::vector<float> y{0.0f};
  for (uint64_t i = 0; i + 1 < RowSketch::kMinRows; ++i) ASSERT_TRUE(store->Create(gen.Sample(0.1f), y, 0).ok());
  RowSketch sketch(kX, true);
  sketch.CatchUp(*store);
  EXPECT_FALSE(sketch.ready());
  sketch.Query(store->x(0));
  EXPECT_FALSE(sketch.has_query());
  EXPECT_FALSE(sketch.Prunes(1, 0.0f));
  ASSERT_TRUE(store->Create(gen.Sample(0.1f), y, 0).ok());
  sketch.CatchUp(*store);
  EXPECT_TRUE(sketch.ready());
  EXPECT_EQ(sketch.rows(), RowSketch::kMinRows);

  auto small = AnonymousStore(RowSketch::kMinDim - 1);
  ASSERT_NE(small, nullptr);
  std::mt19937_64 rng(2);
  for (uint64_t i = 0; i < RowSketch::kMinRows + 10; ++i)
    ASSERT_TRUE(small->Create(RandomVector(rng, RowSketch::kMinDim - 1), y, 0).ok());
  RowSketch off(RowSketch::kMinDim - 1, true);
  off.CatchUp(*small);
  EXPECT_FALSE(off.ready()) << "below kMinDim the sketch stays off";

  // Isotropic rows: 31 of 540 directions hold ~6 % of the variance, so the
  // sketch would skip nothing, and it switches itself off.
  auto iso = AnonymousStore(kX);
  ASSERT_NE(iso, nullptr);
  for (uint64_t i = 0; i < RowSketch::kMinRows; ++i) ASSERT_TRUE(iso->Create(RandomVector(rng, kX), y, 0).ok());
  RowSketch flat(kX, true);
  flat.CatchUp(*iso);
  EXPECT_FALSE(flat.ready());
  EXPECT_GT(flat.captured(), 0.0);
  EXPECT_LT(flat.captured(), RowSketch::kMinCaptured);
  EXPECT_GE(sketch.captured(), RowSketch::kMinCaptured);
}

// The squared distance in double: the scans' float distance is within ~1e-5
// of it (relative) at 540-d, so a bound below 0.9999 of it is below theirs.
double ExactSquaredDistance(const float* a, const float* b, uint32_t n) {
  double s = 0;
  for (uint32_t i = 0; i < n; ++i) {
    const double d = static_cast<double>(a[i]) - b[i];
    s += d * d;
  }
  return s;
}

// The bound the scans rely on: for every query and row, the lower bound is
// below the squared distance by more than the scans' rounding, so no row is
// skipped that a scan would accept. Near-duplicates (replays with tiny noise)
// and a large offset are where rounding matters most.
TEST(RowSketchTest, LowerBoundNeverExceedsTheScansDistance) {
  auto store = AnonymousStore(kX);
  ASSERT_NE(store, nullptr);
  LowRank gen(3);
  const std::vector<float> y{0.0f};
  std::vector<std::vector<float>> rows;
  for (int i = 0; i < 1500; ++i) rows.push_back(gen.Sample(i % 3 == 0 ? 0.01f : 0.5f));
  std::normal_distribution<float> g(0.0f, 1.0f);
  for (const auto& r : rows) ASSERT_TRUE(store->Create(r, y, 0).ok());
  RowSketch sketch(kX, true);
  sketch.CatchUp(*store);
  ASSERT_TRUE(sketch.ready());
  ASSERT_EQ(sketch.rows(), rows.size());
  uint64_t pairs = 0, tight = 0, violations = 0;
  std::mt19937_64 rng(4);
  for (int qi = 0; qi < 120; ++qi) {
    // Queries: replays of stored rows with noise from 0 (exact) to moderate,
    // and fresh samples.
    std::vector<float> q = qi % 4 == 3 ? gen.Sample(0.5f) : rows[(qi * 37) % rows.size()];
    const float eps = qi % 4 == 0 ? 0.0f : qi % 4 == 1 ? 1e-4f : 1e-2f;
    if (qi % 4 != 3)
      for (float& v : q) v += eps * g(rng);
    sketch.Query(q.data());
    ASSERT_TRUE(sketch.has_query());
    for (uint32_t id = 0; id < rows.size(); ++id) {
      const double d = ExactSquaredDistance(store->x(id), q.data(), kX);
      const float lb = sketch.LowerBoundOf(id);
      ++pairs;
      if (!(lb <= 0.9999 * d) || sketch.Prunes(id, static_cast<float>(0.9999 * d))) ++violations;
      if (lb > 0.5 * d) ++tight;
    }
  }
  EXPECT_EQ(violations, 0u) << "a lower bound exceeded the scan's distance";
  // 12 strong directions in 31 sketch dimensions: most of a distance is seen.
  EXPECT_GT(tight, pairs / 2) << tight << " of " << pairs << " pairs: the basis misses the data's directions";
}

// An in-place update of x̄ leaves the old sketch until Resketch: looked up at
// its new mean, the row's stale bound is far above its distance (0), and the
// renewed one is 0.
TEST(RowSketchTest, ResketchFollowsAnInPlaceUpdate) {
  auto store = AnonymousStore(kX);
  ASSERT_NE(store, nullptr);
  LowRank gen(6);
  const std::vector<float> y{0.0f};
  for (uint64_t i = 0; i < RowSketch::kMinRows + 10; ++i) ASSERT_TRUE(store->Create(gen.Sample(0.5f), y, 0).ok());
  RowSketch sketch(kX, true);
  sketch.CatchUp(*store);
  ASSERT_TRUE(sketch.ready());
  const uint32_t id = 1030;
  std::vector<float> far(store->x(id), store->x(id) + kX);
  for (uint32_t k = 0; k < kX; ++k) far[k] += 4.0f * gen.dirs[0][k];
  const AmnesicParams amnesic{};
  for (int i = 0; i < 20; ++i) store->Update(id, far, y, amnesic);
  const std::vector<float> at(store->x(id), store->x(id) + kX);
  sketch.Query(at.data());
  EXPECT_GT(sketch.LowerBoundOf(id), 1.0f) << "the stale sketch should be far from the moved row";
  sketch.Resketch(id, store->x(id));
  sketch.Query(at.data());
  EXPECT_EQ(sketch.LowerBoundOf(id), 0.0f);
  EXPECT_FALSE(sketch.Prunes(id, 0.0f));
}

TEST(RowSketchTest, NonFiniteQueryPrunesNothing) {
  auto store = AnonymousStore(kX);
  ASSERT_NE(store, nullptr);
  LowRank gen(5);
  const std::vector<float> y{0.0f};
  for (uint64_t i = 0; i < RowSketch::kMinRows; ++i) ASSERT_TRUE(store->Create(gen.Sample(0.5f), y, 0).ok());
  RowSketch sketch(kX, true);
  sketch.CatchUp(*store);
  std::vector<float> q = gen.Sample(0.5f);
  q[7] = std::numeric_limits<float>::infinity();
  sketch.Query(q.data());
  EXPECT_FALSE(sketch.has_query());
  EXPECT_FALSE(sketch.Prunes(0, 0.0f));
  q[7] = std::numeric_limits<float>::quiet_NaN();
  sketch.Query(q.data());
  EXPECT_FALSE(sketch.has_query());
  q[7] = 0.0f;
  sketch.Query(q.data());
  EXPECT_TRUE(sketch.has_query());
  EXPECT_FALSE(sketch.Prunes(0, std::numeric_limits<float>::infinity()));
  EXPECT_FALSE(sketch.Prunes(0, std::numeric_limits<float>::quiet_NaN()));
}

IhdrParams SketchParams(float delta_x) {
  IhdrParams p;
  p.delta_x = delta_x;
  return p;
}

uint32_t Bits(float f) { return std::bit_cast<uint32_t>(f); }

// Two trees fed the same stream, one with the sketch and one without, give
// the same answers bit for bit (prototype, distance) with the region and
// backtracking, and the same state; the sketch did skip rows. At δx > 0 the
// stream also updates prototypes in place (their sketches are renewed), and
// the sketched tree is closed and reopened half way (the sketch is rebuilt).
void ExpectSameAnswers(float delta_x, float noise, uint64_t seed) {
  TempDir dir;
  const RegressorShape shape{kX, 4, 0};
  auto with = testing::OpenForTest(RegressorKind::kIhdr, shape, SketchParams(delta_x), dir.sub("with"));
  auto without = testing::OpenForTest(RegressorKind::kIhdr, shape, SketchParams(delta_x));
  ASSERT_NE(with, nullptr);
  ASSERT_NE(without, nullptr);
  auto* plain = dynamic_cast<IhdrRegressor*>(without.get());
  ASSERT_NE(plain, nullptr);
  plain->set_row_sketch(false);
  LowRank gen(seed);
  std::vector<std::vector<float>> seen;
  std::mt19937_64 rng(seed + 1);
  std::normal_distribution<float> g(0.0f, 1.0f);
  int compared = 0, differ = 0;
  uint64_t updates = 0;
  const int n = 5000;
  for (int i = 0; i < n; ++i) {
    if (i == n / 2) {
      ASSERT_TRUE(with->Flush().ok());
      with.reset();
      with = testing::OpenForTest(RegressorKind::kAny, RegressorShape{}, IhdrParams{}, dir.sub("with"));
      ASSERT_NE(with, nullptr);
      const auto* reopened = dynamic_cast<const IhdrRegressor*>(with.get());
      ASSERT_NE(reopened, nullptr);
      ASSERT_TRUE(reopened->row_sketch_ready()) << "the sketch is rebuilt at open";
    }
    // Replays of earlier samples (with a little noise) and new ones.
    std::vector<float> x;
    if (!seen.empty() && i % 3 == 0) {
      x = seen[static_cast<size_t>(rng() % seen.size())];
      for (float& v : x) v += noise * g(rng);
    } else {
      x = gen.Sample(0.5f);
      seen.push_back(x);
    }
    std::vector<float> y(4);
    for (uint32_t k = 0; k < 4; ++k) y[k] = x[k * 7] - gen.offset[k * 7];
    if (i >= static_cast<int>(RowSketch::kMinRows)) {
      const Retrieval a = with->Retrieve(x), b = without->Retrieve(x);
      ++compared;
      if (a.prototype != b.prototype || Bits(a.distance) != Bits(b.distance)) ++differ;
    }
    auto la = with->Learn(x, y), lb = without->Learn(x, y);
    ASSERT_TRUE(la.ok() && lb.ok());
    ASSERT_EQ(la->prototype, lb->prototype);
    ASSERT_EQ(la->created, lb->created);
    if (!la->created) ++updates;
  }
  if (delta_x > 0) {
    // Prototypes walked along the data's strongest direction, one step
    // within δx at a time (each step updates x̄ in place), then looked up at
    // their new means: a sketch left at the old x̄ would prune them there.
    std::vector<float> v = gen.dirs[0];
    float norm = 0;
    for (float f : v) norm += f * f;
    for (float& f : v) f *= 0.9f * delta_x / std::sqrt(norm);
    for (uint32_t p = 0; p < 60; ++p) {
      const uint32_t id = (p * 97) % static_cast<uint32_t>(without->prototype_count());
      for (int step = 0; step < 12; ++step) {
        std::vector<float> x(without->XMean(id).begin(), without->XMean(id).end());
        for (uint32_t k = 0; k < kX; ++k) x[k] += v[k];
        std::vector<float> y(4, 0.0f);
        auto la = with->Learn(x, y), lb = without->Learn(x, y);
        ASSERT_TRUE(la.ok() && lb.ok());
        ASSERT_EQ(la->prototype, lb->prototype);
        if (!la->created) ++updates;
      }
      const std::vector<float> at(without->XMean(id).begin(), without->XMean(id).end());
      const Retrieval a = with->Retrieve(at), b = without->Retrieve(at);
      ++compared;
      if (a.prototype != b.prototype || Bits(a.distance) != Bits(b.distance)) ++differ;
    }
  }
  EXPECT_EQ(differ, 0) << differ << " of " << compared << " answers differ with the sketch";
  EXPECT_EQ(HashOf(*with), HashOf(*without)) << "the sketch changed the state";
  const auto* t = dynamic_cast<const IhdrRegressor*>(with.get());
  ASSERT_NE(t, nullptr);
  EXPECT_GT(t->work().sketch_skips, 0u) << "the sketch skipped no row: it is not used";
  EXPECT_EQ(plain->work().sketch_skips, 0u);
  if (delta_x > 0) {
    EXPECT_GT(updates, 100u) << "the stream must update prototypes in place";
  }
  std::printf("δx %.2f: %d answers compared, %llu updates, %llu rows skipped after the reopen\n", delta_x, compared,
              static_cast<unsigned long long>(updates), static_cast<unsigned long long>(t->work().sketch_skips));
}

TEST(RowSketchTest, SameAnswersAndStateWithAndWithoutTheSketch) { ExpectSameAnswers(0.0f, 1e-3f, 11); }

TEST(RowSketchTest, SameAnswersAndStateWhenPrototypesMoveInPlace) { ExpectSameAnswers(6.0f, 0.15f, 12); }

}  // namespace
}  // namespace sail::engine::ihdr
