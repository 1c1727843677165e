#include "storage/snapshot_store.h"

#include <gtest/gtest.h>

#include <future>

#include <cerrno>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "storage/paged_file.h"
#include "storage/pread_paged_file.h"
#include "tests/storage/test_util.h"

namespace sail::storage {
namespace {

using testing::Bytes;
using testing::Child;
using testing::TempDir;

using Content = std::map<std::string, std::string>;  // file name -> bytes

struct FileSpec {
  std::string name;
  uint32_t page_size;
  uint64_t size;
};

const std::vector<FileSpec> kSpecs = {
    {"r_tree.nodes", 4096, 40 * 4096 + 123},  // partial last page
    {"p_tree.protos", 16384, 8 * 16384},
    {"level2.arena", 4096, 17 * 4096},
};

// A live directory of MappedPagedFiles plus helpers; the store may use a
// different Env (fault injection) than the live files (always real).
class Live {
 public:
  explicit Live(std::string dir) : dir_(std::move(dir)) {}
  void Open(const std::vector<FileSpec>& specs) {
    files_.clear();
    ASSERT_SAIL_OK(Env::Default()->CreateDirIfMissing(dir_));
    for (const FileSpec& s : specs) {
      auto f = MappedPagedFile::Open(Env::Default(), dir_, s.name, s.page_size);
      ASSERT_TRUE(f.ok()) << f.status().ToString();
      files_.push_back(std::move(*f));
    }
  }
  void Close() { files_.clear(); }
  MappedPagedFile* Get(const std::string& name) {
    for (auto& f : files_) {
      if (f->name() == name) return f.get();
    }
    return nullptr;
  }
  std::vector<PagedFile*> Ptrs() {
    std::vector<PagedFile*> p;
    for (auto& f : files_) p.push_back(f.get());
    return p;
  }
  Content Read() {
    Content c;
    auto kids = Env::Default()->GetChildren(dir_);
    EXPECT_TRUE(kids.ok());
    for (const std::string& n : *kids) {
      std::string s;
      EXPECT_TRUE(Env::Default()->ReadFileToString(dir_ + "/" + n, &s).ok());
      c[n] = s;
    }
    return c;
  }
  const std::string& dir() const { return dir_; }
  std::vector<std::unique_ptr<MappedPagedFile>>& files() { return files_; }

 private:
  std::string dir_;
  std::vector<std::unique_ptr<MappedPagedFile>> files_;
};

Content SnapshotContent(SnapshotStore* store, uint64_t id) {
  Content c;
  auto files = store->Files(id);
  EXPECT_TRUE(files.ok()) << files.status().ToString();
  if (!files.ok()) return c;
  for (const auto& f : *files) {
    auto data = store->ReadFileContent(id, f.name);
    EXPECT_TRUE(data.ok()) << data.status().ToString();
    if (data.ok()) c[f.name] = *data;
  }
  return c;
}

// Writes `count` random ranges (deterministic from seed) into the files.
void ScribbleAt(Live* live, uint64_t seed, int count) {
  std::mt19937_64 rng(seed);
  for (int i = 0; i < count; ++i) {
    auto& f = live->files()[rng() % live->files().size()];
    if (f->size() == 0) continue;
    const uint64_t len = 1 + rng() % 300;
    const uint64_t off = rng() % (f->size() - std::min<uint64_t>(len, f->size()) + 1);
    f->Write(off, Bytes(rng(), std::min<uint64_t>(len, f->size() - off)));
  }
}

void Resize(Live* live) {
  for (const FileSpec& s : kSpecs) ASSERT_SAIL_OK(live->Get(s.name)->Resize(s.size));
}

class SnapshotStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    live_ = std::make_unique<Live>(dir_.Sub("live"));
    live_->Open(kSpecs);
    Resize(live_.get());
  }
  std::unique_ptr<SnapshotStore> OpenStore(Env* env = Env::Default()) {
    auto s = SnapshotStore::Open(env, dir_.Sub("store"));
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return s.ok() ? std::move(*s) : nullptr;
  }
  SnapshotRow Snap(SnapshotStore* store, int64_t tick, CreateStats* stats = nullptr) {
    SnapshotMeta m;
    m.label = "t" + std::to_string(tick);
    m.tick = tick;
    m.state_hash = 1000 + static_cast<uint64_t>(tick);
    m.journal_seq = static_cast<uint64_t>(tick) * 10;
    auto r = store->Create(live_->Ptrs(), m, true, stats);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    return r.ok() ? *r : SnapshotRow{};
  }
  TempDir dir_;
  std::unique_ptr<Live> live_;
};

TEST_F(SnapshotStoreTest, CreateCapturesContentExactly) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 1, 50);
  const Content c1 = live_->Read();
  SnapshotRow s1 = Snap(store.get(), 1);
  EXPECT_EQ(SnapshotContent(store.get(), s1.id), c1);
  EXPECT_EQ(s1.bytes, kSpecs[0].size + kSpecs[1].size + kSpecs[2].size);
  EXPECT_FALSE(s1.parent.has_value());
  ScribbleAt(live_.get(), 2, 5);
  const Content c2 = live_->Read();
  SnapshotRow s2 = Snap(store.get(), 2);
  EXPECT_EQ(s2.parent, s1.id);
  EXPECT_EQ(SnapshotContent(store.get(), s1.id), c1);
  EXPECT_EQ(SnapshotContent(store.get(), s2.id), c2);
  auto head = store->GetHead();
  ASSERT_TRUE(head.ok() && head->has_value());
  EXPECT_EQ(**head, (Head{s2.id, 20}));
  auto got = store->Get(s2.id);
  ASSERT_TRUE(got.ok());
  EXPECT_EQ(got->tick, 2);
  EXPECT_EQ(got->state_hash, 1002u);
  EXPECT_EQ(got->label, "t2");
  // Reopen: everything still there.
  store = OpenStore();
  EXPECT_EQ(SnapshotContent(store.get(), s2.id), c2);
  VerifyReport rep;
  EXPECT_SAIL_OK(store->Verify(0, &rep));
  EXPECT_EQ(rep.intact.size(), 2u);
}

