#include "storage/paged_file.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <string>
#include <vector>

#include "storage/pread_paged_file.h"
#include "storage/snapshot_store.h"
#include "tests/storage/test_util.h"

namespace sail::storage {
namespace {

using testing::TempDir;

TEST(MappedPagedFileTest, RejectsBadNamesAndPageSizes) {
  TempDir d;
  Env* env = Env::Default();
  for (const char* bad : {"", ".hidden", "a/b/c", "a/.b", "/a", "a/", "sp ace", "x\n"}) {
    EXPECT_EQ(MappedPagedFile::Open(env, d.path(), bad, 4096).status().code(), StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_FALSE(IsValidPagedFileName(std::string(129, 'a')));
  EXPECT_TRUE(IsValidPagedFileName("r_tree.level-2.nodes"));
  for (uint32_t ps : {0u, 1000u, 4097u, 2u << 20}) {
    EXPECT_EQ(MappedPagedFile::Open(env, d.path(), "f", ps).status().code(), StatusCode::kInvalidArgument) << ps;
  }
}

TEST(MappedPagedFileTest, DirtyTrackingAndResize) {
  TempDir d;
  auto f = MappedPagedFile::Open(Env::Default(), d.path(), "f", 4096);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  EXPECT_EQ((*f)->size(), 0u);
  EXPECT_TRUE((*f)->DirtyPages().empty());
  ASSERT_SAIL_OK((*f)->Resize(3 * 4096 + 10));  // 4 pages, all new -> dirty
  EXPECT_EQ((*f)->DirtyPages(), (std::vector<uint64_t>{0, 1, 2, 3}));
  (*f)->ClearDirty();
  (*f)->Write(4095, "ab");  // straddles pages 0 and 1
  (*f)->MarkDirty(3 * 4096, 1);
  EXPECT_EQ((*f)->DirtyPages(), (std::vector<uint64_t>{0, 1, 3}));
  (*f)->ClearDirty();
  ASSERT_SAIL_OK((*f)->Resize(2 * 4096 + 1));  // shrink: the new partial page 2 is dirty, page 3 is gone
  EXPECT_EQ((*f)->DirtyPages(), (std::vector<uint64_t>{2}));
  (*f)->ClearDirty();
  ASSERT_SAIL_OK((*f)->Resize(70 * 4096));  // grow past one bitmap word
  auto dirty = (*f)->DirtyPages();
  ASSERT_EQ(dirty.size(), 68u);
  EXPECT_EQ(dirty.front(), 2u);
  EXPECT_EQ(dirty.back(), 69u);
  // Content survives the remaps and reaches the file.
  std::string page(4096, 'x');
  ASSERT_SAIL_OK((*f)->ReadPage(0, page.data()));
  EXPECT_EQ(page[4095], 'a');
  ASSERT_SAIL_OK((*f)->ReadPage(1, page.data()));
  EXPECT_EQ(page[0], 'b');
  ASSERT_SAIL_OK((*f)->Sync());
  EXPECT_EQ((*f)->ReadPage(70, page.data()).code(), StatusCode::kOutOfRange);
  f->reset();
  std::string disk;
  ASSERT_SAIL_OK(Env::Default()->ReadFileToString(d.Sub("f"), &disk));
  EXPECT_EQ(disk.size(), 70u * 4096);
  EXPECT_EQ(disk.substr(4095, 2), "ab");
  // Reopen: the dirty set starts empty, the content is there.
  auto g = MappedPagedFile::Open(Env::Default(), d.path(), "f", 4096);
  ASSERT_TRUE(g.ok());
  EXPECT_TRUE((*g)->DirtyPages().empty());
  std::string p0(4096, '\0');
  ASSERT_SAIL_OK((*g)->ReadPage(0, p0.data()));
  EXPECT_EQ(p0[4095], 'a');
}

// A failed truncate leaves the file mapped and usable (it used to unmap first
// and leave data() null: the next Write or ReadPage dereferenced it).
TEST(MappedPagedFileTest, FailedResizeKeepsTheFileUsable) {
  TempDir d;
  FaultInjectionEnv env(Env::Default());
  auto f = MappedPagedFile::Open(&env, d.path(), "f", 4096);
  ASSERT_TRUE(f.ok()) << f.status().ToString();
  ASSERT_SAIL_OK((*f)->Resize(2 * 4096));
  (*f)->Write(10, "before");
  (*f)->ClearDirty();
  env.SetError(FaultOp::kTruncate, EIO);
  EXPECT_EQ((*f)->Resize(8 * 4096).code(), StatusCode::kIOError);
  EXPECT_EQ((*f)->Resize(4096).code(), StatusCode::kIOError);
  env.ClearFaults();
  EXPECT_EQ((*f)->size(), 2u * 4096);
  ASSERT_NE((*f)->data(), nullptr);
  EXPECT_TRUE((*f)->DirtyPages().empty());
  (*f)->Write(4096 + 1, "after");
  std::string page(4096, '\0');
  ASSERT_SAIL_OK((*f)->ReadPage(0, page.data()));
  EXPECT_EQ(page.substr(10, 6), "before");
  ASSERT_SAIL_OK((*f)->ReadPage(1, page.data()));
  EXPECT_EQ(page.substr(1, 5), "after");
  ASSERT_SAIL_OK((*f)->Resize(3 * 4096));
  EXPECT_EQ((*f)->DirtyPages(), (std::vector<uint64_t>{1, 2}));
}

TEST(MappedPagedFileTest, PartialLastPageReadsZeroPadded) {
  TempDir d;
  auto f = MappedPagedFile::Open(Env::Default(), d.path(), "f", 8192);
  ASSERT_TRUE(f.ok());
  ASSERT_SAIL_OK((*f)->Resize(8192 + 100));
  (*f)->Write(8192, std::string(100, 'z'));
  std::string page(8192, 'x');
  ASSERT_SAIL_OK((*f)->ReadPage(1, page.data()));
  EXPECT_EQ(page.substr(0, 100), std::string(100, 'z'));
  EXPECT_EQ(page.substr(100), std::string(8092, '\0'));
}

}  // namespace
}  // namespace sail::storage

namespace sail::storage {
namespace {

// An owner with its own MAP_SHARED mapping and chunk-granular change
// tracking (the shape of an IHDR Arena), snapshotted through PreadPagedFile.
TEST(PreadPagedFileTest, SnapshotsAFileWrittenThroughSomeoneElsesMapping) {
  TempDir d;
  Env* env = Env::Default();
  ASSERT_SAIL_OK(env->CreateDirIfMissing(d.Sub("live")));
  const std::string path = d.Sub("live/protos.arena");
  constexpr uint64_t kHeader = 4096, kChunk = 3 * 2160;  // 3 records of 2160 bytes per chunk
  ASSERT_SAIL_OK(env->WriteFileAtomically(path, std::string(kHeader + 40 * kChunk, '\0')));
  auto map = env->MapFile(path, 0, kHeader + 40 * kChunk, true);
  ASSERT_TRUE(map.ok());
  std::vector<bool> owner_dirty(40, false);
  int cleared = 0;
  auto pf = PreadPagedFile::Open(env, path, "protos.arena", 4096, [&] {
    ++cleared;
    std::fill(owner_dirty.begin(), owner_dirty.end(), false);
  });
  ASSERT_TRUE(pf.ok()) << pf.status().ToString();
  auto write_chunk = [&](uint64_t c, char v) {
    std::memset((*map)->data() + kHeader + c * kChunk, v, kChunk);
    owner_dirty[c] = true;
  };
  auto report = [&] {
    (*pf)->MarkDirty(0, kHeader);
    for (uint64_t c = 0; c < owner_dirty.size(); ++c) {
      if (owner_dirty[c]) (*pf)->MarkDirty(kHeader + c * kChunk, kChunk);
    }
  };
  auto store = SnapshotStore::Open(env, d.Sub("store"));
  ASSERT_TRUE(store.ok());
  for (uint64_t c = 0; c < 40; ++c) write_chunk(c, static_cast<char>('a' + c % 26));
  std::memcpy((*map)->data(), "HDR1", 4);
  report();
  std::vector<PagedFile*> files = {pf->get()};
  SnapshotMeta m;
  auto s1 = (*store)->Create(files, m);
  ASSERT_TRUE(s1.ok()) << s1.status().ToString();
  EXPECT_EQ(cleared, 1);
  std::string disk;
  ASSERT_SAIL_OK(env->ReadFileToString(path, &disk));
  auto c1 = (*store)->ReadFileContent(s1->id, "protos.arena");
  ASSERT_TRUE(c1.ok());
  EXPECT_EQ(*c1, disk);
  // Change one chunk: only the pages it overlaps (plus the header page) are examined.
  write_chunk(17, 'Z');
  std::memcpy((*map)->data(), "HDR2", 4);
  report();
  CreateStats st;
  auto s2 = (*store)->Create(files, m, true, &st);
  ASSERT_TRUE(s2.ok());
  const uint64_t first = (kHeader + 17 * kChunk) / 4096, last = (kHeader + 18 * kChunk - 1) / 4096;
  EXPECT_EQ(st.pages_examined, 1 + (last - first + 1));
  ASSERT_SAIL_OK(env->ReadFileToString(path, &disk));
  auto c2 = (*store)->ReadFileContent(s2->id, "protos.arena");
  ASSERT_TRUE(c2.ok());
  EXPECT_EQ(*c2, disk);
  // The owner grows the file: Refresh picks up the size; new pages are captured.
  map->reset();
  ASSERT_SAIL_OK(env->TruncateFile(path, kHeader + 50 * kChunk));
  ASSERT_SAIL_OK((*pf)->Refresh());
  EXPECT_EQ((*pf)->size(), kHeader + 50 * kChunk);
  auto s3 = (*store)->Create(files, m);
  ASSERT_TRUE(s3.ok());
  ASSERT_SAIL_OK(env->ReadFileToString(path, &disk));
  EXPECT_EQ(*(*store)->ReadFileContent(s3->id, "protos.arena"), disk);
  // Shrinking without Refresh is reported, not read as garbage.
  ASSERT_SAIL_OK(env->TruncateFile(path, 4096));
  (*pf)->MarkAllDirty();
  auto bad = (*store)->Create(files, m);
  EXPECT_EQ(bad.status().code(), StatusCode::kFailedPrecondition) << bad.status().ToString();
  EXPECT_EQ(PreadPagedFile::Open(env, d.Sub("nope"), "nope", 4096).status().code(), StatusCode::kNotFound);
}

}  // namespace
}  // namespace sail::storage
