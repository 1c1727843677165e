// A Learn that meets a full disk changes nothing (engine/regressor.h,
// docs/ihdr.md "Storage failures"): every Learn first reserves room for what
// it may append (PrepareLearn), so the failure comes before any change, the
// state hash is unchanged, and the same sample learned again once the disk has
// room gives the tree that never saw the fault. Real files through a
// FileSystem whose growth calls fail on demand.
#include <fcntl.h>
#include <linux/fiemap.h>
#include <linux/fs.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>

#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/open_regressor.h"
#include "tests/ihdr/full_disk_fs.h"
#include "tests/ihdr/test_util.h"

namespace sail::engine::ihdr {
namespace {

using testing::FullDiskFs;
using testing::HashOf;
using testing::TempDir;

std::unique_ptr<Regressor> OpenOn(FileSystem* fs, RegressorKind kind, const std::string& dir) {
  RegressorOptions o;
  o.kind = kind;
  o.shape = {48, 6, 16};
  o.directory = dir;
  o.params.delta_x = 1.5f;  // updates within δx as well as creations
  o.params.leaf_capacity = 16;  // many spawns, re-homings and migrations
  o.fs = fs;
  auto r = OpenRegressor(o);
  EXPECT_TRUE(r.ok()) << r.status().ToString();
  return r.ok() ? std::move(r).value() : nullptr;
}

// Whether some byte below the file's size has no block (FIEMAP: fallocated
// but unwritten extents count as allocated, as they should; SEEK_HOLE would
// not do, because ext4 reports those as holes, and st_blocks counts blocks
// past the end too). A file system without FIEMAP (tmpfs) says "no hole":
// FiemapWorks() tells the test whether it can look.
bool FiemapWorks(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return false;
  fiemap fm{};
  fm.fm_length = ~0ull;
  const bool ok = ::ioctl(fd, FS_IOC_FIEMAP, &fm) == 0;
  ::close(fd);
  return ok;
}

bool HasHole(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) return false;
  struct stat st {};
  ::fstat(fd, &st);
  const auto size = static_cast<uint64_t>(st.st_size);
  constexpr uint32_t kExtents = 256;
  std::vector<char> buf(sizeof(fiemap) + kExtents * sizeof(fiemap_extent));
  auto* fm = reinterpret_cast<fiemap*>(buf.data());
  uint64_t at = 0;  // everything below `at` is allocated
  bool hole = false, last = false;
  while (!hole && !last && at < size) {
    std::fill(buf.begin(), buf.end(), 0);
    fm->fm_start = at;
    fm->fm_length = size - at;
    fm->fm_flags = FIEMAP_FLAG_SYNC;
    fm->fm_extent_count = kExtents;
    if (::ioctl(fd, FS_IOC_FIEMAP, fm) != 0) {
      at = size;
      break;
    }
    if (fm->fm_mapped_extents == 0) break;
    for (uint32_t i = 0; i < fm->fm_mapped_extents && !hole; ++i) {
      const fiemap_extent& e = fm->fm_extents[i];
      if (e.fe_logical > at) hole = true;
      at = std::max<uint64_t>(at, e.fe_logical + e.fe_length);
      if ((e.fe_flags & FIEMAP_EXTENT_LAST) != 0) last = true;
    }
  }
  ::close(fd);
  return hole || at < size;
}

// Punches a hole into the last page of the file if that page is all zeros
// (the spare capacity), as a snapshot restore leaves zero pages; true if it
// did.
bool PunchZeroTail(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDWR);
  if (fd < 0) return false;
  struct stat st {};
  ::fstat(fd, &st);
  bool punched = false;
  if (st.st_size >= 2 * 4096) {
    std::vector<char> page(4096);
    const off_t at = st.st_size - 4096;
    if (::pread(fd, page.data(), page.size(), at) == 4096 &&
        std::all_of(page.begin(), page.end(), [](char c) { return c == 0; })) {
      punched = ::fallocate(fd, FALLOC_FL_PUNCH_HOLE | FALLOC_FL_KEEP_SIZE, at, 4096) == 0;

    }
  }
  ::close(fd);
  return punched;
}

struct Case {
  RegressorKind kind;
  bool files;
  bool extend_first;
};

class StorageFailureTest : public ::testing::TestWithParam<Case> {};

