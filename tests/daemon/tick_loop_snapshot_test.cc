// The tick loop with a snapshot store (docs/storage.md §9c), in process, on
// real files: restart recovery (restore the snapshot into a fresh live
// directory, load its blobs, replay the journal tail) equals the live loop and
// continues bit-identically; reopened trees keep growing and reopen again; a
// fault at every write/sync/rename/create site of a snapshot or a rollback is
// reported, changes nothing, keeps status and inputs serving, and the next
// attempt succeeds.
#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <future>
#include <memory>
#include <numbers>

#include "daemon/tick_loop.h"
#include "tests/daemon/tick_loop_util.h"
#include "engine/agent/agent.h"
#include "storage/journal.h"
#include "storage/snapshot_store.h"
#include "util/env.h"

namespace sail::daemon {
namespace {

using testing::StatusOf;
using testing::SubmitAndWait;

namespace fs = std::filesystem;

engine::AgentConfig AgentCfg(const std::string& memory_dir) {
  engine::AgentConfig cfg;
  cfg.effectors = 3;
  cfg.memory_dir = memory_dir;
  return cfg;
}

std::unique_ptr<TickLoop> MakeLoop(const std::string& memory_dir) {
  auto agent = engine::Agent::Open(AgentCfg(memory_dir));
  EXPECT_TRUE(agent.ok()) << agent.status().ToString();
  TickLoopConfig tc;
  tc.clock = ClockMode::kStepped;
  tc.rt_priority = 0;
  return std::make_unique<TickLoop>(std::move(agent).value(), tc);
}

void Bind(TickLoop& loop, storage::SnapshotStore* store, Env* env, const std::string& live) {
  SnapshotBinding b;
  b.store = store;
  b.env = env;
  b.live_dir = live;
  b.reopen = [live] { return engine::Agent::Open(AgentCfg(live)); };
  loop.AttachSnapshots(std::move(b));
}

StatusOr<nlohmann::json> Snapshot(TickLoop& loop, const std::string& label) {
  auto p = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
  auto f = p->get_future();
  loop.SnapshotCreate(label, "manual", [p](StatusOr<nlohmann::json> r) { p->set_value(std::move(r)); });
  return f.get();
}

StatusOr<nlohmann::json> Rollback(TickLoop& loop, uint64_t id) {
  auto p = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
  auto f = p->get_future();
  loop.SnapshotRollback(id, [p](StatusOr<nlohmann::json> r) { p->set_value(std::move(r)); });
  return f.get();
}

// A session part; `tag` varies tones and keys. Ends with a partial hop so a
// snapshot has buffered audio to carry, and with an imposed action running.
std::vector<Input> Part(int tag, int reps) {
  std::vector<Input> v;
  for (int r = 0; r < reps; ++r) {
    Input tone;
    tone.kind = Input::Kind::kAudio;
    const double f = 300.0 + 110.0 * ((tag + r) % 7);
    for (int i = 0; i < 3800 + 170 * ((r + tag) % 5); ++i) {
      tone.samples.push_back(static_cast<float>(0.3 * std::sin(2 * std::numbers::pi * f * i / 11025.0)));
    }
    v.push_back(tone);
    Input im;
    im.kind = Input::Kind::kImpose;
    im.value = 1 + (r + tag) % 3;
    im.ticks = 10;
    v.push_back(im);
    Input s;
    s.kind = Input::Kind::kSilence;
    s.silence_samples = 2500 + 37 * static_cast<uint64_t>(r);
    v.push_back(s);
    Input rw;
    rw.kind = Input::Kind::kReward;
    rw.value = r % 2 ? -1 : 1;
    v.push_back(rw);
  }
  Input partial;
  partial.kind = Input::Kind::kAudio;
  partial.samples.assign(123, 0.01f);
  v.push_back(partial);
  Input im;
  im.kind = Input::Kind::kImpose;
  im.value = 2;
  im.ticks = 30;
  v.push_back(im);
  char key[64];
  for (size_t i = 0; i < v.size(); ++i) {
    std::snprintf(key, sizeof key, "p%d-%zu", tag, i);  // (GCC 12 -Wrestrict false positive on +)
    v[i].key = key;
  }
  return v;
}

void Feed(TickLoop& loop, std::vector<Input> inputs) {
  for (Input& in : inputs) {
    const InputResult r = SubmitAndWait(loop, std::move(in));
    ASSERT_TRUE(r.status.ok()) << r.status.ToString();
  }
}

struct Dirs {
  explicit Dirs(const std::string& name) : root((fs::path(::testing::TempDir()) / name).string()) {
    fs::remove_all(root);
    fs::create_directories(root);
  }
  ~Dirs() { fs::remove_all(root); }
  std::string Sub(const std::string& s) const { return (fs::path(root) / s).string(); }
  std::string root;
};

TEST(TickLoopSnapshotTest, RestoreReplayContinueEqualsTheUninterruptedLoop) {
  Dirs d("sail_tick_loop_snapshot_restore");
  // Reference: all three parts, uninterrupted, anonymous memory.
  nlohmann::json want2, want3;
  {
    auto ref = MakeLoop("");
    ref->Start();
    Feed(*ref, Part(1, 5));
    Feed(*ref, Part(2, 5));
    want2 = StatusOf(*ref);
    Feed(*ref, Part(3, 12));  // enough to grow the trees past their reopened size
    want3 = StatusOf(*ref);
    (void)ref->Stop();
  }
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok()) << journal.status().ToString();
  uint64_t snap_id = 0;
  {
    auto live = MakeLoop(d.Sub("live1"));
    live->AttachJournal(journal.value().get());
    Bind(*live, store.value().get(), Env::Default(), d.Sub("live1"));
    live->Start();
    Feed(*live, Part(1, 5));
    auto s = Snapshot(*live, "one");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    snap_id = std::stoull((*s)["id"].get<std::string>());
    EXPECT_EQ(StatusOf(*live)["head"], (*s)["id"]);
    Feed(*live, Part(2, 5));
    EXPECT_EQ(StatusOf(*live)["state_hash"], want2["state_hash"]);
    // "Crash": the loop goes away without a shutdown snapshot mattering,
    // because recovery below starts from snapshot `one` into other files.
    (void)live->Stop();
  }
  // Recovery as saild does it: restore into a live directory, load the
  // blobs, replay the journal after the snapshot's journal_seq.
  auto row = store.value()->Get(snap_id);
  ASSERT_TRUE(row.ok());
  ASSERT_TRUE(store.value()->Restore(snap_id, d.Sub("live2"), 0).ok());
  {
    auto rec = MakeLoop(d.Sub("live2"));
    rec->AttachJournal(journal.value().get());
    Bind(*rec, store.value().get(), Env::Default(), d.Sub("live2"));
    Status ls = rec->LoadSnapshot(*row);
    ASSERT_TRUE(ls.ok()) << ls.ToString();
    uint64_t n = 0;
    Status rs = rec->Replay(*journal.value(), row->journal_seq, &n);
    ASSERT_TRUE(rs.ok()) << rs.ToString();
    EXPECT_EQ(n, Part(2, 5).size());
    rec->Start();
    const nlohmann::json got2 = StatusOf(*rec);
    EXPECT_EQ(got2["tick"], want2["tick"]);
    EXPECT_EQ(got2["state_hash"], want2["state_hash"]);
    EXPECT_EQ(got2["buffered_samples"], want2["buffered_samples"]);
    EXPECT_EQ(got2["imposed"], want2["imposed"]);
    // Keys came back: a re-send of part 1 is a duplicate.
    std::vector<Input> p1 = Part(1, 5);
    const InputResult dup = SubmitAndWait(*rec, std::move(p1[0]));
    EXPECT_TRUE(dup.result.value("duplicate", false));
    Feed(*rec, Part(3, 12));
    const nlohmann::json got3 = StatusOf(*rec);
    EXPECT_EQ(got3["tick"], want3["tick"]);
    EXPECT_EQ(got3["state_hash"], want3["state_hash"]);
    (void)rec->Stop();
  }
  // The trees reopened above grew after their reopen; they reopen again.
  auto again = engine::Agent::Open(AgentCfg(d.Sub("live2")));
  EXPECT_TRUE(again.ok()) << again.status().ToString();
}

// Snapshot requests that arrive while one is being written (a timer and a
// client at once) queue behind it; each one is taken, in order.
TEST(TickLoopSnapshotTest, ConcurrentRequestsQueueBehindTheWriter) {
  Dirs d("sail_tick_loop_snapshot_queue");
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok());
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  auto loop = MakeLoop(d.Sub("live"));
  loop->AttachJournal(journal.value().get());
  Bind(*loop, store.value().get(), Env::Default(), d.Sub("live"));
  loop->Start();
  Feed(*loop, Part(1, 2));
  std::vector<std::future<StatusOr<nlohmann::json>>> results;
  for (int i = 0; i < 6; ++i) {
    auto p = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
    results.push_back(p->get_future());
    loop->SnapshotCreate("q", "manual", [p](StatusOr<nlohmann::json> r) { p->set_value(std::move(r)); });
    if (i == 2) {
      auto q = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
      results.push_back(q->get_future());
      loop->SnapshotRollback(1, [q](StatusOr<nlohmann::json> r) { q->set_value(std::move(r)); });
    }
  }
  for (auto& f : results) {
    StatusOr<nlohmann::json> r = f.get();
    EXPECT_TRUE(r.ok()) << r.status().ToString();
  }
  auto list = store.value()->List();
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->size(), 7u);  // 6 snapshots + the rollback's undo
  (void)loop->Stop();
}

