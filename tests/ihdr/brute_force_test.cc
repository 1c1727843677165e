#include "engine/ihdr/brute_force.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engine/ihdr/open_regressor.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::RandomVector;
using testing::TempDir;

std::unique_ptr<Regressor> MakeNn(RegressorShape shape, float delta_x, const std::string& dir = "") {
  RegressorOptions o;
  o.kind = RegressorKind::kNearestNeighbor;
  o.shape = shape;
  o.directory = dir;
  o.params.delta_x = delta_x;
  auto r = OpenRegressor(o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return std::move(r).value();
}

TEST(BruteForceTest, EmptyRetrieveFindsNothing) {
  auto r = MakeNn({4, 2, 0}, 1.0f);
  const std::vector<float> x(4, 0.0f);
  EXPECT_FALSE(r->Retrieve(x).found());
  EXPECT_EQ(r->prototype_count(), 0u);
}

TEST(BruteForceTest, OneInstanceRecallIsExact) {
  std::mt19937_64 rng(1);
  auto r = MakeNn({16, 3, 8}, 0.5f);
  std::vector<std::vector<float>> xs, ys;
  for (int i = 0; i < 200; ++i) {
    xs.push_back(RandomVector(rng, 16));
    ys.push_back(RandomVector(rng, 3));
    auto l = r->Learn(xs.back(), ys.back());
    ASSERT_TRUE(l.ok());
    EXPECT_TRUE(l->created);
    EXPECT_EQ(l->prototype, static_cast<uint32_t>(i));
  }
  for (int i = 0; i < 200; ++i) {
    Retrieval got = r->Retrieve(xs[i]);
    ASSERT_EQ(got.prototype, static_cast<uint32_t>(i));
    EXPECT_EQ(got.distance, 0.0f);
    EXPECT_TRUE(std::equal(ys[i].begin(), ys[i].end(), got.y_mean.begin()));
    EXPECT_EQ(got.payload.size(), 8u);
  }
}

TEST(BruteForceTest, NearSampleUpdatesWithAmnesicWeights) {
  auto r = MakeNn({2, 1, 0}, 1.0f);
  ASSERT_TRUE(r->Learn(std::vector<float>{0, 0}, std::vector<float>{0}).ok());
  auto l = r->Learn(std::vector<float>{0.5f, 0}, std::vector<float>{1});
  ASSERT_TRUE(l.ok());
  EXPECT_FALSE(l->created);
  EXPECT_FLOAT_EQ(l->distance, 0.5f);
  // n = 2 < t1: plain average.
  EXPECT_FLOAT_EQ(r->XMean(0)[0], 0.25f);
  EXPECT_FLOAT_EQ(r->YMean(0)[0], 0.5f);
  auto far = r->Learn(std::vector<float>{3, 0}, std::vector<float>{7});
  ASSERT_TRUE(far.ok());
  EXPECT_TRUE(far->created);
  EXPECT_EQ(far->prototype, 1u);
}

TEST(BruteForceTest, ReopenGivesSameStateAndFlippedByteIsCorruption) {
  TempDir tmp;
  const std::string dir = tmp.sub("m");
  std::mt19937_64 rng(7);
  uint64_t hash_before;
  {
    auto r = MakeNn({8, 2, 4}, 0.1f, dir);
    for (int i = 0; i < 100; ++i) ASSERT_TRUE(r->Learn(RandomVector(rng, 8), RandomVector(rng, 2)).ok());
    r->Payload(3)[0] = std::byte{42};
    Hasher h;
    r->HashState(h);
    hash_before = h.Digest();
  }
  {
    RegressorOptions o;
    o.kind = RegressorKind::kAny;
    o.directory = dir;
    auto r = OpenRegressor(o);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    Hasher h;
    (*r)->HashState(h);
    EXPECT_EQ(h.Digest(), hash_before);
    EXPECT_EQ((*r)->Payload(3)[0], std::byte{42});
  }
  // Flip one byte in the middle of the records.
  {
    FILE* f = std::fopen((dir + "/prototypes.arena").c_str(), "r+b");
    ASSERT_NE(f, nullptr);
    std::fseek(f, 4096 + 1000, SEEK_SET);
    int c = std::fgetc(f);
    std::fseek(f, 4096 + 1000, SEEK_SET);
    std::fputc(c ^ 0x10, f);
    std::fclose(f);
  }
  RegressorOptions o;
  o.kind = RegressorKind::kAny;
  o.directory = dir;
  auto r = OpenRegressor(o);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kCorruption) << r.status().ToString();
}

}  // namespace
}  // namespace sail::engine::ihdr