// The cost of a snapshot follows the pages that changed, not the file sizes.
TEST_F(SnapshotStoreTest, CostIsProportionalToChangedPages) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 3, 200);
  CreateStats base;
  Snap(store.get(), 1, &base);
  EXPECT_EQ(base.pages_examined, base.pages_total);  // first snapshot reads everything
  // Touch exactly 3 pages of the 4 KiB file and 1 page of the 16 KiB file.
  MappedPagedFile* r = live_->Get("r_tree.nodes");
  r->Write(0 * 4096 + 5, "a");
  r->Write(7 * 4096 + 9, "b");
  r->Write(39 * 4096 + 100, "c");
  live_->Get("p_tree.protos")->Write(3 * 16384 + 1, "d");
  CreateStats st;
  Snap(store.get(), 2, &st);
  EXPECT_EQ(st.pages_examined, 4u);
  EXPECT_EQ(st.pages_written, 4u);
  EXPECT_LE(st.blocks_written, 2u);  // one block per touched file
  EXPECT_LT(st.segment_bytes, 3 * 4096 + 16384 + 4096 /*header*/ + 2 * 4200 /*blocks*/ + 1024 /*manifest+footer*/);
  // Nothing changed: no page written, no block written.
  CreateStats none;
  Snap(store.get(), 3, &none);
  EXPECT_EQ(none.pages_written, 0u);
  EXPECT_EQ(none.blocks_written, 0u);
  // A page marked dirty but rewritten with the same bytes is not stored again.
  std::string same(r->data() + 4096, 10);
  r->Write(4096, same);
  CreateStats dup;
  Snap(store.get(), 4, &dup);
  EXPECT_EQ(dup.pages_examined, 1u);
  EXPECT_EQ(dup.pages_written, 0u);
}

// Two-phase snapshot: the capture is what gets committed, even though the
// files keep changing while Commit runs on another thread.
TEST_F(SnapshotStoreTest, CaptureThenCommitOnAnotherThread) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 100, 60);
  Snap(store.get(), 1);
  live_->Get("r_tree.nodes")->Write(5 * 4096, "captured");
  const Content at_capture = live_->Read();
  SnapshotMeta m;
  m.tick = 2;
  CreateStats cst;
  auto pending = store->Capture(live_->Ptrs(), m, true, &cst);
  ASSERT_TRUE(pending.ok()) << pending.status().ToString();
  EXPECT_EQ(cst.pages_written, 1u);
  EXPECT_GT((*pending)->bytes(), 4096u);
  EXPECT_EQ(store->Create(live_->Ptrs(), m).status().code(), StatusCode::kFailedPrecondition);
  StatusOr<SnapshotRow> committed = Status::Internal("not run");
  std::thread t([&] { committed = store->Commit(std::move(*pending)); });
  // The owner keeps working meanwhile.
  live_->Get("p_tree.protos")->Write(2 * 16384, "after capture");
  auto list = store->List();
  EXPECT_TRUE(list.ok());
  t.join();
  ASSERT_TRUE(committed.ok()) << committed.status().ToString();
  EXPECT_EQ(SnapshotContent(store.get(), committed->id), at_capture);
  auto head = store->GetHead();
  ASSERT_TRUE(head.ok() && head->has_value());
  EXPECT_EQ((*head)->snapshot_id, committed->id);
  // The next snapshot holds exactly what changed after the capture.
  CreateStats st;
  SnapshotRow r3 = Snap(store.get(), 3, &st);
  EXPECT_EQ(st.pages_written, 1u);
  EXPECT_EQ(SnapshotContent(store.get(), r3.id), live_->Read());
}

// A commit that fails (or a capture that is dropped) must not lose the pages
// whose dirty bits the capture cleared: the next snapshot carries them.
TEST_F(SnapshotStoreTest, FailedOrAbandonedCaptureCarriesItsPages) {
  FaultInjectionEnv env(Env::Default());
  auto s = SnapshotStore::Open(&env, dir_.Sub("store"));
  ASSERT_TRUE(s.ok());
  auto store = std::move(*s);
  ScribbleAt(live_.get(), 110, 60);
  Snap(store.get(), 1);
  SnapshotMeta m;
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir}) {
    live_->Get("level2.arena")->Write(3 * 4096, Bytes(static_cast<uint64_t>(op) + 1, 50));
    auto pending = store->Capture(live_->Ptrs(), m);
    ASSERT_TRUE(pending.ok());
    EXPECT_TRUE(live_->Get("level2.arena")->DirtyPages().empty());
    env.FailNth(op, 1, EIO);
    auto r = store->Commit(std::move(*pending));
    env.ClearFaults();
    EXPECT_EQ(r.status().code(), StatusCode::kIOError) << FaultOpName(op);
    auto ok = store->Create(live_->Ptrs(), m);  // page 3 is not dirty any more, but carried
    ASSERT_TRUE(ok.ok()) << ok.status().ToString();
    EXPECT_EQ(SnapshotContent(store.get(), ok->id), live_->Read()) << FaultOpName(op);
  }
  live_->Get("r_tree.nodes")->Write(9 * 4096, "abandoned");
  {
    auto pending = store->Capture(live_->Ptrs(), m);
    ASSERT_TRUE(pending.ok());
  }  // dropped without Commit
  auto ok = store->Create(live_->Ptrs(), m);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ(SnapshotContent(store.get(), ok->id), live_->Read());
  VerifyReport rep;
  EXPECT_SAIL_OK(store->Verify(0, &rep));
}

TEST_F(SnapshotStoreTest, ZeroPagesAreNotStored) {
  auto store = OpenStore();
  live_->Get("level2.arena")->Write(5 * 4096, "x");  // one non-zero page in 17
  CreateStats st;
  SnapshotRow s = Snap(store.get(), 1, &st);
  auto files = store->Files(s.id);
  ASSERT_TRUE(files.ok());
  for (const auto& f : *files) {
    if (f.name == "level2.arena") {
      EXPECT_EQ(f.zero_pages, 16u);
    }
  }
  EXPECT_EQ(st.zero_pages + st.pages_written, st.pages_total);
  EXPECT_EQ(SnapshotContent(store.get(), s.id), live_->Read());
}

