// The tick loop with an input journal (docs/storage.md §9b): inputs are
// journaled before they are applied, a replay into a fresh agent gives the
// same state and keys, and a journal that cannot persist refuses inputs
// (applying nothing) until it can again.
#include <gtest/gtest.h>

#include <cerrno>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <future>
#include <memory>
#include <numbers>
#include <thread>

#include "daemon/input_codec.h"
#include "daemon/tick_loop.h"
#include "tests/daemon/tick_loop_util.h"
#include "engine/agent/agent.h"
#include "storage/journal.h"
#include "tests/ihdr/full_disk_fs.h"
#include "util/env.h"

namespace sail::daemon {
namespace {

using testing::StatusOf;
using testing::SubmitAndWait;

std::unique_ptr<TickLoop> MakeLoop(ClockMode clock) {
  engine::AgentConfig cfg;
  cfg.effectors = 3;
  auto agent = engine::Agent::Open(cfg);
  EXPECT_TRUE(agent.ok()) << agent.status().ToString();
  TickLoopConfig tc;
  tc.clock = clock;
  tc.rt_priority = 0;
  return std::make_unique<TickLoop>(std::move(agent).value(), tc);
}

std::vector<Input> Session() {
  std::vector<Input> v;
  for (int r = 0; r < 6; ++r) {
    Input tone;
    tone.kind = Input::Kind::kAudio;
    for (int i = 0; i < 4000 + 300 * r; ++i) {
      tone.samples.push_back(static_cast<float>(0.3 * std::sin(2 * std::numbers::pi * (r % 2 ? 880 : 440) * i / 11025.0)));
    }
    v.push_back(tone);
    Input im;
    im.kind = Input::Kind::kImpose;
    im.value = 1 + r % 3;
    im.ticks = 10;
    v.push_back(im);
    Input s;
    s.kind = Input::Kind::kSilence;
    s.silence_samples = 3000 + 17 * static_cast<uint64_t>(r);
    // Every other silence is the teacher's "until idle" wait: the replay must
    // cut it at the same tick.
    s.until_idle = r % 2 == 0;
    v.push_back(s);
    Input rw;
    rw.kind = Input::Kind::kReward;
    rw.value = r % 2 ? -1 : 1;
    v.push_back(rw);
    if (r == 3) {
      Input fr;
      fr.kind = Input::Kind::kFreeze;
      fr.value = 1;
      v.push_back(fr);
    }
  }
  for (size_t i = 0; i < v.size(); ++i) {
    v[i].key = "k";  // (not "k" + to_string: GCC 12 -Wrestrict false positive)
    v[i].key += std::to_string(i);
  }
  return v;
}

std::string TempDir(const std::string& name) {
  const auto d = std::filesystem::path(::testing::TempDir()) / name;
  std::filesystem::remove_all(d);
  return d.string();
}

TEST(TickLoopJournalTest, ReplayIntoAFreshAgentGivesTheSameStateAndKeys) {
  const std::string dir = TempDir("sail_tick_loop_journal_replay");
  auto journal = storage::Journal::Open(Env::Default(), dir);
  ASSERT_TRUE(journal.ok()) << journal.status().ToString();
  nlohmann::json live;
  {
    auto loop = MakeLoop(ClockMode::kStepped);
    loop->AttachJournal(journal.value().get());
    loop->Start();
    for (Input& in : Session()) ASSERT_TRUE(SubmitAndWait(*loop, std::move(in)).status.ok());
    live = StatusOf(*loop);
    (void)loop->Stop();
  }
  EXPECT_EQ(journal.value()->last_seq(), Session().size());
  ASSERT_GT(live["tick"].get<uint64_t>(), 100u);

  auto again = MakeLoop(ClockMode::kStepped);
  again->AttachJournal(journal.value().get());
  uint64_t n = 0;
  const Status st = again->Replay(*journal.value(), 0, &n);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(n, Session().size());
  again->Start();
  const nlohmann::json replayed = StatusOf(*again);
  EXPECT_EQ(replayed["tick"], live["tick"]);
  EXPECT_EQ(replayed["state_hash"], live["state_hash"]);
  EXPECT_EQ(replayed["frozen"], true);
  // The keys came back with the replay: a re-send is a duplicate, not applied
  // twice and not journaled again.
  std::vector<Input> s = Session();
  const InputResult dup = SubmitAndWait(*again, std::move(s[0]));
  EXPECT_TRUE(dup.status.ok());
  EXPECT_EQ(dup.result.value("duplicate", false), true);
  EXPECT_EQ(StatusOf(*again)["state_hash"], live["state_hash"]);
  EXPECT_EQ(journal.value()->last_seq(), Session().size());
  (void)again->Stop();
  std::filesystem::remove_all(dir);
}

TEST(TickLoopJournalTest, InputsThatCannotBePersistedAreRefusedUntilTheDiskRecovers) {
  const std::string dir = TempDir("sail_tick_loop_journal_faults");
  FaultInjectionEnv env(Env::Default());
  auto journal = storage::Journal::Open(&env, dir);
  ASSERT_TRUE(journal.ok()) << journal.status().ToString();
  auto loop = MakeLoop(ClockMode::kStepped);
  loop->AttachJournal(journal.value().get());
  loop->Start();
  std::vector<Input> s = Session();
  ASSERT_TRUE(SubmitAndWait(*loop, std::move(s[0])).status.ok());
  const nlohmann::json before = StatusOf(*loop);

  for (const auto& [op, err] : {std::pair{FaultOp::kWrite, ENOSPC}, std::pair{FaultOp::kSync, EIO}}) {
    env.SetError(op, err);
    for (int i = 0; i < 3; ++i) {
      Input in = s[1];
      const InputResult r = SubmitAndWait(*loop, std::move(in));
      ASSERT_FALSE(r.status.ok());
      EXPECT_EQ(r.status.code(), err == ENOSPC ? StatusCode::kNoSpace : StatusCode::kIOError) << r.status.ToString();
      EXPECT_NE(r.status.message().find("cannot persist input"), std::string::npos) << r.status.ToString();
    }
    const nlohmann::json during = StatusOf(*loop);  // status keeps serving
    EXPECT_EQ(during["tick"], before["tick"]);
    EXPECT_EQ(during["state_hash"], before["state_hash"]);
    EXPECT_FALSE(during["journal"]["error"].get<std::string>().empty());
    env.ClearFaults();
  }
  // The disk is back: the same input (same key) is applied once.
  for (size_t i = 1; i < 4; ++i) {
    const InputResult r = SubmitAndWait(*loop, std::move(s[i]));
    ASSERT_TRUE(r.status.ok()) << r.status.ToString();
    EXPECT_FALSE(r.result.value("duplicate", false));
  }
  const nlohmann::json after = StatusOf(*loop);
  EXPECT_TRUE(after["journal"]["error"].get<std::string>().empty());
  EXPECT_GT(after["journal"]["persist_errors"].get<uint64_t>(), 0u);
  (void)loop->Stop();

  // What was committed replays to the same state as a loop that never failed.
  auto clean = MakeLoop(ClockMode::kStepped);
  clean->Start();
  std::vector<Input> s2 = Session();
  for (size_t i = 0; i < 4; ++i) ASSERT_TRUE(SubmitAndWait(*clean, std::move(s2[i])).status.ok());
  const nlohmann::json want = StatusOf(*clean);
  (void)clean->Stop();
  auto reopened = storage::Journal::Open(Env::Default(), dir);
  ASSERT_TRUE(reopened.ok()) << reopened.status().ToString();
  auto replay = MakeLoop(ClockMode::kStepped);
  uint64_t n = 0;
  ASSERT_TRUE(replay->Replay(*reopened.value(), 0, &n).ok());
  EXPECT_EQ(n, 4u);
  replay->Start();
  EXPECT_EQ(StatusOf(*replay)["state_hash"], want["state_hash"]);
  EXPECT_EQ(StatusOf(*replay)["tick"], want["tick"]);
  (void)replay->Stop();
  std::filesystem::remove_all(dir);
}

// The live trees cannot grow (a full disk under DIR/live): the agent refuses
// the tick before anything changes (engine/agent/agent.h), and the loop
// consumes nothing either (the hop stays buffered, tick_error says why), so
// the tick runs once there is room, and both the live state and a replay of
// the journal equal a loop that never failed.
// A loop over an agent whose file-backed trees (DIR/live) go through a
// FullDiskFs, with a journal in DIR/journal; for the tests of ticks the
// trees cannot grow for.
struct FullTreesLoop {
  std::string dir;
  engine::ihdr::testing::FullDiskFs fs;
  std::unique_ptr<storage::Journal> journal;
  std::unique_ptr<TickLoop> loop;

