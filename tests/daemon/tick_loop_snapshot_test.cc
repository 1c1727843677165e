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
#include <thread>

#include "daemon/tick_loop.h"
#include "tests/daemon/tick_loop_util.h"
#include "engine/agent/agent.h"
#include "storage/journal.h"
#include "storage/live_file_system.h"
#include "storage/snapshot_store.h"
#include "util/env.h"
#include "util/hash.h"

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

// Known problem 5 (docs/storage.md §11): a snapshot requested after an input
// must not overtake it when both wait in the same wake-up of the tick thread.
// The tick thread is held in a status query while audio A, snapshot S1, audio
// B and snapshot S2 are queued in that order; before the fix both snapshots
// ran first, at the tick before A.
TEST(TickLoopSnapshotTest, ControlsDoNotOvertakeInputsQueuedBeforeThem) {
  Dirs d("sail_tick_loop_snapshot_order");
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok());
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  auto loop = MakeLoop(d.Sub("live"));
  loop->AttachJournal(journal.value().get());
  Bind(*loop, store.value().get(), Env::Default(), d.Sub("live"));
  loop->Start();
  Feed(*loop, Part(1, 1));
  const uint64_t before = StatusOf(*loop)["tick"].get<uint64_t>();
  std::promise<void> entered, gate;
  std::shared_future<void> open = gate.get_future().share();
  loop->Query([&entered, open](const nlohmann::json&) {
    entered.set_value();
    open.wait();
  });
  entered.get_future().wait();  // the tick thread is inside the query now
  auto audio = [](int hops, float level) {
    Input in;
    in.kind = Input::Kind::kAudio;
    in.samples.assign(static_cast<size_t>(hops) * engine::kHopSamples, level);
    return in;
  };
  auto submit = [&](Input in) {
    auto p = std::make_shared<std::promise<InputResult>>();
    auto f = p->get_future();
    in.done = [p](InputResult r) { p->set_value(std::move(r)); };
    loop->Submit(std::move(in));
    return f;
  };
  auto snapshot = [&](const std::string& label) {
    auto p = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
    auto f = p->get_future();
    loop->SnapshotCreate(label, "manual", [p](StatusOr<nlohmann::json> r) { p->set_value(std::move(r)); });
    return f;
  };
  auto a = submit(audio(20, 0.05f));
  auto s1 = snapshot("after-a");
  auto b = submit(audio(30, -0.05f));
  auto s2 = snapshot("after-b");
  gate.set_value();
  const InputResult ra = a.get(), rb = b.get();
  ASSERT_TRUE(ra.status.ok()) << ra.status.ToString();
  ASSERT_TRUE(rb.status.ok()) << rb.status.ToString();
  StatusOr<nlohmann::json> r1 = s1.get(), r2 = s2.get();
  ASSERT_TRUE(r1.ok()) << r1.status().ToString();
  ASSERT_TRUE(r2.ok()) << r2.status().ToString();
  // Part() leaves 123 samples buffered: A plays 20 whole hops, B 30 more.
  EXPECT_EQ((*r1)["tick"].get<uint64_t>(), before + 20);
  EXPECT_EQ((*r2)["tick"].get<uint64_t>(), before + 50);
  // And each snapshot's journal position covers exactly the inputs before it.
  EXPECT_EQ((*r2)["journal_seq"].get<uint64_t>(), (*r1)["journal_seq"].get<uint64_t>() + 1);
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


std::string FileBytes(const std::string& path) {
  std::string out;
  if (Status s = Env::Default()->ReadFileToString(path, &out); !s.ok()) return "(unreadable: " + s.ToString() + ")";
  return out;
}