TEST_F(SnapshotStoreTest, RollbackThenUndo) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 10, 40);
  const Content c1 = live_->Read();
  SnapshotRow s1 = Snap(store.get(), 1);
  ScribbleAt(live_.get(), 11, 40);
  ASSERT_SAIL_OK(live_->Get("r_tree.nodes")->Resize(60 * 4096 + 7));  // grow
  live_->Get("r_tree.nodes")->Write(59 * 4096, "grown");
  SnapshotRow s2 = Snap(store.get(), 2);
  ScribbleAt(live_.get(), 12, 10);  // unsnapshotted changes: kept by the pre-rollback snapshot
  const Content c_now = live_->Read();

  SnapshotMeta cur;
  cur.tick = 3;
  cur.state_hash = 3003;
  cur.journal_seq = 33;
  RestoreStats rs;
  auto undo = store->Rollback(s1.id, live_->Ptrs(), live_->dir(), cur, &rs);
  ASSERT_TRUE(undo.ok()) << undo.status().ToString();
  live_->Close();
  EXPECT_EQ(live_->Read(), c1);
  EXPECT_GT(rs.pages_written, 0u);
  EXPECT_EQ(undo->kind, "pre-rollback");
  EXPECT_EQ(undo->parent, s2.id);
  EXPECT_EQ(SnapshotContent(store.get(), undo->id), c_now);
  auto head = store->GetHead();
  ASSERT_TRUE(head.ok() && head->has_value());
  EXPECT_EQ(**head, (Head{s1.id, 33}));  // replay continues after the current journal position

  // New work on top of the rolled-back state, then undo the rollback.
  live_->Open(kSpecs);
  ScribbleAt(live_.get(), 13, 5);
  const Content c_branch = live_->Read();
  cur.journal_seq = 40;
  auto undo2 = store->Rollback(undo->id, live_->Ptrs(), live_->dir(), cur);
  ASSERT_TRUE(undo2.ok()) << undo2.status().ToString();
  live_->Close();
  EXPECT_EQ(live_->Read(), c_now);
  EXPECT_EQ(SnapshotContent(store.get(), undo2->id), c_branch);
  EXPECT_EQ(undo2->parent, s1.id);
  VerifyReport rep;
  EXPECT_SAIL_OK(store->Verify(0, &rep));
  EXPECT_EQ(store->Rollback(999, live_->Ptrs(), live_->dir(), cur).status().code(), StatusCode::kNotFound);
}

TEST_F(SnapshotStoreTest, FileSetChangesAndRestoreRemovesStrangers) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 20, 20);
  const Content c1 = live_->Read();
  SnapshotRow s1 = Snap(store.get(), 1);
  // Drop one file from the set, add another, shrink one.
  live_->Close();
  std::vector<FileSpec> specs2 = {kSpecs[0], kSpecs[1], {"extra.bin", 8192, 0}};
  ASSERT_SAIL_OK(Env::Default()->RemoveFile(live_->dir() + "/level2.arena"));
  live_->Open(specs2);
  ASSERT_SAIL_OK(live_->Get("extra.bin")->Resize(3 * 8192 + 1));
  live_->Get("extra.bin")->Write(8192, "new file");
  ASSERT_SAIL_OK(live_->Get("r_tree.nodes")->Resize(10 * 4096 + 1));
  const Content c2 = live_->Read();
  SnapshotRow s2 = Snap(store.get(), 2);
  EXPECT_EQ(SnapshotContent(store.get(), s2.id), c2);
  EXPECT_EQ(c2.count("level2.arena"), 0u);
  live_->Close();
  // A stranger in the live directory is removed by a restore.
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(live_->dir() + "/junk", "junk"));
  // A subdirectory is not the store's: left alone, and no reason to fail.
  ASSERT_SAIL_OK(Env::Default()->CreateDirIfMissing(live_->dir() + "/subdir"));
  RestoreStats rs;
  ASSERT_SAIL_OK(store->Restore(s1.id, live_->dir(), s2.id, &rs));
  EXPECT_TRUE(Env::Default()->FileExists(live_->dir() + "/subdir"));
  ASSERT_SAIL_OK(Env::Default()->RemoveDir(live_->dir() + "/subdir"));
  EXPECT_EQ(live_->Read(), c1);
  EXPECT_EQ(rs.files_removed, 2u);  // extra.bin and junk
  ASSERT_SAIL_OK(store->Restore(s2.id, live_->dir(), s1.id));
  EXPECT_EQ(live_->Read(), c2);
}

// The daemon's trees live one subdirectory each ("l1.r/prototypes.arena"):
// names with one '/' round-trip, Restore creates missing subdirectories and
// removes files in them that the snapshot does not contain.
TEST_F(SnapshotStoreTest, SubdirectoryNamesRoundTrip) {
  EXPECT_TRUE(IsValidPagedFileName("l1.r/prototypes.arena"));
  EXPECT_FALSE(IsValidPagedFileName("a/b/c"));
  EXPECT_FALSE(IsValidPagedFileName("a/.b"));
  EXPECT_FALSE(IsValidPagedFileName("/b"));
  EXPECT_FALSE(IsValidPagedFileName("a/"));
  live_->Close();
  const std::string d = dir_.Sub("tree_live");
  ASSERT_SAIL_OK(Env::Default()->CreateDirIfMissing(d));
  ASSERT_SAIL_OK(Env::Default()->CreateDirIfMissing(d + "/t1"));
  ASSERT_SAIL_OK(Env::Default()->CreateDirIfMissing(d + "/t2"));
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(d + "/t1/a.arena", std::string(3 * 4096 + 5, 'a')));
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(d + "/t2/b.arena", std::string(4096, 'b')));
  auto store = OpenStore();
  std::vector<std::unique_ptr<PreadPagedFile>> files;
  std::vector<PagedFile*> ptrs;
  for (const char* n : {"t1/a.arena", "t2/b.arena"}) {
    auto f = PreadPagedFile::Open(Env::Default(), d + "/" + n, n, 4096);
    ASSERT_TRUE(f.ok()) << f.status().ToString();
    (*f)->MarkAllDirty();
    ptrs.push_back(f->get());
    files.push_back(std::move(*f));
  }
  SnapshotMeta m;
  m.label = "trees";
  auto row = store->Create(ptrs, m);
  ASSERT_TRUE(row.ok()) << row.status().ToString();
  files.clear();
  // Damage: a stranger in a tree directory, a tree directory gone.
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(d + "/t1/stranger", "x"));
  ASSERT_SAIL_OK(Env::Default()->RemoveFile(d + "/t2/b.arena"));
  ASSERT_SAIL_OK(Env::Default()->RemoveDir(d + "/t2"));
  RestoreStats rs;
  ASSERT_SAIL_OK(store->Restore(row->id, d, 0, &rs));
  EXPECT_EQ(rs.files_removed, 1u);
  EXPECT_FALSE(Env::Default()->FileExists(d + "/t1/stranger"));
  std::string a, b;
  ASSERT_SAIL_OK(Env::Default()->ReadFileToString(d + "/t1/a.arena", &a));
  ASSERT_SAIL_OK(Env::Default()->ReadFileToString(d + "/t2/b.arena", &b));
  EXPECT_EQ(a, std::string(3 * 4096 + 5, 'a'));
  EXPECT_EQ(b, std::string(4096, 'b'));
}

