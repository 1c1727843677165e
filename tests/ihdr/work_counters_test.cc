// IhdrRegressor::work() and Spine(): the benchmark diagnostics of
// bench/agent/stress_probe (docs/experiments.md §7, Session 6). They count
// what the tree did and describe its shape; they are not state.
#include <gtest/gtest.h>

#include "engine/ihdr/ihdr.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::Clustered;
using testing::HashOf;
using testing::OpenForTest;

IhdrParams SmallParams() {
  IhdrParams p;
  p.delta_x = 0.5f;
  p.leaf_capacity = 16;  // a few levels from a few thousand samples
  return p;
}

TEST(IhdrWorkCounters, CountSearchesLearnsAndCreations) {
  const RegressorShape shape{16, 2, 0};
  auto r = OpenForTest(RegressorKind::kIhdr, shape, SmallParams());
  ASSERT_NE(r, nullptr);
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  ASSERT_NE(t, nullptr);
  const auto s = Clustered(7, 3000, shape.x_dim, shape.y_dim, 40, 0.05f);
  for (size_t i = 0; i < s.x.size(); ++i) {
    (void)r->Retrieve(s.x[i]);
    ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
  }
  const auto& w = t->work();
  // Every Retrieve follows a Learn (which invalidates the cached search) and
  // every Learn reuses the Retrieve's search: one search per sample.
  EXPECT_EQ(w.searches, s.x.size());
  EXPECT_EQ(w.learns, s.x.size());
  EXPECT_EQ(w.creates, r->prototype_count());
  EXPECT_LT(w.creates, w.learns);  // clustered: many samples update a prototype
  EXPECT_GT(w.spawns, 0u);
  EXPECT_GE(w.depth_sum, w.searches);  // at least the root level per search
  EXPECT_GT(w.nodes_scored, 0u);
  EXPECT_GE(w.leaf_reads, w.leaves_scanned);
  EXPECT_GT(w.leaves_scanned, 0u);
  // The same input again: the cached search, no new one.
  (void)r->Retrieve(s.x.back());
  const uint64_t before = t->work().searches;
  (void)r->Retrieve(s.x.back());
  EXPECT_EQ(t->work().searches, before);
}

// Backtracking's counters: at most set_backtrack(N) non-empty leaves per
// backtracking Retrieve, every read counted, and none at all with it off.
TEST(IhdrWorkCounters, CountBacktracking) {
  const RegressorShape shape{16, 2, 0};
  for (uint32_t leaves : {0u, 3u}) {
    SCOPED_TRACE(leaves);
    auto r = OpenForTest(RegressorKind::kIhdr, shape, SmallParams());
    ASSERT_NE(r, nullptr);
    auto* t = dynamic_cast<IhdrRegressor*>(r.get());
    ASSERT_NE(t, nullptr);
    t->set_backtrack(leaves);
    const auto s = Clustered(7, 3000, shape.x_dim, shape.y_dim, 40, 0.3f);
    for (size_t i = 0; i < s.x.size(); ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
    const auto q = Clustered(8, 400, shape.x_dim, shape.y_dim, 40, 0.3f);
    for (const auto& x : q.x) (void)r->Retrieve(x);
    const auto& w = t->work();
    if (leaves == 0) {
      EXPECT_EQ(w.backtracks, 0u);
      EXPECT_EQ(w.bt_nodes + w.bt_leaves + w.bt_reads, 0u);
      continue;
    }
    EXPECT_GT(w.backtracks, 0u);
    EXPECT_LE(w.backtracks, q.x.size());
    EXPECT_GT(w.bt_leaves, 0u);
    EXPECT_LE(w.bt_leaves, uint64_t{leaves} * w.backtracks);
    EXPECT_GE(w.bt_reads, w.bt_leaves);  // a scanned leaf is never empty
    EXPECT_LE(w.bt_reads, w.bt_leaves * SmallParams().leaf_capacity * 2);
  }
}

TEST(IhdrWorkCounters, AreNotState) {
  const RegressorShape shape{16, 2, 0};
  auto a = OpenForTest(RegressorKind::kIhdr, shape, SmallParams());
  auto b = OpenForTest(RegressorKind::kIhdr, shape, SmallParams());
  ASSERT_NE(a, nullptr);
  ASSERT_NE(b, nullptr);
  const auto s = Clustered(11, 1500, shape.x_dim, shape.y_dim, 30, 0.6f);
  for (size_t i = 0; i < s.x.size(); ++i) {
    ASSERT_TRUE(a->Learn(s.x[i], s.y[i]).ok());
    // b does extra retrievals (other inputs): more work, the same tree.
    (void)b->Retrieve(s.x[(i * 7) % s.x.size()]);
    ASSERT_TRUE(b->Learn(s.x[i], s.y[i]).ok());
  }
  const auto* ta = dynamic_cast<const IhdrRegressor*>(a.get());
  const auto* tb = dynamic_cast<const IhdrRegressor*>(b.get());
  ASSERT_TRUE(ta != nullptr && tb != nullptr);
  const uint64_t sa = ta->work().searches, sb = tb->work().searches;
  EXPECT_LT(sa, sb);
  EXPECT_EQ(HashOf(*a), HashOf(*b));
}

TEST(IhdrSpine, FollowsTheLargestChildDownToALeaf) {
  const RegressorShape shape{16, 2, 0};
  auto r = OpenForTest(RegressorKind::kIhdr, shape, SmallParams());
  ASSERT_NE(r, nullptr);
  auto* t = dynamic_cast<IhdrRegressor*>(r.get());
  ASSERT_NE(t, nullptr);
  EXPECT_TRUE(t->Spine().empty());  // a root leaf
  const auto s = Clustered(3, 4000, shape.x_dim, shape.y_dim, 60, 0.6f);
  for (size_t i = 0; i < s.x.size(); ++i) ASSERT_TRUE(r->Learn(s.x[i], s.y[i]).ok());
  ASSERT_TRUE(t->CheckInvariants().ok());
  const auto spine = t->Spine();
  const TreeStats st = r->Stats();
  ASSERT_GE(st.depth, 2u);
  ASSERT_FALSE(spine.empty());
  EXPECT_LE(spine.size(), st.depth - 1);
  EXPECT_EQ(spine[0].prototypes, r->prototype_count());
  for (size_t i = 0; i < spine.size(); ++i) {
    EXPECT_GT(spine[i].largest_share, 0.0);
    EXPECT_LE(spine[i].largest_share, 1.0);
    if (i > 0) {
      // Each level holds what its parent's largest child held.
      EXPECT_NEAR(static_cast<double>(spine[i].prototypes),
                  spine[i - 1].largest_share * static_cast<double>(spine[i - 1].prototypes), 1e-6);
    }
  }
}

}  // namespace
}  // namespace sail::engine::ihdr
