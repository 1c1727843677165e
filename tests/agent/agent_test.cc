// The audio-facing Agent API (engine/agent/agent.h): ticks of raw audio,
// teacher events, telemetry, freeze, determinism, memory directories.
#include "engine/agent/agent.h"

#include <cmath>
#include <filesystem>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/ihdr/full_disk_fs.h"

namespace sail::engine {
namespace {

// A tone burst of `ticks` hops (or silence when freq == 0), seeded noise.
std::vector<std::vector<float>> Hops(double freq, int ticks, uint64_t seed) {
  std::mt19937_64 g(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<std::vector<float>> out;
  for (int t = 0; t < ticks; ++t) {
    std::vector<float> h(kHopSamples);
    for (int i = 0; i < kHopSamples; ++i) {
      const double s = (t * kHopSamples + i) / static_cast<double>(kSampleRate);
      const double v = freq > 0 ? 0.3 * std::sin(2 * M_PI * freq * s) * (1 + 0.3 * std::sin(2 * M_PI * 3 * s)) : 0.0;
      h[static_cast<size_t>(i)] = static_cast<float>(v + 0.001 * n(g));
    }
    out.push_back(std::move(h));
  }
  return out;
}

struct Session {
  std::vector<TickTelemetry> log;
  Status status;
};

// A few pairings of a tone with action 1, then the tone alone.
Session RunSession(Agent& agent, int pairings, uint64_t seed) {
  Session s;
  auto tick = [&](const std::vector<float>& hop, int imposed, int reward) {
    TickInput in;
    in.audio = hop;
    in.imposed_action = imposed;
    in.reward = reward;
    TickTelemetry t;
    Status st = agent.Tick(in, &t);
    if (!st.ok()) s.status = st;
    s.log.push_back(t);
  };
  for (int r = 0; r < pairings; ++r) {
    for (auto& h : Hops(440, 25, seed + 10 * r)) tick(h, 0, 0);
    for (auto& h : Hops(0, 20, seed + 10 * r + 1)) tick(h, 1, 0);
    for (auto& h : Hops(0, 150, seed + 10 * r + 2)) tick(h, 0, 0);
  }
  for (auto& h : Hops(440, 25, seed + 999)) tick(h, 0, 0);
  for (auto& h : Hops(0, 60, seed + 998)) tick(h, 0, 0);
  return s;
}

AgentConfig Config(bool nn) {
  AgentConfig c;
  c.effectors = 3;
  c.ablate.ihdr = nn;
  return c;
}

TEST(AgentTest, LearnsAToneFromAudioAndReportsTelemetry) {
  auto agent = Agent::Open(Config(false));
  ASSERT_TRUE(agent.ok()) << agent.status().ToString();
  const Session s = RunSession(*agent.value(), 3, 1);
  ASSERT_TRUE(s.status.ok()) << s.status.ToString();
  EXPECT_EQ(agent.value()->tick(), s.log.size());
  EXPECT_EQ(s.log.front().tick, 0u);
  EXPECT_EQ(s.log.back().tick, s.log.size() - 1);
  // The last tone (not imposed) elicits action 1.
  int fired = 0;
  for (size_t i = s.log.size() - 85; i < s.log.size(); ++i) fired += s.log[i].executed_action == 1;
  EXPECT_GT(fired, 0);
  // Telemetry: energy of the tone vs silence, the imposed action echoed.
  EXPECT_GT(s.log[10].energy, 0.1f);
  EXPECT_LT(s.log[40].energy, 0.01f);
  EXPECT_EQ(s.log[30].imposed_action, 1);
  EXPECT_EQ(s.log[30].executed_action, 1);
  const auto trees = agent.value()->Trees();
  ASSERT_EQ(trees.size(), 3u);
  EXPECT_EQ(trees[0].name, "l1.r");
  EXPECT_EQ(trees[2].name, "l2.p");
  EXPECT_GT(trees[0].stats.prototypes, 0u);
}

TEST(AgentTest, SameInputsSameStateHash) {
  for (bool nn : {false, true}) {
    auto a = Agent::Open(Config(nn));
    auto b = Agent::Open(Config(nn));
    ASSERT_TRUE(a.ok() && b.ok());
    RunSession(*a.value(), 2, 5);
    RunSession(*b.value(), 2, 5);
    EXPECT_EQ(a.value()->StateHash(), b.value()->StateHash());
    EXPECT_EQ(a.value()->LearnedStateHash(), b.value()->LearnedStateHash());
  }
}

TEST(AgentTest, FrozenAgentActsButDoesNotLearn) {
  auto agent = Agent::Open(Config(true));
  ASSERT_TRUE(agent.ok());
  RunSession(*agent.value(), 3, 1);
  agent.value()->SetFrozen(true);
  const uint64_t learned = agent.value()->LearnedStateHash();
  const uint64_t full = agent.value()->StateHash();
  const Session s = RunSession(*agent.value(), 1, 77);
  int fired = 0;
  for (const auto& t : s.log) {
    EXPECT_TRUE(t.frozen);
    fired += t.executed_action != 0;
  }
  EXPECT_GT(fired, 0);
  EXPECT_EQ(agent.value()->LearnedStateHash(), learned);
  EXPECT_NE(agent.value()->StateHash(), full);
}

TEST(AgentTest, BadInputIsRejectedAndChangesNothing) {
  auto agent = Agent::Open(Config(true));
  ASSERT_TRUE(agent.ok());
  RunSession(*agent.value(), 1, 3);
  const uint64_t h = agent.value()->StateHash();
  std::vector<float> hop(kHopSamples, 0.0f), short_hop(100, 0.0f);
  TickInput in;
  in.audio = short_hop;
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  hop[5] = 1.5f;
  in.audio = hop;
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  hop[5] = std::nanf("");
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  hop[5] = 0;
  in.imposed_action = 9;
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  in.imposed_action = 0;
  in.reward = -2;
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  in.reward = 0;
  std::vector<float> sensors = {0.0f, 1.0f};
  in.effector_sensors = sensors;
  EXPECT_EQ(agent.value()->Tick(in, nullptr).code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(agent.value()->StateHash(), h);
  in.effector_sensors = {};
  EXPECT_TRUE(agent.value()->Tick(in, nullptr).ok());
  EXPECT_NE(agent.value()->StateHash(), h);
  AgentConfig bad = Config(true);
  bad.effectors = 17;
  EXPECT_EQ(Agent::Open(bad).status().code(), StatusCode::kInvalidArgument);
}

TEST(AgentTest, MemoryDirectoryKeepsTheTrees) {
  const std::filesystem::path dir = std::filesystem::path(::testing::TempDir()) / "sail_agent_memory_test";
  std::filesystem::remove_all(dir);
  AgentConfig c = Config(false);
  c.memory_dir = dir.string();
  std::vector<Agent::Tree> before;
  {
    auto agent = Agent::Open(c);
    ASSERT_TRUE(agent.ok()) << agent.status().ToString();
    RunSession(*agent.value(), 2, 9);
    const Status fs = agent.value()->Flush();
    ASSERT_TRUE(fs.ok()) << fs.ToString();
    before = agent.value()->Trees();
  }
  EXPECT_TRUE(std::filesystem::exists(dir / "l1.r"));
  EXPECT_TRUE(std::filesystem::exists(dir / "l1.p"));
  EXPECT_TRUE(std::filesystem::exists(dir / "l2.p"));
  auto again = Agent::Open(c);
  ASSERT_TRUE(again.ok()) << again.status().ToString();
  const auto after = again.value()->Trees();
  ASSERT_EQ(after.size(), before.size());
  for (size_t i = 0; i < after.size(); ++i) EXPECT_EQ(after[i].stats.prototypes, before[i].stats.prototypes);
  // A memory made with another shape (here: K = 4 instead of 3) is refused.
  AgentConfig other = c;
  other.effectors = 4;
  EXPECT_FALSE(Agent::Open(other).ok());
  std::filesystem::remove_all(dir);
}


// A full disk refuses the tick before anything changes (agent.h): the state
// hash and tick() stay, and the same input run again once there is room gives
// the agent that never saw the fault. Real tree files, whose growth fails on
// demand.
TEST(AgentTest, FullDiskRefusesTheTickAndChangesNothing) {
  const std::filesystem::path base = std::filesystem::path(::testing::TempDir()) / "sail_agent_full_disk_test";
  std::filesystem::remove_all(base);
  AgentConfig rc = Config(false);
  rc.memory_dir = (base / "ref").string();
  ihdr::testing::FullDiskFs fs;
  AgentConfig fc = rc;
  fc.memory_dir = (base / "faulty").string();
  fc.fs = &fs;
  auto ref = Agent::Open(rc);
  auto agent = Agent::Open(fc);
  ASSERT_TRUE(ref.ok()) << ref.status().ToString();
  ASSERT_TRUE(agent.ok()) << agent.status().ToString();
  Agent& a = *agent.value();
  int refused = 0;
  auto tick = [&](const std::vector<float>& hop, int imposed, int reward) {
    TickInput in;
    in.audio = hop;
    in.imposed_action = imposed;
    in.reward = reward;
    TickTelemetry want, got;
    ASSERT_TRUE(ref.value()->Tick(in, &want).ok());
    const uint64_t h = a.StateHash(), t = a.tick();
    fs.armed = true;
    Status st = a.Tick(in, &got);
    fs.armed = false;
    if (!st.ok()) {
      ++refused;
      ASSERT_EQ(st.code(), StatusCode::kNoSpace) << st.ToString();
      ASSERT_EQ(a.StateHash(), h) << "a refused tick changed the state at tick " << t;
      ASSERT_EQ(a.tick(), t);
      st = a.Tick(in, &got);
      ASSERT_TRUE(st.ok()) << st.ToString();
    }
    ASSERT_EQ(got.executed_action, want.executed_action) << "tick " << t;
  };
  // (An ASSERT in the lambda ends only the lambda: stop at the first one.)
  for (int r = 0; r < 3 && !HasFatalFailure(); ++r) {
    for (auto& h : Hops(440, 25, 70 + 10 * r)) {
      if (!HasFatalFailure()) tick(h, 0, 0);
    }
    for (auto& h : Hops(0, 20, 71 + 10 * r)) {
      if (!HasFatalFailure()) tick(h, 1, r == 2 ? 1 : 0);
    }
    for (auto& h : Hops(0, 150, 72 + 10 * r)) {
      if (!HasFatalFailure()) tick(h, 0, 0);
    }
  }
  ASSERT_FALSE(HasFatalFailure());
  EXPECT_EQ(a.StateHash(), ref.value()->StateHash());
  EXPECT_EQ(a.tick(), ref.value()->tick());
  // Every growth of the three trees' files was refused once.
  EXPECT_GE(refused, 3);
  agent.value().reset();
  std::filesystem::remove_all(base);
}

}  // namespace
}  // namespace sail::engine