// A snapshot that does not become the head must leave the dirty sets alone:
// the next snapshot's parent is still the old head, and it has to contain the
// pages changed since then.
TEST_F(SnapshotStoreTest, SnapshotNotMadeHeadKeepsDirtySets) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 25, 30);
  Snap(store.get(), 1);
  ScribbleAt(live_.get(), 26, 30);
  const Content c2 = live_->Read();
  SnapshotMeta side;
  side.label = "side";
  auto b = store->Create(live_->Ptrs(), side, /*set_head=*/false);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  EXPECT_EQ(SnapshotContent(store.get(), b->id), c2);
  auto p = store->Capture(live_->Ptrs(), side, /*set_head=*/false);
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  auto pc = store->Commit(std::move(*p));
  ASSERT_TRUE(pc.ok()) << pc.status().ToString();
  EXPECT_EQ(SnapshotContent(store.get(), pc->id), c2);
  SnapshotRow s3 = Snap(store.get(), 3);  // parent: snapshot 1; nothing written since the side ones
  EXPECT_EQ(SnapshotContent(store.get(), s3.id), c2);
}

// Crash recovery: live files hold arbitrary damage (as after kill -9 with
// unsnapshotted mmap writes); Restore with no basis compares every page.
TEST_F(SnapshotStoreTest, RestoreWithoutBasisRepairsArbitraryLiveDamage) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 30, 60);
  const Content c1 = live_->Read();
  SnapshotRow s1 = Snap(store.get(), 1);
  ScribbleAt(live_.get(), 31, 60);
  ASSERT_SAIL_OK(live_->Get("level2.arena")->Resize(3));
  live_->Close();
  ASSERT_SAIL_OK(Env::Default()->RemoveFile(live_->dir() + "/p_tree.protos"));
  RestoreStats rs;
  ASSERT_SAIL_OK(store->Restore(s1.id, live_->dir(), 0, &rs));
  EXPECT_EQ(live_->Read(), c1);
  EXPECT_GT(rs.pages_compared, 0u);
  // Restoring again changes nothing.
  ASSERT_SAIL_OK(store->Restore(s1.id, live_->dir(), 0, &rs));
  EXPECT_EQ(rs.pages_written, 0u);
}

// A flipped byte anywhere in any segment file is found by verify, which
// names the intact snapshots; restoring from a damaged page is refused.
TEST_F(SnapshotStoreTest, VerifyFindsAFlippedByteAnywhere) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 40, 80);
  SnapshotRow s1 = Snap(store.get(), 1);
  ScribbleAt(live_.get(), 41, 3);
  SnapshotRow s2 = Snap(store.get(), 2);
  store.reset();
  Env* env = Env::Default();
  auto segs = env->GetChildren(dir_.Sub("store/segments"));
  ASSERT_TRUE(segs.ok());
  ASSERT_EQ(segs->size(), 2u);
  int flips = 0;
  for (const std::string& name : *segs) {
    const std::string path = dir_.Sub("store/segments/" + name);
    std::string orig;
    ASSERT_SAIL_OK(env->ReadFileToString(path, &orig));
    const size_t step = std::max<size_t>(1, orig.size() / 150);
    for (size_t off = 0; off < orig.size(); off += step) {
      std::string bad = orig;
      bad[off] ^= 0x04;
      ASSERT_SAIL_OK(env->WriteFileAtomically(path, bad));
      auto st = OpenStore();
      ASSERT_NE(st, nullptr);
      VerifyReport rep;
      Status s = st->Verify(0, &rep);
      ASSERT_FALSE(s.ok()) << name << " offset " << off;
      EXPECT_EQ(s.code(), StatusCode::kCorruption) << s.ToString();
      ++flips;
      // The newest segment is used only by s2: s1 stays intact.
      if (name == *segs->rbegin()) {
        ASSERT_EQ(rep.intact.size(), 2u);
        EXPECT_TRUE(rep.intact[0].second) << s.ToString();
        EXPECT_FALSE(rep.intact[1].second);
      }
    }
    ASSERT_SAIL_OK(env->WriteFileAtomically(path, orig));
  }
  EXPECT_GT(flips, 250);
  auto st = OpenStore();
  VerifyReport rep;
  EXPECT_SAIL_OK(st->Verify(0, &rep));
  EXPECT_SAIL_OK(st->Verify(s1.id, &rep));
  // A damaged stored page makes Restore fail with the snapshot and page named.
  {
    const std::string path = dir_.Sub("store/segments/" + segs->front());
    std::string orig;
    ASSERT_SAIL_OK(env->ReadFileToString(path, &orig));
    std::string bad = orig;
    bad[4096 + 10] ^= 0x01;  // the first stored page
    ASSERT_SAIL_OK(env->WriteFileAtomically(path, bad));
    auto st2 = OpenStore();
    TempDir other;
    Status s = st2->Restore(s1.id, other.path(), 0);
    EXPECT_EQ(s.code(), StatusCode::kCorruption);
    EXPECT_NE(s.message().find("snapshot " + std::to_string(s1.id)), std::string::npos) << s.ToString();
    (void)s2;
  }
}

