// The tick loop with an input journal (docs/storage.md §9b): inputs are
// journaled before they are applied, a replay into a fresh agent gives the
// same state and keys, and a journal that cannot persist refuses inputs
// (applying nothing) until it can again.
#include <gtest/gtest.h>

#include <cerrno>
#include <cmath>
#include <filesystem>
#include <future>
#include <memory>
#include <numbers>

#include "daemon/tick_loop.h"
#include "tests/daemon/tick_loop_util.h"
#include "engine/agent/agent.h"
#include "storage/journal.h"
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

}  // namespace
}  // namespace sail::daemon