// Capture marks only the arena chunks whose checksum changed since the head
// (the side files' diff; docs/storage.md §9c), with the live trees on the
// no-sync file system saild uses. The diff must miss nothing: after every
// snapshot, the head restored into an empty directory equals the live files
// byte for byte (and after a rollback and a restart-style reload too), while
// the pages examined stay a small part of the trees once they are big.
TEST(TickLoopSnapshotTest, CaptureReadsOnlyChangedChunksAndMissesNothing) {
  Dirs d("sail_tick_loop_snapshot_diff");
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok());
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  const std::string live = d.Sub("live");
  engine::AgentConfig cfg = AgentCfg(live);
  cfg.fs = storage::DefaultLiveFileSystem();
  auto agent = engine::Agent::Open(cfg);
  ASSERT_TRUE(agent.ok());
  TickLoopConfig tc;
  tc.clock = ClockMode::kStepped;
  tc.rt_priority = 0;
  TickLoop loop(std::move(agent).value(), tc);
  loop.AttachJournal(journal.value().get());
  SnapshotBinding b;
  b.store = store.value().get();
  b.env = Env::Default();
  b.live_dir = live;
  b.reopen = [cfg] { return engine::Agent::Open(cfg); };
  loop.AttachSnapshots(std::move(b));
  loop.Start();
  auto same_as_head = [&](const std::string& where) {
    auto h = store.value()->GetHead();
    ASSERT_TRUE(h.ok() && h->has_value());
    const std::string out = d.Sub("check");
    fs::remove_all(out);
    ASSERT_TRUE(store.value()->Restore((*h)->snapshot_id, out, 0).ok());
    int files = 0;
    for (const auto& e : fs::recursive_directory_iterator(live)) {
      if (!e.is_regular_file()) continue;
      const std::string rel = fs::relative(e.path(), live).string();
      EXPECT_EQ(FileBytes(e.path().string()), FileBytes((fs::path(out) / rel).string())) << where << ": " << rel;
      ++files;
    }
    EXPECT_GE(files, 6) << where;
  };
  uint64_t examined_late = 0, total_late = 0;
  for (int round = 0; round < 8; ++round) {
    Feed(loop, Part(50 + round, round == 0 ? 6 : 2));
    auto s = Snapshot(loop, "r" + std::to_string(round));
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    same_as_head("round " + std::to_string(round));
    if (round >= 4) {
      examined_late += (*s)["pages_examined"].get<uint64_t>();
      total_late += (*s)["pages_total"].get<uint64_t>();
    }
    if (round == 5) {
      // A rollback (and its undo) resets the base: the next diffs are
      // relative to the restored files.
      auto r = Rollback(loop, 2);
      ASSERT_TRUE(r.ok()) << r.status().ToString();
      Feed(loop, Part(70, 1));
      auto s2 = Snapshot(loop, "after-rollback");
      ASSERT_TRUE(s2.ok());
      same_as_head("after the rollback");
      auto u = Rollback(loop, std::stoull((*r)["undo"].get<std::string>()));
      ASSERT_TRUE(u.ok()) << u.status().ToString();
      same_as_head("after the undo");
    }
  }
  std::printf("[ info ] rounds 4-7: %llu of %llu pages examined\n", static_cast<unsigned long long>(examined_late),
              static_cast<unsigned long long>(total_late));
  EXPECT_LT(examined_late, total_late);  // the diff, not every page
  // With nothing learned since the head, only the arenas' header pages and
  // the small files are read.
  auto idle = Snapshot(loop, "idle");
  ASSERT_TRUE(idle.ok());
  same_as_head("idle");
  std::printf("[ info ] idle snapshot: %llu of %llu pages examined, %llu written\n",
              static_cast<unsigned long long>((*idle)["pages_examined"].get<uint64_t>()),
              static_cast<unsigned long long>((*idle)["pages_total"].get<uint64_t>()),
              static_cast<unsigned long long>((*idle)["pages_written"].get<uint64_t>()));
  EXPECT_LT((*idle)["pages_examined"].get<uint64_t>() * 10, (*idle)["pages_total"].get<uint64_t>());
  EXPECT_EQ((*idle)["arena_bytes_marked"].get<uint64_t>(), 0u);
  (void)loop.Stop();
}