// With the head's segment damaged, a new snapshot is still possible: it
// captures every page instead of building on the unreadable parent.
TEST_F(SnapshotStoreTest, CreateAfterCorruptHeadCapturesEverything) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 80, 50);
  Snap(store.get(), 1);
  live_->Get("r_tree.nodes")->Write(0, "changed");
  SnapshotRow s2 = Snap(store.get(), 2);
  store.reset();
  const std::string seg = dir_.Sub("store/segments/" + std::string(10 - std::to_string(s2.segment).size(), '0') +
                                   std::to_string(s2.segment) + ".seg");
  std::string data;
  ASSERT_SAIL_OK(Env::Default()->ReadFileToString(seg, &data));
  data[data.size() - 20] ^= 1;  // inside s2's manifest
  ASSERT_SAIL_OK(Env::Default()->WriteFileAtomically(seg, data));
  store = OpenStore();
  live_->Get("level2.arena")->Write(100, "more");
  CreateStats st;
  SnapshotRow s3 = Snap(store.get(), 3, &st);
  EXPECT_EQ(st.pages_examined, st.pages_total);
  EXPECT_EQ(SnapshotContent(store.get(), s3.id), live_->Read());
  VerifyReport rep;
  EXPECT_EQ(store->Verify(0, &rep).code(), StatusCode::kCorruption);
  ASSERT_EQ(rep.intact.size(), 3u);
  EXPECT_TRUE(rep.intact[0].second);
  EXPECT_FALSE(rep.intact[1].second);
  EXPECT_TRUE(rep.intact[2].second);
}

TEST_F(SnapshotStoreTest, RetentionCollectsUnreferencedSegments) {
  auto store = OpenStore();
  std::map<uint64_t, Content> model;
  ScribbleAt(live_.get(), 50, 100);
  for (int t = 1; t <= 8; ++t) {
    // After the base, every snapshot rewrites the same two pages, so the
    // segments of deleted snapshots hold nothing a retained one needs.
    live_->Get("r_tree.nodes")->Write(4096 * 3, Bytes(static_cast<uint64_t>(t), 5000));
    SnapshotRow r = Snap(store.get(), t);
    model[r.id] = live_->Read();
  }
  GcStats gc;
  ASSERT_SAIL_OK(store->Retain(3, &gc));
  EXPECT_EQ(gc.snapshots_deleted, 5u);
  auto list = store->List();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->size(), 3u);
  // Snapshot 1's segment (the base) is still referenced by unchanged pages;
  // the segments of snapshots 2..5 hold nothing retained and go.
  EXPECT_EQ(gc.segments_deleted, 4u);
  EXPECT_GT(gc.bytes_freed, 0u);
  for (const auto& row : *list) EXPECT_EQ(SnapshotContent(store.get(), row.id), model[row.id]);
  auto segs = Env::Default()->GetChildren(dir_.Sub("store/segments"));
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), gc.segments_live);
  VerifyReport rep;
  EXPECT_SAIL_OK(store->Verify(0, &rep));
  EXPECT_EQ(store->Retain(0).code(), StatusCode::kInvalidArgument);
  // The head survives retention even when it is old.
  ASSERT_SAIL_OK(store->SetHead(Head{(*list)[0].id, 0}));
  for (int t = 9; t <= 10; ++t) {
    SnapshotMeta m;
    m.tick = t;
    ASSERT_TRUE(store->Create(live_->Ptrs(), m, /*set_head=*/false).ok());
  }
  ASSERT_SAIL_OK(store->Retain(1));
  list = store->List();
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 2u);
}

// Known problem 4 (docs/storage.md): Verify held the store's mutex for its
// whole run (seconds at 1 GB), so the tick thread's Capture and the I/O
// thread's List/Get waited for it. Now it lets them in between strides of
// pages: here, inside one verify, another thread lists, creates a snapshot and
// retains only it (deleting the snapshots being verified from the catalog);
// the verify still reads every segment it started with (garbage collection
// keeps their files while a verify runs) and passes; a later collection
// unlinks them.
TEST_F(SnapshotStoreTest, VerifyLetsOtherCallsInAndGcKeepsItsFiles) {
  auto store = OpenStore();
  ASSERT_SAIL_OK(live_->Get("r_tree.nodes")->Resize(4096 * 2000));
  // Every snapshot rewrites every byte: no segment is shared, so retaining
  // only the last one makes the others garbage.
  auto rewrite = [&](uint64_t seed) {
    for (auto& f : live_->files()) f->Write(0, Bytes(seed++, f->size()));
  };
  rewrite(61);
  Snap(store.get(), 1);
  rewrite(71);
  Snap(store.get(), 2);
  std::promise<void> in_window, go_on;
  std::shared_future<void> go = go_on.get_future().share();
  int windows = 0;
  store->SetVerifyHookForTest([&](uint64_t) {
    if (windows++ == 0) {
      in_window.set_value();
      go.wait();
    }
  });
  Status verified;
  VerifyReport rep;
  std::thread verifier([&] { verified = store->Verify(0, &rep); });
  in_window.get_future().wait();
  // Inside the verify:
  auto list = store->List();
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 2u);
  rewrite(81);
  SnapshotRow third = Snap(store.get(), 3);
  GcStats gc;
  ASSERT_SAIL_OK(store->Retain(1, &gc));
  EXPECT_EQ(gc.snapshots_deleted, 2u);
  EXPECT_EQ(gc.segments_deleted, 2u);
  go_on.set_value();
  verifier.join();
  EXPECT_SAIL_OK(verified);
  EXPECT_GT(windows, 1);
  EXPECT_EQ(rep.snapshots_checked, 2u);
  EXPECT_EQ(rep.intact.size(), 2u);
  // The deleted segments' files outlived the verify; the next collection
  // removes them, and what is retained is intact and exact.
  auto segs = Env::Default()->GetChildren(dir_.Sub("store/segments"));
  ASSERT_TRUE(segs.ok());
  EXPECT_GT(segs->size(), gc.segments_live);
  store->SetVerifyHookForTest({});
  GcStats gc2;
  ASSERT_SAIL_OK(store->CollectGarbage(&gc2));
  segs = Env::Default()->GetChildren(dir_.Sub("store/segments"));
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), gc2.segments_live);
  EXPECT_EQ(SnapshotContent(store.get(), third.id), live_->Read());
  VerifyReport rep2;
  EXPECT_SAIL_OK(store->Verify(0, &rep2));
}

