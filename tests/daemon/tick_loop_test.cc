// The tick loop with the real agent (engine/agent): stepped determinism, event
// timing, idempotency, completions, realtime progress, shutdown.
#include <gtest/gtest.h>

#include <cmath>
#include <future>
#include <memory>
#include <numbers>
#include <thread>

#include "daemon/idempotency.h"
#include "daemon/tick_loop.h"
#include "tests/daemon/tick_loop_util.h"
#include "engine/agent/agent.h"

namespace sail::daemon {
namespace {

using testing::StatusOf;
using testing::SubmitAndWait;

std::unique_ptr<TickLoop> MakeLoop(ClockMode clock) {
  engine::AgentConfig cfg;
  cfg.effectors = 4;
  auto agent = engine::Agent::Open(cfg);
  EXPECT_TRUE(agent.ok()) << agent.status().ToString();
  TickLoopConfig tc;
  tc.clock = clock;
  tc.telemetry_capacity = 20000;
  auto loop = std::make_unique<TickLoop>(std::move(agent).value(), tc);
  loop->Start();
  return loop;
}

Input Tone(double freq, double seconds, double amp = 0.3) {
  Input in;
  in.kind = Input::Kind::kAudio;
  const size_t n = static_cast<size_t>(seconds * engine::kSampleRate);
  for (size_t i = 0; i < n; ++i) {
    in.samples.push_back(static_cast<float>(amp * std::sin(2 * std::numbers::pi * freq * i / engine::kSampleRate)));
  }
  return in;
}
Input Silence(double seconds) {
  Input in;
  in.kind = Input::Kind::kSilence;
  in.silence_samples = static_cast<uint64_t>(std::llround(seconds * engine::kSampleRate));
  return in;
}
Input Impose(int action, int ticks) {
  Input in;
  in.kind = Input::Kind::kImpose;
  in.value = action;
  in.ticks = ticks;
  return in;
}

// A short teaching session: tones, imposed actions, rewards, a freeze.
void Teach(TickLoop& loop) {
  for (int rep = 0; rep < 3; ++rep) {
    SubmitAndWait(loop, Tone(440, 0.4));
    SubmitAndWait(loop, Impose(1, 10));
    SubmitAndWait(loop, Silence(0.5));
    SubmitAndWait(loop, Tone(1200, 0.4));
    SubmitAndWait(loop, Impose(2, 10));
    Input r;
    r.kind = Input::Kind::kReward;
    r.value = 1;
    SubmitAndWait(loop, std::move(r));
    SubmitAndWait(loop, Silence(0.5));
  }
}

TEST(TickLoopTest, SteppedRunsAreDeterministic) {
  auto a = MakeLoop(ClockMode::kStepped);
  auto b = MakeLoop(ClockMode::kStepped);
  Teach(*a);
  Teach(*b);
  const auto sa = StatusOf(*a), sb = StatusOf(*b);
  EXPECT_GT(sa["tick"].get<uint64_t>(), 100u);
  EXPECT_EQ(sa["tick"], sb["tick"]);
  EXPECT_EQ(sa["state_hash"], sb["state_hash"]);
  const auto ta = a->ring().Last(100000), tb = b->ring().Last(100000);
  ASSERT_EQ(ta.size(), tb.size());
  for (size_t i = 0; i < ta.size(); ++i) {
    EXPECT_EQ(ta[i].t.executed_action, tb[i].t.executed_action) << i;
    EXPECT_EQ(ta[i].tip_x, tb[i].tip_x) << i;
  }
  EXPECT_TRUE(a->Stop().ok());
  EXPECT_TRUE(b->Stop().ok());
}

TEST(TickLoopTest, SteppedEventAppliesAtTheExactTick) {
  auto loop = MakeLoop(ClockMode::kStepped);
  // 551 samples = 2 full hops + 151 buffered: the impose lands in tick 2.
  auto r = SubmitAndWait(*loop, [] {
    Input in = Silence(0);
    in.silence_samples = 551;
    return in;
  }());
  ASSERT_TRUE(r.status.ok());
  EXPECT_EQ(r.result["tick"], 2);
  EXPECT_EQ(r.result["pending_samples"], 151);
  auto imp = SubmitAndWait(*loop, Impose(3, 5));
  EXPECT_EQ(imp.result["tick"], 2);
  EXPECT_EQ(imp.result["until_tick"], 7);
  SubmitAndWait(*loop, Silence(0.5));
  const auto recs = loop->ring().Last(100);
  ASSERT_GE(recs.size(), 10u);
  for (const auto& rec : recs) {
    const bool in_window = rec.t.tick >= 2 && rec.t.tick < 7;
    EXPECT_EQ(rec.t.imposed_action, in_window ? 3 : 0) << "tick " << rec.t.tick;
    if (in_window) {
      EXPECT_EQ(rec.arm_action, 3) << "the arm executes the imposed action";
    }
  }
}

Input UntilIdle(double max_seconds) {
  Input in = Silence(max_seconds);
  in.until_idle = true;
  in.want_executed = true;
  return in;
}

TEST(TickLoopTest, SilenceUntilIdleEndsAtTheFirstIdleTickAfterTheArmMoved) {
  auto loop = MakeLoop(ClockMode::kStepped);
  ASSERT_TRUE(SubmitAndWait(*loop, Silence(0.2)).status.ok());
  ASSERT_TRUE(SubmitAndWait(*loop, Impose(2, 7)).status.ok());
  const InputResult r = SubmitAndWait(*loop, UntilIdle(3.0));
  ASSERT_TRUE(r.status.ok()) << r.status.ToString();
  EXPECT_EQ(r.result["ended"], "idle");
  const auto first = r.result["first_tick"].get<uint64_t>();
  const auto tick = r.result["tick"].get<uint64_t>();
  const auto executed = r.result["executed"].get<std::vector<int>>();
  // The imposed action (7 ticks, perhaps continued by the agent for a few
  // more), then the first idle tick ends it: moving ticks, one idle tick.
  ASSERT_EQ(executed.size(), tick - first);
  ASSERT_GE(executed.size(), 8u) << r.result.dump();
  ASSERT_LT(executed.size(), 40u) << r.result.dump();
  for (size_t i = 0; i < 7; ++i) EXPECT_EQ(executed[i], 2) << i;
  for (size_t i = 7; i + 1 < executed.size(); ++i) EXPECT_NE(executed[i], 0) << i;
  EXPECT_EQ(executed.back(), 0);
  EXPECT_EQ(r.result["pending_samples"], 0);
  // The reply's actions are the telemetry's, tick for tick.
  for (const auto& rec : loop->ring().Last(100)) {
    if (rec.t.tick >= first && rec.t.tick < tick) {
      EXPECT_EQ(rec.t.executed_action, executed[rec.t.tick - first]);
    }
  }
  // The rest of the 3 s was dropped: nothing is left buffered, and the next
  // input starts right there.
  EXPECT_EQ(StatusOf(*loop)["buffered_samples"], 0);
  const InputResult next = SubmitAndWait(*loop, Silence(0.1));
  EXPECT_EQ(next.result["first_tick"].get<uint64_t>(), tick);
}

TEST(TickLoopTest, SilenceUntilIdleRunsToItsMaximumWhenTheArmNeverMoves) {
  auto loop = MakeLoop(ClockMode::kStepped);
  const InputResult r = SubmitAndWait(*loop, UntilIdle(0.5));
  ASSERT_TRUE(r.status.ok()) << r.status.ToString();
  EXPECT_EQ(r.result["ended"], "max");
  // 5,513 samples: 27 whole hops ticked, 113 left for the next input's first hop.
  EXPECT_EQ(r.result["ticks"], 27);
  EXPECT_EQ(r.result["pending_samples"], 113);
  EXPECT_EQ(r.result["executed"].size(), 27u);
  // A plain silence says nothing of either.
  const InputResult plain = SubmitAndWait(*loop, Silence(0.1));
  EXPECT_FALSE(plain.result.contains("ended"));
  EXPECT_FALSE(plain.result.contains("executed"));
}

TEST(TickLoopTest, IdempotencyKeyIsAppliedOnce) {
  auto loop = MakeLoop(ClockMode::kStepped);
  Input a = Silence(1);
  a.key = "once";
  auto r1 = SubmitAndWait(*loop, std::move(a));
  EXPECT_FALSE(r1.result.contains("duplicate"));
  const auto t1 = StatusOf(*loop)["tick"];
  Input b = Silence(1);
  b.key = "once";
  auto r2 = SubmitAndWait(*loop, std::move(b));
  EXPECT_EQ(r2.result["duplicate"], true);
  EXPECT_EQ(r2.result["applied_tick"], 0);
  EXPECT_EQ(StatusOf(*loop)["tick"], t1);
}

std::string KeyName(int i) {
  std::string k = std::to_string(i);
  k.insert(0, 1, 'k');  // (GCC 12 warns falsely on "k" + std::string)
  return k;
}

TEST(IdempotencyKeysTest, RemembersAtLeastTenThousand) {
  IdempotencyKeys keys;
  for (int i = 0; i < 20000; ++i) keys.Insert(KeyName(i), static_cast<uint64_t>(i));
  for (int i = 10000; i < 20000; ++i) ASSERT_TRUE(keys.Find(KeyName(i))) << i;
  IdempotencyKeys small(3);
  for (int i = 0; i < 5; ++i) small.Insert(KeyName(i), 0);
  EXPECT_FALSE(small.Find("k0"));
  EXPECT_FALSE(small.Find("k1"));
  EXPECT_TRUE(small.Find("k4"));
  EXPECT_EQ(small.size(), 3u);
}

TEST(TickLoopTest, FreezeStopsLearningButNotBehaviour) {
  auto loop = MakeLoop(ClockMode::kStepped);
  Teach(*loop);
  Input f;
  f.kind = Input::Kind::kFreeze;
  f.value = 1;
  auto fr = SubmitAndWait(*loop, std::move(f));
  EXPECT_EQ(fr.result["frozen"], true);
  const auto before = StatusOf(*loop);
  SubmitAndWait(*loop, Tone(440, 0.4));
  const auto after = StatusOf(*loop);
  EXPECT_EQ(after["frozen"], true);
  EXPECT_GT(after["tick"].get<uint64_t>(), before["tick"].get<uint64_t>());
  // The trees did not grow while frozen.
  EXPECT_EQ(after["trees"], before["trees"]);
}

TEST(TickLoopTest, RealtimeTicksWithoutInput) {
  auto loop = MakeLoop(ClockMode::kRealtime);
  // No input at all: the loop feeds silence (the agent is never off).
  while (StatusOf(*loop)["tick"].get<uint64_t>() < 20) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const auto s = StatusOf(*loop);
  EXPECT_EQ(s["clock"], "realtime");
  EXPECT_TRUE(s.contains("realtime"));
  EXPECT_TRUE(loop->Stop().ok());
}

TEST(TickLoopTest, RealtimeMissesAreAttributedToWhatDelayedTheTick) {
  auto loop = MakeLoop(ClockMode::kRealtime);
  while (StatusOf(*loop)["tick"].get<uint64_t>() < 5) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  // A status query that holds the tick thread for 0.3 s (16.5 ticks): the
  // next tick starts late, misses its deadline, and the ticks run back to back
  // to catch up miss theirs too.
  std::promise<void> held;
  loop->Query([&held](const nlohmann::json&) {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    held.set_value();
  });
  held.get_future().wait();
  const uint64_t after = StatusOf(*loop)["tick"].get<uint64_t>();
  while (StatusOf(*loop)["tick"].get<uint64_t>() < after + 5) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  const auto s = StatusOf(*loop);
  const auto& rt = s["realtime"];
  ASSERT_TRUE(rt.contains("miss_causes")) << rt.dump();
  const auto& causes = rt["miss_causes"];
  EXPECT_GE(causes.value("queries", 0), 1) << causes.dump();
  // 0.3 s behind = 16 grid periods: the catch-up ticks that still ended after
  // their successor's start are counted as such. Usually 15; a clean-clone
  // CI run under load once gave 9 (with 1 for queries, 10 misses in all), so
  // the bound asks only for a burst, not its exact length.
  EXPECT_GE(causes.value("catch_up", 0), 5) << causes.dump();
  uint64_t total = 0;
  for (const auto& [cause, n] : causes.items()) total += n.get<uint64_t>();
  EXPECT_EQ(total, s["deadline_misses"].get<uint64_t>());
  bool found = false;
  for (const auto& m : rt["recent_misses"]) {
    if (m["cause"] != "queries") continue;
    found = true;
    EXPECT_GE(m["queries_us"].get<int64_t>(), 300000) << m.dump();
    // The query ran between two ticks, at most one period before the late one's start time.
    EXPECT_GE(m["late_us"].get<int64_t>(), m["queries_us"].get<int64_t>() - 18141) << m.dump();
    EXPECT_GT(m["overrun_us"].get<int64_t>(), 0) << m.dump();
  }
  EXPECT_TRUE(found) << rt["recent_misses"].dump();
  EXPECT_LE(rt["recent_misses"].size(), 64u);
  EXPECT_TRUE(loop->Stop().ok());
}

TEST(TickLoopTest, StopRefusesLaterInputs) {
  auto loop = MakeLoop(ClockMode::kStepped);
  ASSERT_TRUE(loop->Stop().ok());
  auto r = SubmitAndWait(*loop, Silence(1));
  EXPECT_TRUE(r.shutting_down);
  EXPECT_FALSE(r.status.ok());
}

}  // namespace
}  // namespace sail::daemon