// Known problem 1 (docs/storage.md): a rollback whose target's state cannot be
// loaded over its trees (here: the agent reopened after the switch has other
// parameters, so the state_hash differs, as for a snapshot saved under other
// --param values) used to exit saild after the live files and the head had
// been switched, and the restart failed on the same head. Now the replaced
// state is put back: the reply is the error, tick and state_hash are those
// before, the head is the undo snapshot (the same state), learning goes on,
// and a restart from the head (restore + load) reproduces it.
TEST(TickLoopSnapshotTest, RollbackWhoseTargetCannotLoadPutsTheReplacedStateBack) {
  Dirs d("sail_tick_loop_snapshot_bad_target");
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok()) << store.status().ToString();
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  const std::string live = d.Sub("live");
  auto loop = MakeLoop(live);
  loop->AttachJournal(journal.value().get());
  auto other_params = std::make_shared<std::atomic<bool>>(false);
  SnapshotBinding b;
  b.store = store.value().get();
  b.env = Env::Default();
  b.live_dir = live;
  b.reopen = [live, other_params] {
    engine::AgentConfig cfg = AgentCfg(live);
    if (other_params->exchange(false)) cfg.params.value.theta += 0.01;
    return engine::Agent::Open(cfg);
  };
  loop->AttachSnapshots(std::move(b));
  loop->Start();
  Feed(*loop, Part(1, 3));
  auto s1 = Snapshot(*loop, "one");
  ASSERT_TRUE(s1.ok()) << s1.status().ToString();
  Feed(*loop, Part(2, 3));
  auto s2 = Snapshot(*loop, "two");
  ASSERT_TRUE(s2.ok()) << s2.status().ToString();
  Feed(*loop, Part(3, 2));
  const nlohmann::json before = StatusOf(*loop);
  other_params->store(true);
  auto r = Rollback(*loop, std::stoull((*s1)["id"].get<std::string>()));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.status().ToString().find("state_hash"), std::string::npos) << r.status().ToString();
  const nlohmann::json after = StatusOf(*loop);
  EXPECT_EQ(after["tick"], before["tick"]);
  EXPECT_EQ(after["state_hash"], before["state_hash"]);
  EXPECT_EQ(after["buffered_samples"], before["buffered_samples"]);
  auto head = store.value()->GetHead();
  ASSERT_TRUE(head.ok() && head->has_value());
  auto undo = store.value()->Get((*head)->snapshot_id);
  ASSERT_TRUE(undo.ok());
  EXPECT_EQ(undo->kind, "pre-rollback");
  EXPECT_EQ(HexU64(undo->state_hash), before["state_hash"].get<std::string>());
  EXPECT_EQ(after["head"].get<std::string>(), std::to_string(undo->id));
  // The keys stayed those of now: part 3 is a duplicate, part 1 too.
  std::vector<Input> p3 = Part(3, 2);
  EXPECT_TRUE(SubmitAndWait(*loop, std::move(p3[0])).result.value("duplicate", false));
  Feed(*loop, Part(4, 2));
  const nlohmann::json more = StatusOf(*loop);
  // A clean rollback works afterwards, and its undo returns here exactly.
  auto ok = Rollback(*loop, std::stoull((*s2)["id"].get<std::string>()));
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_EQ((*ok)["state_hash"], (*s2)["state_hash"]);
  auto back = Rollback(*loop, std::stoull((*ok)["undo"].get<std::string>()));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(StatusOf(*loop)["state_hash"], more["state_hash"]);
  (void)loop->Stop();
  // A restart from the head (the last undo snapshot, which holds `more`)
  // restores and loads.
  auto h = store.value()->GetHead();
  ASSERT_TRUE(h.ok() && h->has_value());
  auto row = store.value()->Get((*h)->snapshot_id);
  ASSERT_TRUE(row.ok());
  ASSERT_TRUE(store.value()->Restore(row->id, d.Sub("live2"), 0).ok());
  auto rec = MakeLoop(d.Sub("live2"));
  Status ls = rec->LoadSnapshot(*row);
  ASSERT_TRUE(ls.ok()) << ls.ToString();
  rec->Start();
  EXPECT_EQ(StatusOf(*rec)["state_hash"], more["state_hash"]);
  (void)rec->Stop();
  storage::VerifyReport rep;
  EXPECT_TRUE(store.value()->Verify(0, &rep).ok());
}