uint64_t SegmentBytes(const std::string& dir) {
  uint64_t total = 0;
  auto kids = Env::Default()->GetChildren(dir);
  EXPECT_TRUE(kids.ok());
  for (const std::string& n : *kids) total += *Env::Default()->GetFileSize(dir + "/" + n);
  return total;
}

// Pages superseded in every retained snapshot are reclaimed by compaction.
TEST_F(SnapshotStoreTest, CompactionReclaimsDeadPagesAndKeepsContent) {
  auto store = OpenStore();
  ScribbleAt(live_.get(), 90, 400);  // base: (almost) every page non-zero
  Snap(store.get(), 1);
  std::map<uint64_t, Content> model;
  for (int t = 2; t <= 6; ++t) {
    // Rewrite the whole first half of the 4 KiB file and of the 16 KiB file.
    live_->Get("r_tree.nodes")->Write(0, Bytes(static_cast<uint64_t>(t), 20 * 4096));
    live_->Get("p_tree.protos")->Write(0, Bytes(100 + static_cast<uint64_t>(t), 4 * 16384));
    SnapshotRow r = Snap(store.get(), t);
    model[r.id] = live_->Read();
  }
  ASSERT_SAIL_OK(store->Retain(2));
  for (auto it = model.begin(); it != model.end();) {
    it = store->Get(it->first).ok() ? std::next(it) : model.erase(it);
  }
  ASSERT_EQ(model.size(), 2u);
  const uint64_t before = SegmentBytes(dir_.Sub("store/segments"));
  CompactStats cs;
  ASSERT_SAIL_OK(store->Compact(0.6, &cs));
  EXPECT_EQ(cs.segments_compacted, 1u);  // the base segment was about half dead
  EXPECT_GT(cs.pages_copied, 0u);
  const uint64_t after = SegmentBytes(dir_.Sub("store/segments"));
  EXPECT_LT(after, before);
  for (const auto& [id, content] : model) EXPECT_EQ(SnapshotContent(store.get(), id), content);
  VerifyReport rep;
  ASSERT_SAIL_OK(store->Verify(0, &rep));
  // Nothing left to do: a second pass writes nothing.
  CompactStats again;
  ASSERT_SAIL_OK(store->Compact(0.6, &again));
  EXPECT_EQ(again.bytes_written, 0u);
  // Snapshots taken after compaction still share pages correctly.
  live_->Get("level2.arena")->Write(0, "after");
  SnapshotRow r = Snap(store.get(), 7);
  EXPECT_EQ(SnapshotContent(store.get(), r.id), live_->Read());
  store = OpenStore();
  for (const auto& [id, content] : model) EXPECT_EQ(SnapshotContent(store.get(), id), content);
  EXPECT_EQ(store->Compact(0, nullptr).code(), StatusCode::kInvalidArgument);
}

TEST_F(SnapshotStoreTest, FaultAtEverySiteOfCompact) {
  int failures = 0;
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir,
                     FaultOp::kRemove}) {
    for (uint64_t n = 1;; ++n) {
      // A fresh store in which the base segment is mostly dead.
      TempDir d;
      FaultInjectionEnv env(Env::Default());
      auto open = [&] {
        auto s = SnapshotStore::Open(&env, d.Sub("store"), SnapshotStoreOptions{256, 8192});
        EXPECT_TRUE(s.ok()) << s.status().ToString();
        return std::move(*s);
      };
      auto store = open();
      ScribbleAt(live_.get(), 91, 400);
      Snap(store.get(), 1);
      std::map<uint64_t, Content> model;
      for (int t = 2; t <= 3; ++t) {
        live_->Get("r_tree.nodes")->Write(0, Bytes(static_cast<uint64_t>(t), 30 * 4096));
        SnapshotRow r = Snap(store.get(), t);
        model[r.id] = live_->Read();
      }
      ASSERT_SAIL_OK(store->Retain(2));
      env.FailNth(op, n, n % 2 ? EIO : ENOSPC);
      CompactStats cs;
      Status s = store->Compact(0.9, &cs);
      env.ClearFaults();
      store.reset();
      ASSERT_SAIL_OK(env.DropUnsyncedData());
      store = open();
      for (const auto& [id, content] : model) ASSERT_EQ(SnapshotContent(store.get(), id), content) << id;
      VerifyReport rep;
      ASSERT_SAIL_OK(store->Verify(0, &rep));
      if (s.ok()) {
        EXPECT_EQ(cs.segments_compacted, 1u);
        break;  // the n-th op of this kind does not exist: every site was hit
      }
      ++failures;
      // The failed compaction can be retried once the fault is gone.
      ASSERT_SAIL_OK(store->Compact(0.9, &cs));
      for (const auto& [id, content] : model) ASSERT_EQ(SnapshotContent(store.get(), id), content) << id;
    }
  }
  EXPECT_GT(failures, 6);
}

TEST_F(SnapshotStoreTest, OpenSweepsUncommittedSegments) {
  {
    auto store = OpenStore();
    Snap(store.get(), 1);
  }
  Env* env = Env::Default();
  ASSERT_SAIL_OK(env->WriteFileAtomically(dir_.Sub("store/segments/0000000007.seg"), "orphan"));
  ASSERT_SAIL_OK(env->WriteFileAtomically(dir_.Sub("store/segments/0000000008.seg.tmp"), "partial"));
  auto store = OpenStore();
  auto segs = env->GetChildren(dir_.Sub("store/segments"));
  ASSERT_TRUE(segs.ok());
  EXPECT_EQ(segs->size(), 1u);
  SnapshotRow r = Snap(store.get(), 2);  // ids are not reused
  EXPECT_GT(r.segment, 8u);
}

