// Agent::SaveState / LoadState (engine/agent/agent.h): the state that is not
// in the trees' files, saved and loaded so that a restored agent continues
// bit-identically (docs/storage.md §9a).
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engine/agent/agent.h"

namespace sail::engine {
namespace {

namespace fs = std::filesystem;

// One hop of a seeded tone (freq > 0) or of faint noise (freq == 0), with
// noise of standard deviation `noise` in both.
std::vector<float> Hop(double freq, uint64_t t, std::mt19937_64& g, double noise) {
  std::normal_distribution<double> n(0.0, 1.0);
  std::vector<float> h(kHopSamples);
  for (int i = 0; i < kHopSamples; ++i) {
    const double s = static_cast<double>(t * kHopSamples + static_cast<uint64_t>(i)) / kSampleRate;
    const double v = freq > 0 ? 0.3 * std::sin(2 * M_PI * freq * s) : 0.0;
    h[static_cast<size_t>(i)] = static_cast<float>(v + noise * n(g));
  }
  return h;
}

// A scripted teaching session from tick `from` to `to`: tones, imposed
// actions, rewards, and a frozen stretch, all a function of the tick index.
// The noise between the tones lies about 35 c0 units below them at 0.002, and
// about 68 below at 0.0001 (below context.regate_depth's 52).
void RunScript(Agent& a, uint64_t from, uint64_t to, std::vector<TickTelemetry>* log, double noise = 0.002,
               uint64_t press_phase = 90) {
  for (uint64_t t = from; t < to; ++t) {
    std::mt19937_64 g(1000 + t);
    const uint64_t phase = t % 120;
    const double freq = phase < 25 ? ((t / 120) % 2 == 0 ? 440.0 : 900.0) : 0.0;
    TickInput in;
    std::vector<float> hop = Hop(freq, t, g, noise);
    in.audio = hop;
    in.imposed_action = (phase >= 25 && phase < 40 && (t / 120) % 3 != 2) ? static_cast<int>(1 + (t / 120) % 2) : 0;
    in.reward = phase == 50 ? 1 : (phase == press_phase && (t / 120) % 4 == 3 ? -1 : 0);
    if (t % 500 == 300) a.SetFrozen(true);
    if (t % 500 == 420) a.SetFrozen(false);
    TickTelemetry tel;
    const Status st = a.Tick(in, &tel);
    ASSERT_TRUE(st.ok()) << st.ToString();
    if (log != nullptr) log->push_back(tel);
  }
}

AgentConfig Config(const fs::path& dir) {
  AgentConfig c;
  c.effectors = 3;
  c.memory_dir = dir.string();
  return c;
}

fs::path Fresh(const std::string& name) {
  const fs::path d = fs::path(::testing::TempDir()) / name;
  fs::remove_all(d);
  return d;
}

// Saves A (after Flush) and restores the blob into a fresh agent over a copy
// of A's tree files in `twin_dir`, opened with A's parameters; fails the test
// if any step fails, and checks that the restored state hash is A's.
std::unique_ptr<Agent> SaveAndRestoreTwin(Agent& A, const AgentConfig& a_config, const fs::path& twin_dir) {
  EXPECT_TRUE(A.Flush().ok());
  const std::string blob = A.SaveState();
  fs::remove_all(twin_dir);
  fs::copy(a_config.memory_dir, twin_dir, fs::copy_options::recursive);
  AgentConfig cb = Config(twin_dir);
  cb.params = a_config.params;
  auto b = Agent::Open(cb);
  EXPECT_TRUE(b.ok()) << b.status().ToString();
  if (!b.ok()) return nullptr;
  const Status ls = b.value()->LoadState(blob);
  EXPECT_TRUE(ls.ok()) << ls.ToString();
  if (!ls.ok()) return nullptr;
  EXPECT_EQ(b.value()->StateHash(), A.StateHash());
  EXPECT_EQ(b.value()->SaveState(), blob);
  return std::move(b).value();
}

void ExpectSameTelemetry(const std::vector<TickTelemetry>& a, const std::vector<TickTelemetry>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].tick, b[i].tick);
    EXPECT_EQ(a[i].executed_action, b[i].executed_action) << "tick " << a[i].tick;
    EXPECT_EQ(a[i].r_confidence, b[i].r_confidence) << "tick " << a[i].tick;
    EXPECT_EQ(a[i].p_confidence, b[i].p_confidence) << "tick " << a[i].tick;
    EXPECT_EQ(a[i].attention, b[i].attention) << "tick " << a[i].tick;
    EXPECT_EQ(a[i].eligibility_audio, b[i].eligibility_audio) << "tick " << a[i].tick;
  }
}

