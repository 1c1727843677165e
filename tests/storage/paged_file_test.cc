#include "storage/paged_file.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "tests/storage/test_util.h"

namespace sail::storage {
namespace {

using testing::TempDir;

TEST(MappedPagedFileTest, RejectsBadNamesAndPageSizes) {
  TempDir d;
  Env* env = Env::Default();
  for (const char* bad : {"", ".hidden", "a/b", "sp ace", "x\n"}) {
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