// Faults at every write, sync, rename, directory sync and create of a
// snapshot, with ENOSPC and EIO, and torn writes: Create fails with a clear
// Status, a power loss right then leaves every committed snapshot intact, and
// the same Create succeeds once the fault clears.
TEST_F(SnapshotStoreTest, FaultAtEverySiteOfCreate) {
  Env* base = Env::Default();
  uint64_t sites[kFaultOpCount] = {};
  {
    // Count the sites in a clean run.
    TempDir probe;
    FaultInjectionEnv env(base);
    auto s = SnapshotStore::Open(&env, probe.Sub("store"), SnapshotStoreOptions{256, 8192});
    ASSERT_TRUE(s.ok());
    SnapshotMeta m;
    ASSERT_TRUE((*s)->Create(live_->Ptrs(), m).ok());
    ScribbleAt(live_.get(), 60, 30);
    env.ResetCounts();
    ASSERT_TRUE((*s)->Create(live_->Ptrs(), m).ok());
    for (int i = 0; i < kFaultOpCount; ++i) sites[i] = env.Count(static_cast<FaultOp>(i));
  }
  ASSERT_GT(sites[static_cast<int>(FaultOp::kWrite)], 3u);  // small buffer: several writes
  ASSERT_GE(sites[static_cast<int>(FaultOp::kSync)], 1u);
  ASSERT_GE(sites[static_cast<int>(FaultOp::kRename)], 1u);
  ASSERT_GE(sites[static_cast<int>(FaultOp::kSyncDir)], 1u);

  int injected = 0;
  int64_t tick = 0;
  FaultInjectionEnv env(base);
  auto open = [&] {
    auto s = SnapshotStore::Open(&env, dir_.Sub("store"), SnapshotStoreOptions{256, 8192});
    EXPECT_TRUE(s.ok()) << s.status().ToString();
    return std::move(*s);
  };
  auto store = open();
  Snap(store.get(), ++tick);
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir}) {
    for (int err : {ENOSPC, EIO, 0 /* torn */}) {
      if (err == 0 && op != FaultOp::kWrite) continue;
      for (uint64_t n = 1; n <= sites[static_cast<int>(op)]; ++n) {
        ScribbleAt(live_.get(), 1000 + static_cast<uint64_t>(injected), 30);
        const Content want = live_->Read();
        auto head_before = store->GetHead();
        ASSERT_TRUE(head_before.ok() && head_before->has_value());
        const Content committed = SnapshotContent(store.get(), (*head_before)->snapshot_id);
        if (err == 0) {
          env.TearNthWrite(n, 100);
        } else {
          env.FailNth(op, n, err);
        }
        SnapshotMeta m;
        m.tick = ++tick;
        auto r = store->Create(live_->Ptrs(), m);
        env.ClearFaults();
        if (r.ok()) {
          // This content needed fewer ops than the probe run: no fault hit.
          EXPECT_EQ(SnapshotContent(store.get(), r->id), want);
          continue;
        }
        ++injected;
        const StatusCode want_code = err == ENOSPC ? StatusCode::kNoSpace : StatusCode::kIOError;
        EXPECT_EQ(r.status().code(), want_code) << r.status().ToString();
        EXPECT_NE(r.status().message().find("snapshot create"), std::string::npos);
        env.ClearFaults();
        // Power loss now; then the store reopens on what survived.
        store.reset();
        ASSERT_SAIL_OK(env.DropUnsyncedData());
        store = open();
        auto head = store->GetHead();
        ASSERT_TRUE(head.ok() && head->has_value());
        EXPECT_EQ(**head, **head_before);
        EXPECT_EQ(SnapshotContent(store.get(), (*head)->snapshot_id), committed);
        VerifyReport rep;
        ASSERT_SAIL_OK(store->Verify(0, &rep));
        // The fault cleared: the same snapshot now succeeds (dirty sets were kept).
        auto ok = store->Create(live_->Ptrs(), m);
        ASSERT_TRUE(ok.ok()) << ok.status().ToString();
        EXPECT_EQ(SnapshotContent(store.get(), ok->id), want);
        ASSERT_SAIL_OK(store->Retain(3));
      }
    }
  }
  EXPECT_GT(injected, 15);
}

// Faults during rollback's restore and during garbage collection: the
// operation fails, and recovery (Restore of the head, no basis) gives exactly
// the head's content; retrying succeeds.
TEST_F(SnapshotStoreTest, FaultsDuringRollbackAndGcKeepStateConsistent) {
  FaultInjectionEnv env(Env::Default());
  auto store = SnapshotStore::Open(&env, dir_.Sub("store"));
  ASSERT_TRUE(store.ok());
  ScribbleAt(live_.get(), 70, 40);
  SnapshotRow s1 = Snap(store->get(), 1);
  const Content c1 = live_->Read();
  for (uint64_t n = 1; n <= 6; ++n) {
    ScribbleAt(live_.get(), 71 + n, 20);
    SnapshotMeta cur;
    cur.tick = 100 + static_cast<int64_t>(n);
    const Content before = live_->Read();
    env.FailNth(FaultOp::kWrite, n, n % 2 ? EIO : ENOSPC);
    auto r = (*store)->Rollback(s1.id, live_->Ptrs(), live_->dir(), cur);
    env.ClearFaults();
    live_->Close();
    // A failed rollback leaves the live files as they were (whether the
    // pre-rollback snapshot was taken or not): a half-done restore is undone
    // by Rollback itself, not left for a restart.
    if (!r.ok()) {
      EXPECT_TRUE(live_->Read() == before) << "fault at write " << n << ": " << r.status().ToString();
    }
    auto head = (*store)->GetHead();
    ASSERT_TRUE(head.ok() && head->has_value());
    ASSERT_SAIL_OK((*store)->Restore((*head)->snapshot_id, live_->dir(), 0));
    EXPECT_EQ(live_->Read(), SnapshotContent(store->get(), (*head)->snapshot_id));
    if (r.ok()) {
      EXPECT_EQ(live_->Read(), c1);
    }
    live_->Open(kSpecs);
  }
  for (uint64_t n = 1; n <= 2; ++n) {
    env.FailNth(FaultOp::kRemove, n, EIO);
    Status s = (*store)->Retain(1);
    env.ClearFaults();
    VerifyReport rep;
    (void)s;  // either outcome is fine; what matters is that nothing committed broke
    ASSERT_SAIL_OK((*store)->Verify(0, &rep));
  }
  store->reset();
  auto again = SnapshotStore::Open(&env, dir_.Sub("store"));
  ASSERT_TRUE(again.ok());
  ASSERT_SAIL_OK((*again)->Retain(1));
  VerifyReport rep;
  ASSERT_SAIL_OK((*again)->Verify(0, &rep));
}

// ---- kill -9 of a real child process in the middle of snapshotting ----