// Restores a twin of A (SaveAndRestoreTwin), runs the script on both from A's
// tick to `to`, and checks that they end with the same hash and telemetry.
// Returns A's telemetry of that stretch; empty if the restore failed (the
// test has failed then).
std::vector<TickTelemetry> ContinueWithTwin(Agent& A, const AgentConfig& a_config, const fs::path& twin_dir,
                                            uint64_t to, double noise = 0.002, uint64_t press_phase = 90) {
  const std::unique_ptr<Agent> b = SaveAndRestoreTwin(A, a_config, twin_dir);
  if (b == nullptr) return {};
  const uint64_t from = A.tick();
  std::vector<TickTelemetry> la, lb;
  RunScript(A, from, to, &la, noise, press_phase);
  RunScript(*b, from, to, &lb, noise, press_phase);
  EXPECT_EQ(b->StateHash(), A.StateHash());
  ExpectSameTelemetry(la, lb);
  return la;
}

// Run N ticks, save (trees' files + blob), restore into a fresh agent over a
// copy of the files, continue both M ticks: equal hashes and telemetry.
TEST(AgentStateTest, SaveRestoreContinueIsBitIdentical) {
  const fs::path da = Fresh("sail_agent_state_a"), db = Fresh("sail_agent_state_b");
  auto a = Agent::Open(Config(da));
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  Agent& A = *a.value();
  // Save points 0, 401, 838 (frozen: 300..420 mod 500) and 1569.
  for (const uint64_t delta : {0u, 1u, 37u, 331u}) {
    const uint64_t n = A.tick() + delta;
    SCOPED_TRACE("save at tick " + std::to_string(n));
    RunScript(A, A.tick(), n, nullptr);
    ASSERT_EQ(A.tick(), n);
    if (n == 838) {
      ASSERT_TRUE(A.frozen());
    }
    ASSERT_TRUE(A.Flush().ok());
    const std::string blob = A.SaveState();
    std::printf("[ info ] tick %llu: state blob %zu bytes\n", static_cast<unsigned long long>(n), blob.size());
    fs::remove_all(db);
    fs::copy(da, db, fs::copy_options::recursive);

    auto b = Agent::Open(Config(db));
    ASSERT_TRUE(b.ok()) << b.status().ToString();
    Agent& B = *b.value();
    if (n > 40) {
      // The trees alone do not make the state: without the blob it differs.
      EXPECT_NE(B.StateHash(), A.StateHash());
    }
    const Status ls = B.LoadState(blob);
    ASSERT_TRUE(ls.ok()) << ls.ToString();
    EXPECT_EQ(B.StateHash(), A.StateHash());
    EXPECT_EQ(B.LearnedStateHash(), A.LearnedStateHash());
    EXPECT_EQ(B.tick(), A.tick());
    EXPECT_EQ(B.frozen(), A.frozen());
    EXPECT_EQ(B.SaveState(), blob);

    // Continue both; keep A's continuation only for this comparison by running
    // A itself forward (the next save point starts from there).
    const uint64_t m = n + 400;
    std::vector<TickTelemetry> la, lb;
    RunScript(A, n, m, &la);
    RunScript(B, n, m, &lb);
    EXPECT_EQ(B.StateHash(), A.StateHash());
    EXPECT_EQ(B.LearnedStateHash(), A.LearnedStateHash());
    ExpectSameTelemetry(la, lb);
  }
  fs::remove_all(da);
  fs::remove_all(db);
}

