// A Learn that meets a full disk changes nothing (engine/regressor.h,
// docs/ihdr.md "Storage failures"): every Learn first reserves room for what
// it may append (PrepareLearn), so the failure comes before any change, the
// state hash is unchanged, and the same sample learned again once the disk has
// room gives the tree that never saw the fault. Real files through a
// FileSystem whose growth calls fail on demand.
#include <sys/stat.h>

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

// Whether some of the file is not allocated (st_blocks counts allocated
// blocks, fallocated ones included; SEEK_HOLE would not do, because ext4
// reports fallocated but unwritten extents as holes).
bool HasHole(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return false;
  return static_cast<uint64_t>(st.st_blocks) * 512 < static_cast<uint64_t>(st.st_size);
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
    // A refused growth may have left a file long and sparse; the next one
    // allocated it again, so no file has a hole that a write through the
    // mapping could meet on a full disk (SIGBUS).
    ASSERT_TRUE(tree->Flush().ok());
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() == ".arena") {
        EXPECT_FALSE(HasHole(e.path().string())) << e.path();
      }
    }
    const uint64_t h = HashOf(*ref);
    tree.reset();
    auto re = testing::Reopen(dir);
    ASSERT_TRUE(re.ok()) << re.status().ToString();
    EXPECT_EQ(HashOf(**re), h);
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