// The state after step t is a deterministic function of t: files start at the
// kSpecs sizes, zero, and step t writes ScribbleAt(seed = 7000 + t, 25).
Content ModelAfter(int64_t t, const std::string& scratch_dir) {
  Live live(scratch_dir);
  live.Open(kSpecs);
  Resize(&live);
  for (int64_t i = 1; i <= t; ++i) ScribbleAt(&live, 7000 + static_cast<uint64_t>(i), 25);
  Content c = live.Read();
  live.Close();
  std::error_code ec;
  std::filesystem::remove_all(scratch_dir, ec);
  return c;
}

TEST_F(SnapshotStoreTest, KillNineMidSnapshotRecoversTheLastCommittedState) {
  live_->Close();
  std::error_code ec;
  std::filesystem::remove_all(live_->dir(), ec);
  std::mt19937_64 rng(424242);
  int64_t last_tick = 0;
  for (int round = 0; round < 10; ++round) {
    Child child([&](int fd) {
      auto store = SnapshotStore::Open(Env::Default(), dir_.Sub("store"));
      if (!store.ok()) ::_exit(2);
      auto head = (*store)->GetHead();
      if (!head.ok()) ::_exit(2);
      int64_t t = 0;
      if (head->has_value()) {
        auto row = (*store)->Get((*head)->snapshot_id);
        if (!row.ok()) ::_exit(2);
        t = row->tick;
        // Recovery: the live files are a cache; make them equal the head.
        if (!(*store)->Restore(row->id, live_->dir(), 0).ok()) ::_exit(3);
      }
      Live live(live_->dir());
      live.Open(kSpecs);
      Resize(&live);
      for (;;) {
        ++t;
        ScribbleAt(&live, 7000 + static_cast<uint64_t>(t), 25);
        SnapshotMeta m;
        m.tick = t;
        m.state_hash = static_cast<uint64_t>(t);
        auto r = (*store)->Create(live.Ptrs(), m);
        if (!r.ok()) ::_exit(4);
        if (t % 4 == 0 && !(*store)->Retain(3).ok()) ::_exit(5);
        Child::Report(fd, static_cast<uint64_t>(t));
      }
    });
    const uint64_t wait_for = 1 + rng() % 6;
    uint64_t acked = 0, v = 0;
    for (uint64_t k = 0; k < wait_for && child.ReadReport(&v); ++k) acked = v;
    for (uint64_t spin = rng() % 3000000; spin > 0; --spin) asm volatile("");
    int st = child.Kill();
    ASSERT_TRUE(WIFSIGNALED(st)) << "child exited with " << WEXITSTATUS(st);
    while (child.ReadReport(&v)) acked = v;  // acks sent but not yet read count too
    auto store = OpenStore();
    ASSERT_NE(store, nullptr);
    auto head = store->GetHead();
    ASSERT_TRUE(head.ok() && head->has_value());
    auto row = store->Get((*head)->snapshot_id);
    ASSERT_TRUE(row.ok());
    ASSERT_GE(row->tick, static_cast<int64_t>(acked));
    ASSERT_LE(row->tick, static_cast<int64_t>(acked) + 1);  // committed, ack not yet sent
    ASSERT_GT(row->tick, last_tick);
    last_tick = row->tick;
    EXPECT_EQ(SnapshotContent(store.get(), row->id), ModelAfter(row->tick, dir_.Sub("model")));
    VerifyReport rep;
    ASSERT_SAIL_OK(store->Verify(0, &rep));
  }
}

// ---- randomized model test: the store against a plain in-memory model ----

TEST_F(SnapshotStoreTest, RandomizedAgainstModel) {
  std::mt19937_64 rng(1234567);
  auto store = OpenStore();
  std::map<uint64_t, Content> model;  // snapshot id -> content
  int64_t tick = 0;
  for (int step = 0; step < 300; ++step) {
    const int op = static_cast<int>(rng() % 100);
    if (op < 45) {
      ScribbleAt(live_.get(), rng(), 1 + static_cast<int>(rng() % 8));
    } else if (op < 52) {
      const FileSpec& s = kSpecs[rng() % kSpecs.size()];
      const uint64_t size = rng() % (s.size * 2);
      ASSERT_SAIL_OK(live_->Get(s.name)->Resize(size));
    } else if (op < 75) {
      SnapshotRow r = Snap(store.get(), ++tick);
      ASSERT_NE(r.id, 0u);
      model[r.id] = live_->Read();
    } else if (op < 85 && !model.empty()) {
      auto it = model.begin();
      std::advance(it, static_cast<long>(rng() % model.size()));
      SnapshotMeta cur;
      cur.tick = ++tick;
      const Content before = live_->Read();
      auto undo = store->Rollback(it->first, live_->Ptrs(), live_->dir(), cur);
      ASSERT_TRUE(undo.ok()) << undo.status().ToString();
      live_->Close();
      model[undo->id] = before;
      ASSERT_EQ(live_->Read(), it->second) << "rollback to " << it->first;
      live_->Open(kSpecs);
    } else if (op < 90) {
      const size_t keep = 2 + rng() % 4;
      ASSERT_SAIL_OK(store->Retain(keep));
      auto list = store->List();
      ASSERT_TRUE(list.ok());
      std::map<uint64_t, Content> kept;
      for (const auto& row : *list) {
        ASSERT_TRUE(model.count(row.id)) << row.id;
        kept[row.id] = model[row.id];
      }
      model = std::move(kept);
    } else if (op < 92) {
      ASSERT_SAIL_OK(store->Compact(0.5 + 0.1 * static_cast<double>(rng() % 5)));
    } else if (op < 95) {
      store.reset();
      store = OpenStore();
    } else if (!model.empty()) {
      // Crash-style recovery of the live files from the head.
      auto head = store->GetHead();
      ASSERT_TRUE(head.ok() && head->has_value());
      live_->Close();
      ASSERT_SAIL_OK(store->Restore((*head)->snapshot_id, live_->dir(), 0));
      ASSERT_EQ(live_->Read(), model[(*head)->snapshot_id]);
      live_->Open(kSpecs);
    }
  }
  for (const auto& [id, content] : model) EXPECT_EQ(SnapshotContent(store.get(), id), content) << id;
  VerifyReport rep;
  EXPECT_SAIL_OK(store->Verify(0, &rep));
  EXPECT_EQ(rep.intact.size(), model.size());
}

}  // namespace
}  // namespace sail::storage
