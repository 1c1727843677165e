// The agent core: attention (item 2, Fig. 18), determinism, freeze, input
// validation, on synthetic sensory streams.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "audio/context.h"
#include "bench/agent/timed_regressor.h"
#include "engine/agent/attention.h"
#include "engine/agent/regate.h"
#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/open_regressor.h"
#include "tests/agent/harness.h"

namespace sail::engine::testing {
namespace {

// Item 2: once an (imposed) action starts, attention moves to the action
// channel; when it ends and the next utterance comes, back to audition; and
// the trees see the losing channel as zeros.
TEST(AttentionTest, FollowsActionOnsetAndNextUtterance) {
  Options o;
  o.ablate.ihdr = true;
  Harness h(o);
  ASSERT_TRUE(h.ok());
  const Pattern A = Pattern::Make(1), B = Pattern::Make(2);
  h.Silence(40);
  const size_t pa = h.now();
  h.Play(A);
  const size_t act = h.now();
  h.Impose(1);
  const size_t end = h.now();
  h.Silence(5);
  const size_t pb = h.now();
  h.Play(B);
  const auto& log = h.log();
  // During the utterance: audition.
  for (size_t i = pa; i < act; ++i) EXPECT_EQ(log[i].attention, 0) << "tick " << i;
  // The action is sensed one tick after it is executed; attention follows at once.
  int first_action_attention = -1;
  for (size_t i = act; i < end; ++i) {
    if (log[i].attention == 1) {
      first_action_attention = static_cast<int>(i - act);
      break;
    }
  }
  std::printf("attention -> action %d tick(s) after the action started\n", first_action_attention);
  ASSERT_GE(first_action_attention, 0);
  EXPECT_LE(first_action_attention, 1);
  for (size_t i = act + 1; i < end; ++i) EXPECT_EQ(log[i].attention, 1) << "tick " << i;
  // After the action: the next utterance takes attention back within a tick.
  int back = -1;
  for (size_t i = pb; i < h.now(); ++i) {
    if (log[i].attention == 0) {
      back = static_cast<int>(i - pb);
      break;
    }
  }
  std::printf("attention -> audition %d tick(s) after the next utterance began\n", back);
  ASSERT_GE(back, 0);
  EXPECT_LE(back, 1);
  // In long silence after an action, audition eventually wins back too.
  Harness h2(o);
  h2.Silence(40);
  h2.Play(A);
  h2.Impose(1);
  const size_t s2 = h2.now();
  h2.Silence(kGapTicks);
  int quiet_back = -1;
  for (size_t i = s2; i < h2.now(); ++i) {
    if (h2.log()[i].attention == 0) {
      quiet_back = static_cast<int>(i - s2);
      break;
    }
  }
  std::printf("in silence, attention -> audition %d ticks after the action ended\n", quiet_back);
  EXPECT_GE(quiet_back, 0);
}

TEST(AttentionTest, TreesSeeTheLosingChannelZeroed) {
  Options o;
  o.ablate.ihdr = true;
  Harness h(o);
  ASSERT_TRUE(h.ok());
  h.Silence(40);
  h.Play(Pattern::Make(1));
  const audio::ContextLayout layout = h.core().layout();
  // While the arm moves, action sensation is attended: audition is zeroed.
  h.Impose(1, 10);
  ASSERT_EQ(h.log().back().attention, 1);
  auto ctx = h.core().last_context();
  EXPECT_EQ(audio::ChannelNorm(layout, ctx, audio::Channel::kAudition), 0.0);
  EXPECT_GT(audio::ChannelNorm(layout, ctx, audio::Channel::kAction), 0.0);
  // The attention choice is sensed in the next frame (the attention component).
  EXPECT_EQ(ctx[static_cast<size_t>((audio::ContextLayout::kFrames - 1) * layout.frame_dim() +
                                    layout.attention_offset())],
            static_cast<float>(DefaultAgentParams().context.attention_gain));
  // The next utterance: audition attended, the (still sensed) action zeroed.
  h.Silence(5);
  h.Play(Pattern::Make(2));
  ASSERT_EQ(h.log().back().attention, 0);
  ctx = h.core().last_context();
  EXPECT_EQ(audio::ChannelNorm(layout, ctx, audio::Channel::kAction), 0.0);
  EXPECT_GT(audio::ChannelNorm(layout, ctx, audio::Channel::kAudition), 0.0);
}

// attention.salience_floor (session 10): a tick on which neither channel's
// eligibility reaches the floor zeroes neither channel, so in the silence
// after an action the context still shows it; on a salient tick the loser is
// zeroed as before. With the floor at 0 the action is hidden once audition
// wins back in that silence.
TEST(AttentionTest, BelowTheSalienceFloorNeitherChannelIsZeroed) {
  const double kFloor = 0.5;
  for (double floor : {0.0, kFloor}) {
    Options o;
    o.ablate.ihdr = true;
    o.params.attention.salience_floor = floor;
    Harness h(o);
    ASSERT_TRUE(h.ok());
    const audio::ContextLayout layout = h.core().layout();
    h.Silence(40);
    h.Play(Pattern::Make(1));
    h.Impose(1);
    // The agent may go on with the action by itself for a while.
    for (int t = 0; t < kGapTicks && h.log().back().executed_action != 0; ++t) h.Silence(1);
    ASSERT_EQ(h.log().back().executed_action, 0);
    size_t last_action = h.now();
    while (last_action > 0 && h.log()[last_action - 1].executed_action == 0) --last_action;
    // A short sound after the action: audition wins, and it stays fresher
    // than the action in the silence that follows.
    h.Play(Pattern::Make(2));
    int quiet = 0, in_window = 0, hidden = 0;
    for (int t = 0; t < audio::ContextLayout::kFrames; ++t) {
      h.Silence(1);
      const CoreTelemetry& e = h.log().back();
      ASSERT_EQ(e.executed_action, 0) << "tick " << t;
      const auto ctx = h.core().last_context();
      const double action = audio::ChannelNorm(layout, ctx, audio::Channel::kAction);
      const bool salient = floor == 0 || e.eligibility_audio >= floor || e.eligibility_action >= floor;
      // A frame senses the action of the tick before; the window holds 30 frames.
      const bool visible = h.now() - last_action < static_cast<size_t>(audio::ContextLayout::kFrames) - 1;
      if (!salient) {
        ++quiet;
        if (visible) {
          EXPECT_GT(action, 0.0) << "a quiet tick hides the action that ended (tick " << t << ")";
        }
      } else if (e.attention == 0) {
        EXPECT_EQ(action, 0.0) << "a salient tick keeps the loser (tick " << t << ")";
      } else {
        EXPECT_EQ(audio::ChannelNorm(layout, ctx, audio::Channel::kAudition), 0.0) << "tick " << t;
      }
      if (visible) {
        ++in_window;
        if (action == 0.0) ++hidden;
      }
    }
    std::printf("salience floor %.1f: %d quiet ticks; the action hidden on %d of the %d ticks it was in the window\n",
                floor, quiet, hidden, in_window);
    ASSERT_GT(in_window, 0);
    if (floor == 0) {
      EXPECT_EQ(quiet, 0);
      EXPECT_EQ(hidden, in_window);  // audition wins in the silence and zeroes the action
    } else {
      EXPECT_GT(quiet, 0);
      EXPECT_EQ(hidden, 0);
    }
  }
}

// context.action_history = 1: when action 2 directly follows action 1, the
// context shows only action 2's run (action 1's frames lose their action
// channel); a window holding a single run is exactly the unmasked one.
std::vector<float> ContextAfter(int action_history, bool second_action) {
  Options o;
  o.ablate.ihdr = true;
  o.params.context.action_history = action_history;
  o.params.context.attention_in_action = 1;
  Harness h(o);
  h.Silence(40);
  h.Play(Pattern::Make(1));
  h.Impose(1, 12);
  if (second_action) h.Impose(2, 6);
  const auto ctx = h.core().last_context();
  return {ctx.begin(), ctx.end()};
}

TEST(ContextTest, ActionHistoryShowsOnlyTheRecentRun) {
  // The exploration override would set the knob under test in both arms.
  if (const char* k = std::getenv("SAIL_AGENT_PARAMS"); k != nullptr && std::string(k).find("action_history") != std::string::npos) {
    GTEST_SKIP() << "SAIL_AGENT_PARAMS sets context.action_history";
  }
  const audio::ContextLayout layout{3};
  const int fd = layout.frame_dim();
  auto effector = [&](const std::vector<float>& ctx, int frame, int action) {
    return ctx[static_cast<size_t>(frame * fd + layout.effector_offset() + action - 1)];
  };
  const int newest = audio::ContextLayout::kFrames - 1;
  // Unmasked: action 1's frames are still in the window behind action 2's.
  const std::vector<float> full = ContextAfter(0, true);
  int ones = 0;
  for (int f = 0; f <= newest; ++f) ones += effector(full, f, 1) > 0 ? 1 : 0;
  EXPECT_GT(ones, 0);
  // Masked: no frame shows action 1, and nothing older than action 2's run
  // keeps an action component or an attention bit.
  const std::vector<float> masked = ContextAfter(1, true);
  int first_two = newest;
  while (first_two > 0 && effector(masked, first_two - 1, 2) > 0) --first_two;
  EXPECT_GT(effector(masked, newest, 2), 0.0f);
  EXPECT_LT(first_two, newest);
  for (int f = 0; f <= newest; ++f) {
    EXPECT_EQ(effector(masked, f, 1), 0.0f) << "frame " << f;
    if (f < first_two) {
      EXPECT_EQ(masked[static_cast<size_t>(f * fd + layout.attention_offset())], 0.0f) << "frame " << f;
    }
  }
  // Action 2's own frames are untouched.
  for (int f = first_two; f <= newest; ++f) EXPECT_EQ(effector(masked, f, 2), effector(full, f, 2));
  // One run only: the knob changes nothing.
  EXPECT_EQ(ContextAfter(1, false), ContextAfter(0, false));
  // But it is part of the learned state's hash.
  uint64_t hashes[2] = {0, 0};
  for (int v = 0; v < 2; ++v) {
    Options o;
    o.ablate.ihdr = true;
    o.params.context.action_history = v;
    Harness h(o);
    h.Silence(5);
    hashes[v] = h.core().LearnedHash();
  }
  EXPECT_NE(hashes[0], hashes[1]);
}

TEST(AttentionTest, AblationPassesBothChannels) {
  Options o;
  o.ablate.ihdr = true;
  o.ablate.attention = true;
  Harness h(o);
  h.Silence(40);
  h.Play(Pattern::Make(1));
  h.Impose(1, 10);
  const audio::ContextLayout layout = h.core().layout();
  EXPECT_GT(audio::ChannelNorm(layout, h.core().last_context(), audio::Channel::kAudition), 0.0);
  EXPECT_GT(audio::ChannelNorm(layout, h.core().last_context(), audio::Channel::kAction), 0.0);
  EXPECT_EQ(h.log().back().attention, 0);
}

// A short mixed session: skills, transfer practice, punishment.
uint64_t RunSession(Harness& h) {
  const Pattern A = Pattern::Make(1), B = Pattern::Make(2), C = Pattern::Make(7);
  h.Silence(20);
  for (int r = 0; r < 2; ++r) {
    h.Play(A);
    h.Impose(1);
    h.Silence(60);
    h.Play(B);
    h.Impose(2);
    h.Silence(60);
  }
  h.Play(C);
  h.Play(A);
  h.Silence(30);
  h.Reward(-1);
  h.Silence(30);
  return h.core().LearnedHash();
}

TEST(CoreTest, DeterministicStateHash) {
  for (bool nn : {false, true}) {
    Options o;
    o.ablate.ihdr = nn;
    Harness h1(o), h2(o);
    const uint64_t a = RunSession(h1), b = RunSession(h2);
    EXPECT_EQ(a, b);
    Hasher x, y;
    h1.core().HashState(x);
    h2.core().HashState(y);
    EXPECT_EQ(x.Digest(), y.Digest());
    // A different seed gives a different memory (the hash is not constant).
    Options o3 = o;
    o3.seed = 2;
    Harness h3(o3);
    EXPECT_NE(RunSession(h3), a);
  }
}

TEST(CoreTest, FreezeKeepsBehaviourAndLearnedState) {
  Options o;
  o.ablate.ihdr = true;
  Harness h(o);
  RunSession(h);
  h.core().SetFrozen(true);
  const uint64_t learned = h.core().LearnedHash();
  Hasher before;
  h.core().HashState(before);
  const size_t s = h.now();
  h.Play(Pattern::Make(1));
  h.Silence(40);
  h.Reward(-1);
  h.Impose(2, 5);
  // Behaviour went on: the skill fired while frozen.
  EXPECT_GT(h.Count(s, h.now(), 1), 0);
  EXPECT_EQ(h.core().LearnedHash(), learned);
  Hasher after;
  h.core().HashState(after);
  EXPECT_NE(after.Digest(), before.Digest());  // tick, attention, context window moved on
  h.core().SetFrozen(false);
  h.Silence(3);
  EXPECT_NE(h.core().LearnedHash(), learned);
}

TEST(CoreTest, RejectsMalformedInputWithoutChangingState) {
  Options o;
  o.ablate.ihdr = true;
  Harness h(o);
  h.Silence(10);
  Hasher before;
  h.core().HashState(before);
  std::array<float, 13> audio{};
  std::array<float, 12> short_audio{};
  std::array<float, 2> bad_k{};
  std::array<float, 3> out_of_range{0.0f, 2.0f, 0.0f};
  CoreTelemetry t;
  CoreInput in;
  in.audio = short_audio;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.audio = audio;
  in.effectors = bad_k;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.effectors = out_of_range;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.effectors = {};
  in.imposed_action = 4;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.imposed_action = 0;
  in.reward = 2;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.reward = 0;
  std::vector<float> window(static_cast<size_t>(audio::ContextLayout::kFrames * 13) - 1, 0.0f);
  in.audio_window = window;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  window.push_back(std::numeric_limits<float>::infinity());
  in.audio_window = window;
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  in.audio_window = {};
  audio[3] = std::numeric_limits<float>::quiet_NaN();
  EXPECT_EQ(h.core().Tick(in, &t).code(), StatusCode::kInvalidArgument);
  Hasher after;
  h.core().HashState(after);
  EXPECT_EQ(before.Digest(), after.Digest());
}

// CoreInput::audio_window (the agent's context.regate_depth): it replaces the
// 13 audio features of every frame of the window the trees see, and nothing
// else; attention still hears CoreInput::audio.
TEST(CoreTest, AudioWindowReplacesTheWindowsAudioOnly) {
  Options o;
  o.ablate.ihdr = true;
  Harness a(o), b(o);
  ASSERT_TRUE(a.ok() && b.ok());
  for (Harness* h : {&a, &b}) {
    h->Silence(40);
    h->Play(Pattern::Make(1));
  }
  constexpr int kF = audio::ContextLayout::kFrames;
  std::array<float, 13> frame{};
  for (int i = 0; i < 13; ++i) frame[static_cast<size_t>(i)] = 0.5f + 0.01f * static_cast<float>(i);
  std::vector<float> window(static_cast<size_t>(kF * 13));
  for (size_t i = 0; i < window.size(); ++i) window[i] = 0.001f * static_cast<float>(i % 97);
  CoreTelemetry ta, tb;
  CoreInput in;
  in.audio = frame;
  ASSERT_TRUE(a.core().Tick(in, &ta).ok());
  in.audio_window = window;
  ASSERT_TRUE(b.core().Tick(in, &tb).ok());
  ASSERT_EQ(ta.attention, 0);
  ASSERT_EQ(tb.attention, 0);
  EXPECT_EQ(ta.eligibility_audio, tb.eligibility_audio);
  const audio::ContextLayout layout = a.core().layout();
  const auto ca = a.core().last_context(), cb = b.core().last_context();
  int audio_components = 0;
  for (int i = 0; i < layout.dim(); ++i) {
    const auto u = static_cast<size_t>(i);
    if (layout.IsAudioComponent(i)) {
      const auto f = static_cast<size_t>(i / layout.frame_dim()), c = static_cast<size_t>(i % layout.frame_dim());
      EXPECT_EQ(cb[u], window[f * 13 + c]) << "component " << i;
      ++audio_components;
    } else {
      EXPECT_EQ(cb[u], ca[u]) << "component " << i;
    }
  }
  EXPECT_EQ(audio_components, kF * 13);
}

// RenderRegated (context.regate_depth): low noise heard before a word becomes
// silence once the word's level is depth above it, and stays silent while it
// is in the window, though the level falls again; the newest frame, a tick
// without a frame of its own (c0 = +inf), a frame within depth and a frame
// heard after the peak stay as heard.
TEST(RegateTest, NoiseBeforeAWordIsSilencedOnceTheWordIsLoudEnough) {
  constexpr size_t kF = audio::ContextLayout::kFrames;
  std::vector<HeardFrame> heard(kF);
  for (size_t f = 0; f < kF; ++f) {
    HeardFrame& h = heard[f];
    const bool noise = f < 12;
    h.c0 = f == 0 ? std::numeric_limits<double>::infinity() : noise ? -78.0 : -22.0;
    h.level = noise ? -78.0 : -22.0;
    for (size_t i = 0; i < h.scaled.size(); ++i) h.scaled[i] = 1.0f + static_cast<float>(f) + 0.1f * static_cast<float>(i);
  }
  heard.back().c0 = -100.0;  // the newest is never re-gated
  std::vector<float> out(kF * 13);
  auto shown = [&](size_t f) { return out[f * 13 + 5] == heard[f].scaled[5]; };
  auto silent = [&](size_t f) {
    for (size_t i = 0; i < 13; ++i) {
      if (out[f * 13 + i] != 0.0f) return false;
    }
    return true;
  };
  // Deeper than the noise lies below the word: shown as heard.
  std::vector<HeardFrame> deep = heard;
  RenderRegated(deep, -22.0, 60.0, out);
  for (size_t f = 0; f < kF; ++f) EXPECT_TRUE(shown(f)) << "frame " << f;
  // A level still below -78 + 52 = -26 silences nothing, but is remembered.
  RenderRegated(heard, -30.0, 52.0, out);
  for (size_t f = 0; f < kF; ++f) EXPECT_TRUE(shown(f)) << "frame " << f;
  EXPECT_EQ(heard[3].level, -30.0);
  EXPECT_EQ(heard[20].level, -22.0);  // never lowered
  RenderRegated(heard, -22.0, 52.0, out);
  EXPECT_TRUE(shown(0));
  for (size_t f = 1; f < 12; ++f) EXPECT_TRUE(silent(f)) << "frame " << f;
  for (size_t f = 12; f < kF; ++f) EXPECT_TRUE(shown(f)) << "frame " << f;
  // The level falls again (the word's quieter part): the noise stays silent,
  // and the word's own frames, judged against their own level, stay shown.
  RenderRegated(heard, -60.0, 52.0, out);
  for (size_t f = 1; f < 12; ++f) EXPECT_TRUE(silent(f)) << "frame " << f;
  for (size_t f = 12; f < kF; ++f) EXPECT_TRUE(shown(f)) << "frame " << f;
  EXPECT_EQ(heard[5].level, -22.0);
}

TEST(CoreTest, RejectsBadConfiguration) {
  CoreConfig c;
  c.effectors = 0;
  EXPECT_EQ(TwoLevelCore::Create(c, MakeTreeFactory("")).status().code(), StatusCode::kInvalidArgument);
  c.effectors = 3;
  c.params.primed.sensation_blocks = 7;
  EXPECT_EQ(TwoLevelCore::Create(c, MakeTreeFactory("")).status().code(), StatusCode::kInvalidArgument);
  c.params = DefaultAgentParams();
  c.params.puq1.gamma = 1.5;
  EXPECT_EQ(TwoLevelCore::Create(c, MakeTreeFactory("")).status().code(), StatusCode::kInvalidArgument);
}

TEST(CoreTest, AblationsShapeTheTrees) {
  CoreConfig c;
  c.effectors = 3;
  auto full = TwoLevelCore::Create(c, MakeTreeFactory(""));
  ASSERT_TRUE(full.ok());
  EXPECT_EQ(full.value()->Trees().size(), 3u);
  EXPECT_EQ(full.value()->Trees()[0].second->kind(), "ihdr");
  c.ablate.ptree = true;
  c.ablate.level2 = true;
  c.ablate.ihdr = true;
  auto small = TwoLevelCore::Create(c, MakeTreeFactory(""));
  ASSERT_TRUE(small.ok());
  ASSERT_EQ(small.value()->Trees().size(), 1u);
  EXPECT_EQ(small.value()->Trees()[0].first, "l1.r");
  EXPECT_EQ(small.value()->Trees()[0].second->kind(), "nn");
}

// The IHDR tree under each of the core's trees (through a wrapper, if any),
// with its name; a test failure for each tree that is not IHDR.
std::vector<std::pair<std::string, ihdr::IhdrRegressor*>> IhdrTrees(TwoLevelCore& core) {
  std::vector<std::pair<std::string, ihdr::IhdrRegressor*>> out;
  for (auto& [name, tree] : core.Trees()) {
    auto* t = dynamic_cast<ihdr::IhdrRegressor*>(tree->underlying());
    EXPECT_NE(t, nullptr) << name;
    if (t != nullptr) out.emplace_back(name, t);
  }
  return out;
}

// trees.backtrack is not stored in the trees: the core must set it on every
// IHDR tree it opens, 0 (the agent's default) included, whatever IHDR's own
// default is.
TEST(CoreTest, EveryTreeTakesTheAgentsBacktrack) {
  for (int leaves : {0, 7}) {
    Options o;
    o.params.trees.backtrack = leaves;
    Harness h(o);
    const auto trees = IhdrTrees(h.core());
    EXPECT_EQ(trees.size(), 3u);
    for (const auto& [name, t] : trees) EXPECT_EQ(t->backtrack(), static_cast<uint32_t>(leaves)) << name;
  }
}

// The primary region is not stored in the trees either: the core sets
// session 4's (1 level, 192 rows, margin 0.1) on every IHDR tree it opens,
// which is not IHDR's own default since session 21 (384 rows), so the
// agent's answers stay what its figures were measured with.
TEST(CoreTest, EveryTreeKeepsSessionFoursRegion) {
  Harness h(Options{});
  const auto trees = IhdrTrees(h.core());
  EXPECT_EQ(trees.size(), 3u);
  for (const auto& [name, t] : trees) {
    EXPECT_EQ(t->region_levels(), 1u) << name;
    EXPECT_EQ(t->region_budget(), 192u) << name;
    EXPECT_EQ(t->region_margin(), 0.1) << name;
  }
  // IHDR's own default differs, or the check above could not fail.
  RegressorOptions o;
  o.shape = {8, 2, 0};
  auto fresh = OpenRegressor(o);
  ASSERT_TRUE(fresh.ok());
  auto* f = dynamic_cast<ihdr::IhdrRegressor*>(fresh.value().get());
  ASSERT_NE(f, nullptr);
  EXPECT_NE(f->region_budget(), 192u);
}

// A factory that wraps its trees (the agent benchmarks' timing wrapper) must
// not keep the agent's retrieval settings from them: until session 21 the
// core's cast missed the wrapped tree, which then answered with IHDR's own
// defaults (backtracking, the temporal candidates, the 384-row region).
TEST(CoreTest, WrappedTreesTakeTheAgentsRetrievalSettings) {
  CoreConfig c;
  c.effectors = 3;
  c.params.trees.backtrack = 3;
  RegressorTimes times;
  const RegressorFactory plain = MakeTreeFactory("");
  const RegressorFactory wrapped = [&](const TreeSpec& spec) -> StatusOr<std::unique_ptr<Regressor>> {
    auto r = plain(spec);
    if (!r.ok()) return r.status();
    return std::unique_ptr<Regressor>(std::make_unique<TimedRegressor>(std::move(r).value(), &times));
  };
  auto core = TwoLevelCore::Create(c, wrapped);
  ASSERT_TRUE(core.ok());
  for (auto& [name, tree] : core.value()->Trees())
    ASSERT_EQ(dynamic_cast<ihdr::IhdrRegressor*>(tree), nullptr) << name << " is not wrapped";
  const auto trees = IhdrTrees(*core.value());
  EXPECT_EQ(trees.size(), 3u);
  for (const auto& [name, t] : trees) {
    EXPECT_EQ(t->backtrack(), 3u) << name;
    EXPECT_FALSE(t->temporal()) << name;
    EXPECT_EQ(t->region_budget(), 192u) << name;
  }
}

// value.confirm_ticks, value.max_run_ticks and trees.backtrack are off by
// default, bounded by ValidateParams, and enter the parameter hash only when
// set (so every hash of the default agent is what it was before they existed).
TEST(ParamsTest, OptionalRulesAreBoundedAndHashedOnlyWhenSet) {
  const AgentParams d = DefaultAgentParams();
  EXPECT_EQ(d.value.confirm_ticks, 0);
  EXPECT_EQ(d.value.max_run_ticks, 0);
  EXPECT_EQ(d.value.min_run_ticks, 0);
  EXPECT_EQ(d.trees.backtrack, 0);
  Hasher h0;
  HashParams(d, h0);
  const struct {
    const char* name;
    int max;
  } rules[] = {{"value.confirm_ticks", kMaxConfirmTicks},
               {"value.max_run_ticks", kMaxRunTicks},
               {"value.min_run_ticks", kMaxRunTicks},
               {"trees.backtrack", kMaxBacktrackLeaves}};
  for (const auto& r : rules) {
    SCOPED_TRACE(r.name);
    for (const int bad : {-1, r.max + 1}) {
      AgentParams p = d;
      ASSERT_TRUE(SetParam(&p, r.name, std::to_string(bad)).ok());
      EXPECT_FALSE(ValidateParams(p).ok()) << bad;
    }
    AgentParams zero = d, one = d;
    ASSERT_TRUE(SetParam(&zero, r.name, "0").ok());
    ASSERT_TRUE(SetParam(&one, r.name, std::to_string(r.max)).ok());
    EXPECT_TRUE(ValidateParams(one).ok());
    Hasher hz, h1;
    HashParams(zero, hz);
    HashParams(one, h1);
    EXPECT_EQ(hz.Digest(), h0.Digest());
    EXPECT_NE(h1.Digest(), h0.Digest());
  }
  // context.regate_depth: 0 (off, not hashed) or [kMinRegateDepth, kMaxRegateDepth].
  EXPECT_EQ(d.context.regate_depth, 0.0);
  for (const double bad : {-1.0, 10.0, kMinRegateDepth - 0.5, kMaxRegateDepth + 1}) {
    AgentParams p = d;
    p.context.regate_depth = bad;
    EXPECT_FALSE(ValidateParams(p).ok()) << bad;
  }
  for (const double good : {kMinRegateDepth, 52.0, kMaxRegateDepth}) {
    AgentParams p = d;
    ASSERT_TRUE(SetParam(&p, "context.regate_depth", std::to_string(good)).ok());
    EXPECT_TRUE(ValidateParams(p).ok()) << good;
    Hasher h;
    HashParams(p, h);
    EXPECT_NE(h.Digest(), h0.Digest()) << good;
  }
  // value.evidence_decay: 0 (off) or in (0, 1); evidence_theta > 0. Neither is
  // hashed while the rule is off (the threshold then changes nothing).
  EXPECT_EQ(d.value.evidence_decay, 0.0);
  for (const char* bad : {"-0.1", "1", "1.5", "nan"}) {
    AgentParams p = d;
    if (SetParam(&p, "value.evidence_decay", bad).ok()) {
      EXPECT_FALSE(ValidateParams(p).ok()) << bad;
    }
  }
  for (const char* bad : {"0", "-1", "inf"}) {
    AgentParams p = d;
    if (SetParam(&p, "value.evidence_theta", bad).ok()) {
      EXPECT_FALSE(ValidateParams(p).ok()) << bad;
    }
  }
  AgentParams theta_only = d;
  ASSERT_TRUE(SetParam(&theta_only, "value.evidence_theta", "0.9").ok());
  EXPECT_TRUE(ValidateParams(theta_only).ok());
  Hasher ht;
  HashParams(theta_only, ht);
  EXPECT_EQ(ht.Digest(), h0.Digest());
  AgentParams on = d;
  ASSERT_TRUE(SetParam(&on, "value.evidence_decay", "0.9").ok());
  EXPECT_TRUE(ValidateParams(on).ok());
  AgentParams on_theta = on;
  ASSERT_TRUE(SetParam(&on_theta, "value.evidence_theta", "0.9").ok());
  Hasher hon, hot;
  HashParams(on, hon);
  HashParams(on_theta, hot);
  EXPECT_NE(hon.Digest(), h0.Digest());
  EXPECT_NE(hot.Digest(), hon.Digest());
}

TEST(ParamsTest, SetParamByNameAndItsErrors) {
  AgentParams p = DefaultAgentParams();
  ASSERT_TRUE(SetParam(&p, "value.theta", "0.2").ok());
  EXPECT_DOUBLE_EQ(p.value.theta, 0.2);
  ASSERT_TRUE(SetParam(&p, "puq1.length", "20").ok());
  EXPECT_EQ(p.puq1.length, 20);
  ASSERT_TRUE(SetParam(&p, "trees.l1.delta_x", "2.5").ok());
  EXPECT_FLOAT_EQ(p.trees.l1.delta_x, 2.5f);
  ASSERT_TRUE(SetParam(&p, "trees.l2.beam", "4").ok());
  EXPECT_EQ(p.trees.l2.beam, 4u);
  const AgentParams before = p;
  for (const char* bad : {"", "inf", "-inf", "nan", "0x10", " 1", "1 ", "1e400", "abc", "1.5.2"}) {
    EXPECT_FALSE(SetParam(&p, "value.epsilon", bad).ok()) << "'" << bad << "'";
  }
  EXPECT_FALSE(SetParam(&p, "puq1.length", "2.5").ok());
  EXPECT_FALSE(SetParam(&p, "puq1.n_cap", "-1").ok());
  EXPECT_FALSE(SetParam(&p, "trees.l1.delta_x", "1e39").ok());
  EXPECT_FALSE(SetParam(&p, "value.nope", "1").ok());
  EXPECT_DOUBLE_EQ(p.value.epsilon, before.value.epsilon);  // refused values change nothing
  // Every listed name is settable.
  for (const std::string& n : ParamNames()) {
    AgentParams q = DefaultAgentParams();
    EXPECT_TRUE(SetParam(&q, n, "1").ok()) << n;
  }
}

}  // namespace
}  // namespace sail::engine::testing