  // Armed before the loop starts, if `armed`. False (and a test failure) if
  // something cannot be opened.
  bool Open(const std::string& name, ClockMode clock, bool armed) {
    dir = TempDir(name);
    std::filesystem::create_directories(dir);
    auto j = storage::Journal::Open(Env::Default(), dir + "/journal");
    EXPECT_TRUE(j.ok()) << j.status().ToString();
    if (!j.ok()) return false;
    journal = std::move(*j);
    engine::AgentConfig cfg;
    cfg.effectors = 3;
    cfg.memory_dir = dir + "/live";
    cfg.fs = &fs;
    auto agent = engine::Agent::Open(cfg);
    EXPECT_TRUE(agent.ok()) << agent.status().ToString();
    if (!agent.ok()) return false;
    TickLoopConfig tc;
    tc.clock = clock;
    tc.rt_priority = 0;
    fs.armed = armed;
    loop = std::make_unique<TickLoop>(std::move(agent).value(), tc);
    loop->AttachJournal(journal.get());
    loop->Start();
    return true;
  }
  ~FullTreesLoop() {
    loop.reset();
    if (!dir.empty()) std::filesystem::remove_all(dir);
  }
};

TEST(TickLoopJournalTest, TicksTheTreesCannotGrowForRunLaterAndReplayTheSame) {
  FullTreesLoop t;
  ASSERT_TRUE(t.Open("sail_tick_loop_full_trees", ClockMode::kStepped, /*armed=*/false));
  TickLoop& loop = *t.loop;
  auto& fs = t.fs;
  auto& journal = t.journal;
  std::vector<Input> s = Session();
  // The first tick already needs the trees' files to grow: every tick of the
  // tone is refused, and its reply waits.
  fs.armed = true;
  auto p = std::make_shared<std::promise<InputResult>>();
  std::future<InputResult> tone = p->get_future();
  s[0].done = [p](InputResult r) { p->set_value(std::move(r)); };
  loop.Submit(std::move(s[0]));
  nlohmann::json during = StatusOf(loop);
  for (int i = 0; i < 100000 && during["tick_errors"].get<uint64_t>() == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
    during = StatusOf(loop);
  }
  ASSERT_GT(during["tick_errors"].get<uint64_t>(), 0u);
  EXPECT_EQ(during["tick"], 0u);
  EXPECT_NE(during["tick_error"].get<std::string>().find("NoSpace"), std::string::npos) << during.dump();
  EXPECT_GT(during["buffered_samples"].get<uint64_t>(), 0u);
  EXPECT_EQ(journal->last_seq(), 1u);  // acknowledged as durable
  // Room again: the next input runs the tone's ticks first, then its own.
  fs.armed = false;
  for (size_t i = 1; i < s.size(); ++i) ASSERT_TRUE(SubmitAndWait(loop, std::move(s[i])).status.ok()) << i;
  ASSERT_TRUE(tone.get().status.ok());
  const nlohmann::json live = StatusOf(loop);
  EXPECT_TRUE(live["tick_error"].get<std::string>().empty());
  EXPECT_GT(fs.failures.load(), 0);
  (void)loop.Stop();

  auto clean = MakeLoop(ClockMode::kStepped);
  clean->Start();
  for (Input& in : Session()) ASSERT_TRUE(SubmitAndWait(*clean, std::move(in)).status.ok());
  const nlohmann::json want = StatusOf(*clean);
  (void)clean->Stop();
  EXPECT_EQ(live["state_hash"], want["state_hash"]);
  EXPECT_EQ(live["tick"], want["tick"]);
  auto replay = MakeLoop(ClockMode::kStepped);
  uint64_t n = 0;
  ASSERT_TRUE(replay->Replay(*journal, 0, &n).ok());
  EXPECT_EQ(n, Session().size());
  replay->Start();
  EXPECT_EQ(StatusOf(*replay)["state_hash"], want["state_hash"]);
  (void)replay->Stop();
}

// Realtime, stopped while the live trees cannot grow: the in-flight batch,
// journaled for a tick the refused ticks never reach, is answered as
// persisted and resuming after the restart without being applied, and the
// journal it leaves replays (no idle record going back from the batch's
// tick), applying the batch at its tick.
TEST(TickLoopJournalTest, RealtimeStopWhileTicksAreHeldLeavesAJournalThatReplays) {
  FullTreesLoop t;
  // Armed from the start: the first tick already needs the files to grow.
  ASSERT_TRUE(t.Open("sail_tick_loop_full_trees_realtime", ClockMode::kRealtime, /*armed=*/true));
  auto& loop = t.loop;
  auto& journal = t.journal;
  nlohmann::json st = StatusOf(*loop);
  while (st["tick_errors"].get<uint64_t>() == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
    st = StatusOf(*loop);
  }
  Input im;
  im.kind = Input::Kind::kImpose;
  im.value = 2;
  im.ticks = 5;
  im.key = "held";
  auto p = std::make_shared<std::promise<InputResult>>();
  std::future<InputResult> reply = p->get_future();
  im.done = [p](InputResult r) { p->set_value(std::move(r)); };
  loop->Submit(std::move(im));
  // The batch is journaled for tick kJournalLeadTicks, which is never reached.
  while (StatusOf(*loop)["journal"]["in_flight"].get<uint64_t>() == 0) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(StatusOf(*loop)["tick"], 0u);
  // (The flush at the stop fails too: the disk is still full.)
  (void)loop->Stop();
  const InputResult r = reply.get();
  ASSERT_TRUE(r.status.ok()) << r.status.ToString();
  EXPECT_EQ(r.result.value("persisted", false), true) << r.result.dump();
  EXPECT_EQ(r.result.value("resumes_after_restart", false), true) << r.result.dump();
  loop.reset();

  auto replay = MakeLoop(ClockMode::kRealtime);
  uint64_t n = 0;
  const Status rs = replay->Replay(*journal, 0, &n);
  ASSERT_TRUE(rs.ok()) << rs.ToString();
  EXPECT_EQ(n, journal->last_seq());
  replay->Start();
  EXPECT_GE(StatusOf(*replay)["tick"].get<uint64_t>(), TickLoop::kJournalLeadTicks);
  // The replay applied the batch: its key is known.
  Input again;
  again.kind = Input::Kind::kImpose;
  again.value = 2;
  again.ticks = 5;
  again.key = "held";
  EXPECT_EQ(SubmitAndWait(*replay, std::move(again)).result.value("duplicate", false), true);
  (void)replay->Stop();
}

// Realtime: inputs are journaled kJournalLeadTicks ahead on a helper thread
// (in batches when they arrive together) and applied at the tick their record
// names; a replay of the journal runs the same ticks with the same inputs.
TEST(TickLoopJournalTest, RealtimeInputsApplyAtTheirRecordsTickAndReplayTheSame) {
  const std::string dir = TempDir("sail_tick_loop_journal_realtime");
  auto journal = storage::Journal::Open(Env::Default(), dir);
  ASSERT_TRUE(journal.ok()) << journal.status().ToString();
  std::vector<Input> session = Session();
  for (Input& in : session) in.until_idle = false;  // stepped only
  const size_t n_inputs = session.size();
  std::vector<std::pair<uint64_t, uint64_t>> impose_ticks;  // (tick before submit, reply tick)
  std::vector<TelemetryRecord> live;
  {
    auto loop = MakeLoop(ClockMode::kRealtime);
    loop->AttachJournal(journal.value().get());
    loop->Start();
    std::vector<std::future<InputResult>> pipelined;
    for (size_t i = 0; i < session.size(); ++i) {
      Input& in = session[i];
      if (i % 4 == 3) {
        // Three inputs sent at once (one batch or more), then one waited for.
        auto p = std::make_shared<std::promise<InputResult>>();
        pipelined.push_back(p->get_future());
        in.done = [p](InputResult r) { p->set_value(std::move(r)); };
        loop->Submit(std::move(in));
        continue;
      }
      const bool impose = in.kind == Input::Kind::kImpose;
      const uint64_t before = StatusOf(*loop)["tick"].get<uint64_t>();
      const InputResult r = SubmitAndWait(*loop, std::move(in));
      ASSERT_TRUE(r.status.ok()) << r.status.ToString();
      if (impose) impose_ticks.push_back({before, r.result["tick"].get<uint64_t>()});
    }
    for (auto& f : pipelined) ASSERT_TRUE(f.get().status.ok());
    // Let the last audio play out.
    while (StatusOf(*loop)["buffered_samples"].get<uint64_t>() > 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    ASSERT_TRUE(loop->Stop().ok());
    live = loop->ring().Last(loop->ring().capacity());
  }
  ASSERT_FALSE(impose_ticks.empty());
  for (const auto& [before, applied] : impose_ticks) {
    EXPECT_GE(applied, before + TickLoop::kJournalLeadTicks);
  }
  // Every input record names the tick its reply gave (imposes) or later.
  uint64_t records = 0, idle = 0;
  std::vector<uint64_t> record_impose_ticks;
  ASSERT_TRUE(journal.value()
                  ->Replay(0, [&](const storage::JournalRecord& rec) -> Status {
                    auto d = DecodeInput(rec.type, rec.key, rec.payload);
                    if (!d.ok()) return d.status();
                    if (d->idle) {
                      ++idle;
                    } else {
                      ++records;
                      if (d->input.kind == Input::Kind::kImpose) record_impose_ticks.push_back(d->tick);
                    }
                    return Status::Ok();
                  })
                  .ok());
  EXPECT_EQ(records, n_inputs);
  EXPECT_GT(idle, 0u);
  ASSERT_GE(record_impose_ticks.size(), impose_ticks.size());
  // The waited-for imposes are every other impose (i % 4 != 3 pattern): match by value.
  for (const auto& [before, applied] : impose_ticks) {
    EXPECT_NE(std::find(record_impose_ticks.begin(), record_impose_ticks.end(), applied), record_impose_ticks.end())
        << "impose replied tick " << applied << " has no record at that tick";
  }

  auto again = MakeLoop(ClockMode::kRealtime);
  uint64_t n = 0;
  const Status st = again->Replay(*journal.value(), 0, &n);
  ASSERT_TRUE(st.ok()) << st.ToString();
  EXPECT_EQ(n, records + idle);
  const auto replayed = again->ring().Last(again->ring().capacity());
  ASSERT_EQ(replayed.size(), live.size());
  ASSERT_GT(live.size(), 200u);
  for (size_t i = 0; i < live.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(replayed[i].t.tick, live[i].t.tick);
    EXPECT_EQ(replayed[i].t.executed_action, live[i].t.executed_action);
    EXPECT_EQ(replayed[i].t.imposed_action, live[i].t.imposed_action);
    EXPECT_EQ(replayed[i].t.reward, live[i].t.reward);
    EXPECT_EQ(replayed[i].t.energy, live[i].t.energy);
    EXPECT_EQ(replayed[i].t.r_confidence, live[i].t.r_confidence);
    EXPECT_EQ(replayed[i].t.p_confidence, live[i].t.p_confidence);
    EXPECT_EQ(replayed[i].t.l2_value, live[i].t.l2_value);
    EXPECT_EQ(replayed[i].joints, live[i].joints);
    if (::testing::Test::HasFailure()) break;
  }
  (void)again->Stop();
  std::filesystem::remove_all(dir);
}

TEST(TickLoopJournalTest, RealtimeInputsThatCannotBePersistedAreRefusedAndNotApplied) {
  const std::string dir = TempDir("sail_tick_loop_journal_realtime_faults");
  FaultInjectionEnv env(Env::Default());
  auto journal = storage::Journal::Open(&env, dir);
  ASSERT_TRUE(journal.ok()) << journal.status().ToString();
  auto loop = MakeLoop(ClockMode::kRealtime);
  loop->AttachJournal(journal.value().get());
  loop->Start();
  std::vector<Input> s = Session();
  ASSERT_TRUE(SubmitAndWait(*loop, std::move(s[0])).status.ok());  // a tone
  const uint64_t seq_before = StatusOf(*loop)["journal"]["last_seq"].get<uint64_t>();
  env.SetError(FaultOp::kSync, EIO);
  Input im = Session()[1];
  im.key = "refused";
  im.value = 2;
  im.ticks = 100000;
  const InputResult r = SubmitAndWait(*loop, std::move(im));
  ASSERT_FALSE(r.status.ok());
  EXPECT_EQ(r.status.code(), StatusCode::kIOError) << r.status.ToString();
  EXPECT_NE(r.status.message().find("cannot persist input"), std::string::npos) << r.status.ToString();
  const nlohmann::json after = StatusOf(*loop);
  EXPECT_EQ(after["imposed"]["ticks_left"], 0) << after["imposed"].dump();
  EXPECT_EQ(after["journal"]["persist_errors"], 1);
  env.ClearFaults();
  // The key was not remembered: the same input is applied once the disk recovers.
  Input again = Session()[1];
  again.key = "refused";
  again.value = 2;
  again.ticks = 100000;
  const InputResult ok = SubmitAndWait(*loop, std::move(again));
  ASSERT_TRUE(ok.status.ok()) << ok.status.ToString();
  EXPECT_FALSE(ok.result.value("duplicate", false));
  const nlohmann::json later = StatusOf(*loop);
  EXPECT_GT(later["imposed"]["ticks_left"].get<int>(), 0);
  EXPECT_GT(later["journal"]["last_seq"].get<uint64_t>(), seq_before);
  EXPECT_TRUE(loop->Stop().ok());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace sail::daemon