// value.confirm_ticks and value.max_run_ticks: an action proposed but not yet
// confirmed, and an action stopped for its length while still proposed, are
// part of the state. Saves are taken at ticks of both kinds, so a restore that
// forgot either would start or resume an action at another tick than the
// uninterrupted agent, and the telemetry would differ.
TEST(AgentStateTest, PendingAndStoppedActionsSurviveSaveAndLoad) {
  const fs::path da = Fresh("sail_agent_state_pa"), db = Fresh("sail_agent_state_pb");
  AgentConfig ca = Config(da);
  ca.params.value.confirm_ticks = 3;
  ca.params.value.max_run_ticks = 6;
  auto a = Agent::Open(ca);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  Agent& A = *a.value();
  int pending_saves = 0, stopped_saves = 0;
  TickTelemetry last;  // the previous tick's telemetry
  std::vector<TickTelemetry> step;
  while ((pending_saves < 2 || stopped_saves < 2) && A.tick() < 20000) {
    step.clear();
    RunScript(A, A.tick(), A.tick() + 1, &step);
    const TickTelemetry t = step.back();
    const bool passed = t.proposed_action != 0 && !t.gated;
    const bool last_passed = last.proposed_action == t.proposed_action && !last.gated;
    // Stopped: the action ran last tick, is still proposed, and is not run.
    const bool stopped = passed && t.executed_action == 0 && last.executed_action == t.proposed_action;
    // Pending: the first tick of a fresh proposal, which a confirm of 3 holds
    // back (a stopped action is released by any tick that does not propose it).
    const bool pending = passed && t.executed_action == 0 && !last_passed && last.executed_action == 0;
    last = t;
    if (A.frozen() || !(stopped ? stopped_saves < 2 : pending && pending_saves < 2)) continue;
    ++(stopped ? stopped_saves : pending_saves);
    SCOPED_TRACE("save at tick " + std::to_string(A.tick()) + (stopped ? " (stopped)" : " (pending)"));
    const std::vector<TickTelemetry> la = ContinueWithTwin(A, ca, db, A.tick() + 200);
    ASSERT_FALSE(la.empty());
    last = la.back();
  }
  std::printf("[ info ] %d saves with a start awaiting confirmation, %d at the tick a run was stopped, last at tick %llu\n",
              pending_saves, stopped_saves, static_cast<unsigned long long>(A.tick()));
  EXPECT_EQ(pending_saves, 2);
  EXPECT_EQ(stopped_saves, 2);
  fs::remove_all(da);
  fs::remove_all(db);
}

