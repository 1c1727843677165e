#include "storage/catalog.h"

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <string>

#include "tests/storage/test_util.h"
#include "util/env.h"

namespace sail::storage {
namespace {

using testing::Child;
using testing::TempDir;

SnapshotRow Row(uint32_t segment, int64_t tick) {
  SnapshotRow r;
  r.label = "epoch-" + std::to_string(tick);
  r.kind = "epoch";
  r.tick = tick;
  r.created_ms = 1700000000000 + tick;
  r.bytes = 1u << 20;
  r.written_bytes = 4096;
  r.state_hash = 0xfedcba9876543210ull ^ static_cast<uint64_t>(tick);  // top bit set: unsigned round trip
  r.journal_seq = static_cast<uint64_t>(tick) * 3;
  r.segment = segment;
  r.manifest_offset = 8192;
  r.manifest_length = 100;
  r.manifest_checksum = 0x8000000000000001ull;
  r.page_count = 256;
  r.keys = std::string("k\0eys", 5);
  r.app_meta = "meta";
  return r;
}

TEST(CatalogTest, CommitListGetHead) {
  TempDir d;
  auto c = Catalog::Open(d.Sub("catalog.db"));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  auto head = (*c)->GetHead();
  ASSERT_TRUE(head.ok());
  EXPECT_FALSE(head->has_value());
  auto id1 = (*c)->CommitSnapshot(Row(1, 10), 4096, true);
  ASSERT_TRUE(id1.ok()) << id1.status().ToString();
  SnapshotRow r2 = Row(2, 20);
  r2.parent = *id1;
  auto id2 = (*c)->CommitSnapshot(r2, 4096, false);
  ASSERT_TRUE(id2.ok());
  EXPECT_GT(*id2, *id1);
  head = (*c)->GetHead();
  ASSERT_TRUE(head.ok() && head->has_value());
  EXPECT_EQ(**head, (Head{*id1, 30}));
  auto got = (*c)->GetSnapshot(*id2);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->label, "epoch-20");
  EXPECT_EQ(got->parent, *id1);
  EXPECT_EQ(got->state_hash, r2.state_hash);
  EXPECT_EQ(got->manifest_checksum, r2.manifest_checksum);
  EXPECT_EQ(got->keys, r2.keys);
  EXPECT_EQ(got->app_meta, "meta");
  auto list = (*c)->ListSnapshots();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 2u);
  EXPECT_TRUE((*list)[0].keys.empty());  // without blobs
  EXPECT_EQ((*c)->GetSnapshot(999).status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*c)->SetHead(Head{999, 0}).code(), StatusCode::kNotFound);
  ASSERT_SAIL_OK((*c)->SetHead(Head{*id2, 77}));
  // The head cannot be deleted; others can; ids are never reused.
  const uint64_t del[] = {*id2};
  EXPECT_EQ((*c)->DeleteSnapshots(del).code(), StatusCode::kFailedPrecondition);
  const uint64_t del1[] = {*id1};
  ASSERT_SAIL_OK((*c)->DeleteSnapshots(del1));
  auto id3 = (*c)->CommitSnapshot(Row(3, 30), 4096, true);
  ASSERT_TRUE(id3.ok());
  EXPECT_GT(*id3, *id2);
  auto segs = (*c)->ListSegments();
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), 3u);
  auto max = (*c)->MaxSegmentId();
  ASSERT_TRUE(max.ok());
  EXPECT_EQ(*max, 3u);
  // A segment a snapshot still uses cannot be deleted (foreign key).
  const uint32_t used[] = {3};
  EXPECT_FALSE((*c)->DeleteSegments(used).ok());
  const uint32_t unused[] = {1};
  ASSERT_SAIL_OK((*c)->DeleteSegments(unused));
}

TEST(CatalogTest, ReopenKeepsEverythingAndRefusesNewerSchema) {
  TempDir d;
  uint64_t id = 0;
  {
    auto c = Catalog::Open(d.Sub("catalog.db"));
    ASSERT_TRUE(c.ok());
    auto r = (*c)->CommitSnapshot(Row(1, 5), 4096, true);
    ASSERT_TRUE(r.ok());
    id = *r;
  }
  {
    auto c = Catalog::Open(d.Sub("catalog.db"));
    ASSERT_TRUE(c.ok());
    auto head = (*c)->GetHead();
    ASSERT_TRUE(head.ok() && head->has_value());
    EXPECT_EQ((*head)->snapshot_id, id);
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(d.Sub("catalog.db").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "PRAGMA user_version=2", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  auto c = Catalog::Open(d.Sub("catalog.db"));
  EXPECT_EQ(c.status().code(), StatusCode::kUnsupported) << c.status().ToString();
}

TEST(CatalogTest, NotADatabaseIsReported) {
  TempDir d;
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(d.Sub("catalog.db"), std::string(8192, 'x')));
  auto c = Catalog::Open(d.Sub("catalog.db"));
  EXPECT_FALSE(c.ok());
  EXPECT_EQ(c.status().code(), StatusCode::kCorruption) << c.status().ToString();
}

// A real crash inside a transaction: a child process inserts a large
// snapshot row (big enough to spill uncommitted pages into the WAL) and is
// killed -9 just before COMMIT. Reopening recovers the committed state.
TEST(CatalogTest, KillNineMidTransactionRecoversOnReopen) {
  TempDir d;
  uint64_t committed = 0;
  {
    auto c = Catalog::Open(d.Sub("catalog.db"));
    ASSERT_TRUE(c.ok());
    auto r = (*c)->CommitSnapshot(Row(1, 1), 4096, true);
    ASSERT_TRUE(r.ok());
    committed = *r;
  }
  for (int round = 0; round < 3; ++round) {
    Child child([&](int fd) {
      auto c = Catalog::Open(d.Sub("catalog.db"));
      if (!c.ok()) ::_exit(2);
      (*c)->TEST_SetBeforeCommitHook([fd] {
        Child::Report(fd, 1);
        for (;;) ::pause();  // killed here, mid-transaction
      });
      SnapshotRow big = Row(static_cast<uint32_t>(100 + round), 1000 + round);
      big.app_meta = std::string(8u << 20, 'm');  // > SQLite's page cache: frames reach the WAL
      (void)(*c)->CommitSnapshot(big, 4096, true);
      ::_exit(6);
    });
    uint64_t v = 0;
    ASSERT_TRUE(child.ReadReport(&v));
    // The uncommitted transaction really reached the disk (WAL frames).
    auto wal = Env::Default()->GetFileSize(d.Sub("catalog.db-wal"));
    ASSERT_TRUE(wal.ok());
    EXPECT_GT(*wal, 4u << 20);
    child.Kill();
    auto c = Catalog::Open(d.Sub("catalog.db"));
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    auto list = (*c)->ListSnapshots();
    ASSERT_TRUE(list.ok());
    ASSERT_EQ(list->size(), 1u + static_cast<size_t>(round));
    auto head = (*c)->GetHead();
    ASSERT_TRUE(head.ok() && head->has_value());
    EXPECT_EQ((*head)->snapshot_id, committed);
    auto segs = (*c)->ListSegments();
    ASSERT_TRUE(segs.ok());
    EXPECT_EQ(segs->size(), 1u + static_cast<size_t>(round));
    // The catalog works after recovery.
    auto r = (*c)->CommitSnapshot(Row(static_cast<uint32_t>(2 + round), 2 + round), 4096, true);
    ASSERT_TRUE(r.ok()) << r.status().ToString();
    committed = *r;
  }
}

}  // namespace
}  // namespace sail::storage