// Known problem 1, checked before the switch: a target whose loop blob,
// agent blob or keys are damaged or of another agent shape is refused with
// nothing switched (no undo snapshot, head and live files unchanged).
TEST(TickLoopSnapshotTest, RollbackToAnUnloadableTargetIsRefusedBeforeTheSwitch) {
  Dirs d("sail_tick_loop_snapshot_refused_target");
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  ASSERT_TRUE(store.ok());
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  ASSERT_TRUE(journal.ok());
  // A snapshot made by a K = 2 agent, in the same store.
  uint64_t foreign = 0;
  {
    engine::AgentConfig cfg = AgentCfg(d.Sub("live_k2"));
    cfg.effectors = 2;
    auto agent = engine::Agent::Open(cfg);
    ASSERT_TRUE(agent.ok());
    TickLoopConfig tc;
    tc.clock = ClockMode::kStepped;
    tc.rt_priority = 0;
    TickLoop k2(std::move(agent).value(), tc);
    SnapshotBinding b;
    b.store = store.value().get();
    b.env = Env::Default();
    b.live_dir = d.Sub("live_k2");
    b.reopen = [cfg] { return engine::Agent::Open(cfg); };
    k2.AttachSnapshots(std::move(b));
    k2.Start();
    std::vector<Input> part = Part(1, 1);
    for (Input& in : part) {
      if (in.kind == Input::Kind::kImpose) in.value = 1;
    }
    Feed(k2, part);
    auto s = Snapshot(k2, "k2");
    ASSERT_TRUE(s.ok()) << s.status().ToString();
    foreign = std::stoull((*s)["id"].get<std::string>());
    (void)k2.Stop();
  }
  auto loop = MakeLoop(d.Sub("live"));
  loop->AttachJournal(journal.value().get());
  Bind(*loop, store.value().get(), Env::Default(), d.Sub("live"));
  loop->Start();
  Feed(*loop, Part(2, 2));
  auto mine = Snapshot(*loop, "mine");
  ASSERT_TRUE(mine.ok()) << mine.status().ToString();
  Feed(*loop, Part(3, 1));
  const nlohmann::json before = StatusOf(*loop);
  auto list0 = store.value()->List();
  ASSERT_TRUE(list0.ok());
  auto r = Rollback(*loop, foreign);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << r.status().ToString();
  const nlohmann::json after = StatusOf(*loop);
  EXPECT_EQ(after["tick"], before["tick"]);
  EXPECT_EQ(after["state_hash"], before["state_hash"]);
  EXPECT_EQ(after["head"], (*mine)["id"]);
  auto list1 = store.value()->List();
  ASSERT_TRUE(list1.ok());
  EXPECT_EQ(list1->size(), list0->size());  // no undo snapshot: nothing was switched
  Feed(*loop, Part(4, 1));
  (void)loop->Stop();
}

// Known problem 3: audio that was journaled and applied but not yet played at
// shutdown is persisted (journal, shutdown snapshot): the reply says so
// (ok, "persisted", pending_samples > 0) instead of shutting_down ("not
// applied"), and a restart plays the rest of it: the end state equals an
// uninterrupted run's.
// `before`, then `cut` (a learning input with a key), then `after`, run twice:
// straight through, and with the loop stopped (SIGTERM's path) while `cut` is
// being played, then restarted as saild does (restore the shutdown snapshot,
// load it, replay the journal after it), re-sending `cut` (a duplicate) and
// feeding `after`. Both runs must end in the same tick and state.
struct ShutdownRestart {
  InputResult reply;        // what `cut` was answered at the shutdown
  nlohmann::json want, got;  // status after `after`: uninterrupted, restarted
};
ShutdownRestart StopWhilePlaying(const std::string& name, const std::vector<Input>& before, const Input& cut,
                                 const std::vector<Input>& after) {
  ShutdownRestart out;
  Dirs d(name);
  {
    auto ref = MakeLoop("");
    ref->Start();
    Feed(*ref, before);
    EXPECT_TRUE(SubmitAndWait(*ref, cut).status.ok());
    Feed(*ref, after);
    out.want = StatusOf(*ref);
    (void)ref->Stop();
  }
  auto store = storage::SnapshotStore::Open(Env::Default(), d.Sub("store"));
  auto journal = storage::Journal::Open(Env::Default(), d.Sub("journal"));
  EXPECT_TRUE(store.ok() && journal.ok());
  if (!store.ok() || !journal.ok()) return out;
  {
    auto loop = MakeLoop(d.Sub("live"));
    loop->AttachJournal(journal.value().get());
    Bind(*loop, store.value().get(), Env::Default(), d.Sub("live"));
    loop->Start();
    Feed(*loop, before);
    const uint64_t t0 = StatusOf(*loop)["tick"].get<uint64_t>();
    auto p = std::make_shared<std::promise<InputResult>>();
    auto f = p->get_future();
    Input in = cut;
    in.done = [p](InputResult r) { p->set_value(std::move(r)); };
    loop->Submit(std::move(in));
    // Wait until it is being played (journaled and buffered), then stop.
    while (StatusOf(*loop)["tick"].get<uint64_t>() < t0 + 20) std::this_thread::yield();
    (void)loop->Stop();
    out.reply = f.get();
  }
  auto h = store.value()->GetHead();
  EXPECT_TRUE(h.ok() && h->has_value());
  if (!h.ok() || !h->has_value()) return out;
  auto row = store.value()->Get((*h)->snapshot_id);
  EXPECT_TRUE(row.ok());
  if (!row.ok()) return out;
  EXPECT_EQ(row->kind, "shutdown");
  EXPECT_EQ(row->journal_seq, journal.value()->last_seq());
  EXPECT_TRUE(store.value()->Restore(row->id, d.Sub("live"), 0).ok());
  auto rec = MakeLoop(d.Sub("live"));
  rec->AttachJournal(journal.value().get());
  Bind(*rec, store.value().get(), Env::Default(), d.Sub("live"));
  EXPECT_TRUE(rec->LoadSnapshot(*row).ok());
  uint64_t n = 0;
  EXPECT_TRUE(rec->Replay(*journal.value(), row->journal_seq, &n).ok());
  EXPECT_EQ(n, 0u);  // the shutdown snapshot covers the whole journal
  rec->Start();
  EXPECT_TRUE(SubmitAndWait(*rec, cut).result.value("duplicate", false));
  Feed(*rec, after);
  out.got = StatusOf(*rec);
  (void)rec->Stop();
  return out;
}