// value.min_run_ticks: whether the running action was punished is part of the
// state. With N = 100 the runs the script imposes (phases 25-39) go on
// unproposed after the hold, unless they were punished; here the press comes
// at phase 30 of every fourth cycle, during the hold. Saves are taken between
// the press and the hold's end, so a restore that forgot the press would carry
// the run on at its first unproposed tick, where the uninterrupted agent stops.
TEST(AgentStateTest, PunishedRunSurvivesSaveAndLoad) {
  constexpr uint64_t kPress = 30;
  const fs::path da = Fresh("sail_agent_state_ma"), db = Fresh("sail_agent_state_mb");
  AgentConfig ca = Config(da);
  ca.params.value.min_run_ticks = 100;
  auto a = Agent::Open(ca);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  Agent& A = *a.value();
  int saves = 0, carried = 0, stopped = 0;
  std::vector<TickTelemetry> step;
  while (saves < 2 && A.tick() < 20000) {
    step.clear();
    RunScript(A, A.tick(), A.tick() + 1, &step, 0.002, kPress);
    const TickTelemetry t = step.back();
    carried += t.executed_action != 0 && t.proposed_action == 0 ? 1 : 0;
    const uint64_t next = A.tick(), cycle = next / 120;
    const bool held = next % 120 > kPress && next % 120 < 40 && cycle % 3 != 2;
    if (A.frozen() || !held || cycle % 4 != 3 || t.executed_action == 0) continue;
    ++saves;
    SCOPED_TRACE("save at tick " + std::to_string(next));
    const std::vector<TickTelemetry> la = ContinueWithTwin(A, ca, db, next + 200, 0.002, kPress);
    ASSERT_FALSE(la.empty());
    // The punished run ends on its first tick without a proposal (without
    // the press it would be carried on there).
    const int run = t.executed_action;
    for (size_t q = 1; q < la.size() && la[q - 1].executed_action == run; ++q) {
      if (la[q].proposed_action != 0) continue;
      stopped += la[q].executed_action == 0 ? 1 : 0;
      break;
    }
  }
  std::printf("[ info ] %d saves during a punished hold (%d of them stopped where unproposed), %d ticks carried on "
              "unproposed, last at tick %llu\n",
              saves, stopped, carried, static_cast<unsigned long long>(A.tick()));
  EXPECT_EQ(saves, 2);
  EXPECT_GE(stopped, 1);
  EXPECT_GT(carried, 0);
  fs::remove_all(da);
  fs::remove_all(db);
}

// value.evidence_decay: the per-action sums are part of the state. With θ out
// of any tick's reach every own action comes from them. Saves are taken after
// three ticks that added to a sum without starting an action (from rest, the
// winner proposing an action), so the sums are not zero; a restore that
// forgot them would start actions later, and its hash would differ at once.
TEST(AgentStateTest, EvidenceSumsSurviveSaveAndLoad) {
  const fs::path da = Fresh("sail_agent_state_ea"), db = Fresh("sail_agent_state_eb");
  AgentConfig ca = Config(da);
  ca.params.value.theta = 1e6;
  ca.params.value.evidence_decay = 0.9;
  ca.params.value.evidence_theta = 0.35;
  auto a = Agent::Open(ca);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  Agent& A = *a.value();
  int saves = 0, own = 0, last = 0;
  uint64_t next_save = 1200;
  std::vector<TickTelemetry> step;
  while (saves < 3 && A.tick() < 20000) {
    step.clear();
    RunScript(A, A.tick(), A.tick() + 1, &step);
    const TickTelemetry t = step.back();
    const bool summed = last == 0 && t.executed_action == 0 && t.candidate_action != 0;
    last = t.executed_action;
    if (A.tick() < next_save || !summed || A.frozen()) continue;
    ++saves;
    next_save = A.tick() + 240;
    SCOPED_TRACE("save at tick " + std::to_string(A.tick()));
    const std::vector<TickTelemetry> la = ContinueWithTwin(A, ca, db, A.tick() + 120);
    ASSERT_FALSE(la.empty());
    for (size_t q = 1; q < la.size(); ++q) {
      const uint64_t ph = la[q].tick % 120;
      const bool imposed = ph >= 25 && ph < 40 && (la[q].tick / 120) % 3 != 2;
      own += !imposed && la[q].executed_action != 0 && la[q - 1].executed_action == 0 ? 1 : 0;
    }
    last = la.back().executed_action;
  }
  std::printf("[ info ] %d saves after a tick that added to a sum, %d own starts after them (θ = 1e6: by evidence)\n",
              saves, own);
  EXPECT_EQ(saves, 3);
  EXPECT_GT(own, 0);
  fs::remove_all(da);
  fs::remove_all(db);
}