TEST(TickLoopSnapshotTest, FaultAtEverySnapshotSiteIsReportedAndChangesNothing) {
  Dirs d("sail_tick_loop_snapshot_faults");
  FaultInjectionEnv env(Env::Default());
  auto store = storage::SnapshotStore::Open(&env, d.Sub("store"));
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  auto loop = MakeLoop(d.Sub("live"));
  loop->AttachJournal(journal.value().get());
  Bind(*loop, store.value().get(), &env, d.Sub("live"));
  loop->Start();
  Feed(*loop, Part(1, 3));
  ASSERT_TRUE(Snapshot(*loop, "base").ok());
  int tag = 10;
  int failures = 0, sites = 0;
  for (FaultOp op : {FaultOp::kCreate, FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir}) {
    // Count this op's sites in a clean snapshot, then fail each in turn.
    Feed(*loop, Part(tag++, 1));
    const uint64_t c0 = env.Count(op);
    ASSERT_TRUE(Snapshot(*loop, "count").ok());
    const uint64_t n_sites = env.Count(op) - c0;
    for (uint64_t n = 1; n <= n_sites; ++n) {
      Feed(*loop, Part(tag++, 1));
      const nlohmann::json before = StatusOf(*loop);
      env.FailNth(op, n, op == FaultOp::kWrite ? ENOSPC : EIO);
      auto s = Snapshot(*loop, "faulty");
      env.ClearFaults();
      ++sites;
      const nlohmann::json during = StatusOf(*loop);
      EXPECT_EQ(during["state_hash"], before["state_hash"]);
      if (!s.ok()) {
        ++failures;
        EXPECT_FALSE(during["snapshots"]["error"].get<std::string>().empty());
        EXPECT_EQ(during["head"], before["head"]) << s.status().ToString();
      }
      // Learning inputs keep working (the journal is fine), and the next
      // snapshot succeeds and becomes the head.
      Feed(*loop, Part(tag++, 1));
      auto ok = Snapshot(*loop, "after");
      ASSERT_TRUE(ok.ok()) << ok.status().ToString();
      EXPECT_EQ(StatusOf(*loop)["head"], (*ok)["id"]);
      EXPECT_TRUE(StatusOf(*loop)["snapshots"]["error"].get<std::string>().empty());
    }
  }
  EXPECT_GE(sites, 5);
  EXPECT_EQ(failures, sites);  // every site, when it fails, fails the snapshot
  // Rollback faults: the state is unchanged after each failure; then it works.
  const nlohmann::json now = StatusOf(*loop);
  auto list = store.value()->List();
  ASSERT_TRUE(list.ok());
  const uint64_t target = list->front().id;
  int rb_failures = 0;
  for (FaultOp op : {FaultOp::kWrite, FaultOp::kSync, FaultOp::kRename, FaultOp::kSyncDir, FaultOp::kTruncate}) {
    for (uint64_t n = 1; n <= 3; ++n) {
      const nlohmann::json before = StatusOf(*loop);
      env.FailNth(op, n, EIO);
      auto r = Rollback(*loop, target);
      env.ClearFaults();
      if (r.ok()) {
        // This site was not reached: undo, so the next round starts equal.
        auto u = Rollback(*loop, std::stoull((*r)["undo"].get<std::string>()));
        ASSERT_TRUE(u.ok()) << u.status().ToString();
        EXPECT_EQ(StatusOf(*loop)["state_hash"], before["state_hash"]);
        continue;
      }
      ++rb_failures;
      EXPECT_EQ(StatusOf(*loop)["state_hash"], before["state_hash"]) << r.status().ToString();
      EXPECT_EQ(StatusOf(*loop)["tick"], before["tick"]);
    }
  }
  EXPECT_GT(rb_failures, 4);
  EXPECT_EQ(StatusOf(*loop)["state_hash"], now["state_hash"]);
  auto r = Rollback(*loop, target);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  storage::VerifyReport rep;
  EXPECT_TRUE(store.value()->Verify(0, &rep).ok());
  std::printf("[ info ] %d snapshot fault sites (%d failed as injected), %d rollback faults refused cleanly\n", sites,
              failures, rb_failures);
  (void)loop->Stop();
}

}  // namespace
}  // namespace sail::daemon