TEST_P(StorageFailureTest, LearnThatCannotGrowChangesNothing) {
  const Case c = GetParam();
  TempDir tmp;
  const std::string ref_dir = c.files ? tmp.sub("ref") : "";
  const std::string dir = c.files ? tmp.sub("faulty") : "";
  FullDiskFs fs;
  fs.extend_first = c.extend_first;
  auto ref = OpenOn(DefaultFileSystem(), c.kind, ref_dir);
  auto tree = OpenOn(&fs, c.kind, dir);
  ASSERT_NE(ref, nullptr);
  ASSERT_NE(tree, nullptr);
  const testing::Stream s = testing::Clustered(41, 6000, 48, 6, 60, 0.6f);
  int refused = 0;
  for (size_t i = 0; i < s.x.size(); ++i) {
    auto want = ref->Learn(s.x[i], s.y[i]);
    ASSERT_TRUE(want.ok()) << want.status().ToString();
    // Every growth is refused first: the disk is full until the Learn fails.
    const uint64_t before = HashOf(*tree);
    fs.armed = true;
    const int failures = fs.failures;
    auto got = tree->Learn(s.x[i], s.y[i]);
    fs.armed = false;
    if (!got.ok()) {
      ++refused;
      // ENOSPC from a file, ENOMEM (kIOError) from anonymous memory.
      ASSERT_EQ(got.status().code(), c.files ? StatusCode::kNoSpace : StatusCode::kIOError)
          << got.status().ToString();
      ASSERT_GT(fs.failures, failures);
      ASSERT_EQ(HashOf(*tree), before) << "sample " << i << ": a refused Learn changed the state";
      if (tree->kind() == "ihdr") {
        ASSERT_TRUE(static_cast<IhdrRegressor&>(*tree).CheckInvariants().ok()) << "sample " << i;
      }
      // PrepareLearn alone refuses as well, and changes nothing either.
      fs.armed = true;
      ASSERT_FALSE(tree->PrepareLearn().ok());
      fs.armed = false;
      ASSERT_EQ(HashOf(*tree), before);
      got = tree->Learn(s.x[i], s.y[i]);
      ASSERT_TRUE(got.ok()) << got.status().ToString();
    }
    ASSERT_EQ(got->prototype, want->prototype) << "sample " << i;
    ASSERT_EQ(got->created, want->created) << "sample " << i;
    ASSERT_EQ(got->distance, want->distance) << "sample " << i;
  }
  EXPECT_EQ(HashOf(*tree), HashOf(*ref));
  // The stream grows every arena many times, and each growth was refused once.
  EXPECT_GE(refused, 10);
  if (tree->kind() == "ihdr") {
    auto& t = static_cast<IhdrRegressor&>(*tree);
    EXPECT_TRUE(t.CheckInvariants().ok()) << t.CheckInvariants().ToString();
    EXPECT_GT(t.Stats().nodes, 50u);
    EXPECT_GT(t.migrations() + t.sync_rehomes(), 0u);
    // No Learn restructured more than the headroom.
    EXPECT_EQ(t.unreserved_growths(), 0u);
  }
  // The same answers, and (from files) the same tree after a reopen.
  for (size_t i = 0; i < s.x.size(); i += 97) {
    EXPECT_EQ(tree->Retrieve(s.x[i]).prototype, ref->Retrieve(s.x[i]).prototype);
  }
  if (c.files) {
    const bool see_holes = FiemapWorks(dir + "/prototypes.arena");
    if (!see_holes) std::printf("[ info ] no FIEMAP under %s: holes are not checked\n", dir.c_str());
    // A refused growth may have left a file long and sparse; the next one
    // allocated it again, so no file has a hole that a write through the
    // mapping could meet on a full disk (SIGBUS).
    ASSERT_TRUE(tree->Flush().ok());
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".arena") {
        EXPECT_FALSE(see_holes && HasHole(e.path().string())) << e.path();
      }
    }
    const uint64_t h = HashOf(*ref);
    tree.reset();
    // A restored file has holes where its snapshot had zero pages: the reopen
    // allocates them, before any write through the mapping could meet one.
    int punched = 0;
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".arena" && PunchZeroTail(e.path().string())) {
        ASSERT_TRUE(!see_holes || HasHole(e.path().string())) << e.path();
        ++punched;
      }
    }
    EXPECT_GT(punched, 0);
    auto re = testing::Reopen(dir);
    ASSERT_TRUE(re.ok()) << re.status().ToString();
    EXPECT_EQ(HashOf(**re), h);
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".arena") {
        EXPECT_FALSE(see_holes && HasHole(e.path().string())) << "after the reopen: " << e.path();
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(All, StorageFailureTest,
                         ::testing::Values(Case{RegressorKind::kIhdr, true, false},
                                           Case{RegressorKind::kIhdr, true, true},
                                           Case{RegressorKind::kIhdr, false, false},
                                           Case{RegressorKind::kNearestNeighbor, true, true}),
                         [](const ::testing::TestParamInfo<Case>& i) {
                           std::string n = i.param.kind == RegressorKind::kIhdr ? "Ihdr" : "Nn";
                           n += i.param.files ? "Files" : "Anonymous";
                           if (i.param.extend_first) n += "Sparse";
                           return n;
                         });

}  // namespace
}  // namespace sail::engine::ihdr