// context.regate_depth: the window's frames as heard (their features, raw c0
// and level) are part of the state. Saves are taken a few ticks after tone
// onsets (phase 0 of every 120 ticks in RunScript), when the faint noise
// before the tone is in the window and re-gated, one of them frozen; a
// restore that forgot the frames would show the core another window.
TEST(AgentStateTest, RegatedWindowSurvivesSaveAndLoad) {
  const fs::path da = Fresh("sail_agent_state_ra"), db = Fresh("sail_agent_state_rb");
  AgentConfig ca = Config(da);
  ca.params.context.regate_depth = 52;
  auto a = Agent::Open(ca);
  ASSERT_TRUE(a.ok()) << a.status().ToString();
  Agent& A = *a.value();
  constexpr double kFaint = 0.0001;  // ~68 c0 units below the tones: re-gated
  std::vector<TickTelemetry> with;  // A's whole run, for the comparison below
  // 243 = 2·120 + 3, 497 = 4·120 + 17, 843 = 7·120 + 3 (frozen: 300..420
  // mod 500), 1083 = 9·120 + 3; each continuation (150 ticks) ends before
  // the next save point.
  for (const uint64_t n : {243u, 497u, 843u, 1083u}) {
    SCOPED_TRACE("save at tick " + std::to_string(n));
    RunScript(A, A.tick(), n, &with, kFaint);
    ASSERT_EQ(A.tick(), n);
    if (n == 843) {
      ASSERT_TRUE(A.frozen());
    }
    const std::vector<TickTelemetry> la = ContinueWithTwin(A, ca, db, n + 150, kFaint);
    ASSERT_FALSE(la.empty());
    with.insert(with.end(), la.begin(), la.end());
  }
  // The rule acted: without it the same script is recalled differently.
  const fs::path dc = Fresh("sail_agent_state_rc");
  auto c = Agent::Open(Config(dc));
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  std::vector<TickTelemetry> without;
  RunScript(*c.value(), 0, A.tick(), &without, kFaint);
  ASSERT_EQ(without.size(), with.size());
  int differ = 0;
  for (size_t i = 0; i < with.size(); ++i) {
    if (with[i].r_confidence != without[i].r_confidence || with[i].l1_prototype != without[i].l1_prototype) ++differ;
  }
  std::printf("[ info ] %d of %zu ticks recalled differently without re-gating\n", differ, with.size());
  EXPECT_GT(differ, 0);
  fs::remove_all(da);
  fs::remove_all(db);
  fs::remove_all(dc);
}

// The agent's frames as heard stay in step with the core's window: with a
// depth no sound reaches (200: nothing is ever re-gated), the window the
// agent gives the core every tick is the one the core would have built
// itself, so behaviour is that of the agent without the option, tick for
// tick. A ring pushed twice, missed on the first tick or kept newest first
// would change it.
TEST(AgentStateTest, RegateThatNeverFiresChangesNoBehaviour) {
  const fs::path da = Fresh("sail_agent_state_na"), db = Fresh("sail_agent_state_nb");
  AgentConfig ca = Config(da);
  ca.params.context.regate_depth = kMaxRegateDepth;
  auto a = Agent::Open(ca);
  auto b = Agent::Open(Config(db));
  ASSERT_TRUE(a.ok() && b.ok());
  std::vector<TickTelemetry> la, lb;
  RunScript(*a.value(), 0, 1200, &la);
  RunScript(*b.value(), 0, 1200, &lb);
  ExpectSameTelemetry(la, lb);
  for (size_t i = 0; i < la.size(); ++i) {
    ASSERT_EQ(la[i].l1_prototype, lb[i].l1_prototype) << "tick " << i;
    ASSERT_EQ(la[i].proposed_action, lb[i].proposed_action) << "tick " << i;
  }
  fs::remove_all(da);
  fs::remove_all(db);
}