TEST(TickLoopSnapshotTest, AudioUnplayedAtShutdownIsAnsweredPersistedAndPlaysAfterRestart) {
  Input long_audio;
  long_audio.kind = Input::Kind::kAudio;
  long_audio.key = "long";
  for (int i = 0; i < 11025 * 60; ++i) {
    long_audio.samples.push_back(static_cast<float>(0.2 * std::sin(2 * std::numbers::pi * (350.0 + i % 7) * i / 11025.0)));
  }
  const ShutdownRestart r = StopWhilePlaying("sail_tick_loop_snapshot_unplayed", Part(1, 1), long_audio, Part(2, 1));
  ASSERT_TRUE(r.reply.status.ok()) << r.reply.status.ToString();
  EXPECT_FALSE(r.reply.shutting_down);
  EXPECT_TRUE(r.reply.result.value("persisted", false)) << r.reply.result.dump();
  EXPECT_GT(r.reply.result.value("pending_samples", uint64_t{0}), 0u) << r.reply.result.dump();
  EXPECT_EQ(r.got["tick"], r.want["tick"]);
  EXPECT_EQ(r.got["state_hash"], r.want["state_hash"]);
}

// A silence "until idle" (protocol `silence` "until": "idle") that a shutdown
// left half-played: its flags travel in the loop blob (version 2), so after
// the restart it still ends at the first idle tick, as the uninterrupted run's
// did. Without them the rest of its 1200 s would play and the ticks would differ.
TEST(TickLoopSnapshotTest, SilenceUntilIdleHalfPlayedAtShutdownEndsAtTheSameTickAfterRestart) {
  std::vector<Input> before = Part(1, 1);
  // The arm moves for 50,000 ticks, so the stop (20 ticks in) comes while it
  // does even when the tick thread runs far ahead of the test's thread (with
  // 300 it had ended the silence before the stop landed on a loaded machine).
  Input impose;
  impose.kind = Input::Kind::kImpose;
  impose.value = 2;
  impose.ticks = 50000;
  before.push_back(impose);
  Input until_idle;
  until_idle.kind = Input::Kind::kSilence;
  until_idle.silence_samples = 11025 * 1200;  // the most: longer than the imposed action
  until_idle.until_idle = true;
  until_idle.want_executed = true;
  until_idle.key = "wait";
  {
    // Straight through it ends early, at the first idle tick.
    auto ref = MakeLoop("");
    ref->Start();
    Feed(*ref, before);
    const InputResult done = SubmitAndWait(*ref, until_idle);
    EXPECT_EQ(done.result["ended"], "idle") << done.result.dump();
    (void)ref->Stop();
  }
  const ShutdownRestart r = StopWhilePlaying("sail_tick_loop_snapshot_until_idle", before, until_idle, Part(2, 1));
  ASSERT_TRUE(r.reply.status.ok()) << r.reply.status.ToString();
  EXPECT_GT(r.reply.result.value("pending_samples", uint64_t{0}), 0u) << r.reply.result.dump();
  EXPECT_EQ(r.got["tick"], r.want["tick"]);
  EXPECT_EQ(r.got["state_hash"], r.want["state_hash"]);
}

}  // namespace
}  // namespace sail::daemon