// A blob loaded over other trees is refused, and nothing changes.
TEST(AgentStateTest, OtherTreesAreRefusedAndNothingChanges) {
  AgentConfig c;
  c.effectors = 3;
  auto a = Agent::Open(c);
  auto b = Agent::Open(c);
  ASSERT_TRUE(a.ok() && b.ok());
  RunScript(*a.value(), 0, 300, nullptr);
  RunScript(*b.value(), 0, 10, nullptr);
  const uint64_t before = b.value()->StateHash();
  const std::string before_blob = b.value()->SaveState();
  const Status st = b.value()->LoadState(a.value()->SaveState());
  EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition) << st.ToString();
  EXPECT_EQ(b.value()->StateHash(), before);
  EXPECT_EQ(b.value()->SaveState(), before_blob);
}

// While frozen the trees do not change, so a blob saved at the start of a
// frozen stretch rewinds the agent exactly (the same agent, same trees).
TEST(AgentStateTest, RewindWhileFrozen) {
  AgentConfig c;
  c.effectors = 3;
  auto a = Agent::Open(c);
  ASSERT_TRUE(a.ok());
  Agent& A = *a.value();
  RunScript(A, 0, 240, nullptr);
  A.SetFrozen(true);
  const std::string blob = A.SaveState();
  const uint64_t h = A.StateHash();
  std::vector<TickTelemetry> first, second;
  for (uint64_t t = 240; t < 300; ++t) {
    std::mt19937_64 g(t);
    std::vector<float> hop = Hop(440, t, g, 0.002);
    TickInput in;
    in.audio = hop;
    TickTelemetry tel;
    ASSERT_TRUE(A.Tick(in, &tel).ok());
    first.push_back(tel);
  }
  ASSERT_NE(A.StateHash(), h);
  ASSERT_TRUE(A.LoadState(blob).ok());
  EXPECT_EQ(A.StateHash(), h);
  EXPECT_EQ(A.tick(), 240u);
  for (uint64_t t = 240; t < 300; ++t) {
    std::mt19937_64 g(t);
    std::vector<float> hop = Hop(440, t, g, 0.002);
    TickInput in;
    in.audio = hop;
    TickTelemetry tel;
    ASSERT_TRUE(A.Tick(in, &tel).ok());
    second.push_back(tel);
  }
  ExpectSameTelemetry(first, second);
}

// Every flipped byte and every truncation is refused with the state unchanged;
// a blob of another agent shape is kInvalidArgument.
TEST(AgentStateTest, DamagedOrForeignBlobsAreRefused) {
  AgentConfig c;
  c.effectors = 3;
  auto a = Agent::Open(c);
  ASSERT_TRUE(a.ok());
  Agent& A = *a.value();
  RunScript(A, 0, 200, nullptr);
  const std::string blob = A.SaveState();
  const uint64_t h = A.StateHash();
  ASSERT_TRUE(A.LoadState(blob).ok());
  for (size_t i = 0; i < blob.size(); ++i) {
    std::string bad = blob;
    bad[i] = static_cast<char>(bad[i] ^ 0x10);
    const Status st = A.LoadState(bad);
    ASSERT_FALSE(st.ok()) << "flip at byte " << i;
    ASSERT_EQ(A.StateHash(), h);
  }
  for (size_t len = 0; len < blob.size(); len += 7) {
    const Status st = A.LoadState(std::string_view(blob).substr(0, len));
    ASSERT_EQ(st.code(), StatusCode::kCorruption) << "length " << len;
    ASSERT_EQ(A.StateHash(), h);
  }
  AgentConfig k4;
  k4.effectors = 4;
  auto other = Agent::Open(k4);
  ASSERT_TRUE(other.ok());
  EXPECT_EQ(other.value()->LoadState(blob).code(), StatusCode::kInvalidArgument);
  AgentConfig abl = c;
  abl.ablate.attention = true;
  auto third = Agent::Open(abl);
  ASSERT_TRUE(third.ok());
  EXPECT_EQ(third.value()->LoadState(blob).code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace sail::engine
