// sim/teacher.h: corpus index, curriculum spec, seeded order, scoring.
#include "sim/teacher.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

namespace sail::sim {
namespace {

TEST(TeacherSpecTest, ParsesBasicAndComposite) {
  auto b = ParseBasicSpec("one=1,two=2,three=3", 4);
  ASSERT_TRUE(b.ok()) << b.status().ToString();
  ASSERT_EQ(b->size(), 3u);
  EXPECT_EQ((*b)[1].label, "two");
  EXPECT_EQ((*b)[1].action, 2);
  auto c = ParseCompositeSpec("start=one+two+three", *b);
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->size(), 1u);
  EXPECT_EQ((*c)[0].chain, (std::vector<int>{1, 2, 3}));
  EXPECT_EQ((*c)[0].hints, (std::vector<std::string>{"one", "two", "three"}));
}

TEST(TeacherSpecTest, RejectsBadSpecs) {
  EXPECT_FALSE(ParseBasicSpec("", 4).ok());
  EXPECT_FALSE(ParseBasicSpec("one", 4).ok());
  EXPECT_FALSE(ParseBasicSpec("one=5", 4).ok());
  EXPECT_FALSE(ParseBasicSpec("one=0", 4).ok());
  EXPECT_FALSE(ParseBasicSpec("one=x", 4).ok());
  EXPECT_FALSE(ParseBasicSpec("one=1,one=2", 4).ok());
  auto b = ParseBasicSpec("1=1,2=2", 4);
  ASSERT_TRUE(b.ok());
  EXPECT_FALSE(ParseCompositeSpec("9=1+3", *b).ok());   // 3 is not basic
  EXPECT_FALSE(ParseCompositeSpec("9=", *b).ok());
  EXPECT_FALSE(ParseCompositeSpec("1=1+2", *b).ok());   // composite is a basic label
  EXPECT_FALSE(ParseIntList("1,-2").ok());
  EXPECT_FALSE(ParseIntList("1,,2").ok());
  EXPECT_EQ(*ParseIntList("5,6,7"), (std::vector<int>{5, 6, 7}));
  EXPECT_TRUE(ParseIntList("")->empty());
}

TEST(TeacherScoringTest, OnsetsIgnoreARunningAction) {
  const std::vector<int> ex = {2, 2, 0, 0, 1, 1, 0, 3};
  const auto on = Onsets(ex, 2);  // action 2 was running before the window
  ASSERT_EQ(on.size(), 2u);
  EXPECT_EQ(on[0].action, 1);
  EXPECT_EQ(on[0].index, 4u);
  EXPECT_EQ(FirstOnsetAction(ex, 2), 1);
  EXPECT_EQ(FirstOnsetAction(ex, 0), 2);
  EXPECT_EQ(FirstOnsetAction(std::vector<int>{0, 0, 0}, 0), 0);
}

TEST(TeacherScoringTest, ChainPrefixCountsActionsInOrder) {
  const std::vector<int> chain = {1, 2, 3, 4};
  // Repeats and pauses collapse: 1 1 _ 1 2 2 3 -> 1 2 3.
  const auto seq = ActionSequence(std::vector<int>{0, 1, 1, 0, 1, 2, 2, 0, 3, 0}, 0);
  EXPECT_EQ(seq, (std::vector<int>{1, 2, 3}));
  EXPECT_EQ(ChainPrefix(seq, chain), 3);
  EXPECT_EQ(ChainPrefix(std::vector<int>{2, 1}, chain), 0);     // wrong start
  EXPECT_EQ(ChainPrefix(std::vector<int>{1, 3, 2}, chain), 1);  // a wrong action in between
  EXPECT_EQ(ChainPrefix(std::vector<int>{1, 2, 3, 4, 1}, chain), 4);
  EXPECT_EQ(ChainPrefix(std::vector<int>{}, chain), 0);
}

TEST(TeacherScoringTest, WrongOnsetIsAnActionStartOutsideExpectAndNext) {
  const std::vector<int> ex = {0, 1, 1, 0, 2, 2, 3, 0};
  EXPECT_TRUE(HasWrongOnset(ex, 0, 1, 2));   // 3 starts at tick 6
  EXPECT_FALSE(HasWrongOnset(std::span<const int>(ex).first(6), 0, 1, 2));  // only 1 and 2
  EXPECT_TRUE(HasWrongOnset(ex, 0, 2, 3));   // the onset of 1 at tick 1
  EXPECT_FALSE(HasWrongOnset(ex, 2, 2, 3));  // from tick 2: 1 is running, not starting
  EXPECT_TRUE(HasWrongOnset(ex, 0, 0, 0));   // after the chain every onset is wrong
  EXPECT_FALSE(HasWrongOnset(ex, ex.size(), 0, 0));
  EXPECT_FALSE(HasWrongOnset(std::vector<int>{0, 0, 0}, 0, 0, 0));
}

// --punish-skip: the action after the expected one is anticipation only once
// the expected one has begun within the current chain element.
TEST(TeacherScoringTest, SkipRuleExemptsTheNextActionOnlyAfterTheExpectedOne) {
  const std::vector<int> skip = {0, 0, 3, 3};       // 3 while 2 is expected and has not begun
  const std::vector<int> early = {0, 2, 2, 3, 3};   // 3 begun at the end of 2: anticipation
  EXPECT_EQ(ExemptNext(skip, 0, 2, 3, false), 3);  // without the rule: always exempt
  EXPECT_EQ(ExemptNext(skip, 0, 2, 3, true), 0);
  EXPECT_TRUE(HasWrongOnset(skip, 0, 2, ExemptNext(skip, 0, 2, 3, true)));
  EXPECT_FALSE(HasWrongOnset(skip, 0, 2, ExemptNext(skip, 0, 2, 3, false)));
  EXPECT_EQ(ExemptNext(early, 0, 2, 3, true), 3);
  EXPECT_FALSE(HasWrongOnset(early, 0, 2, ExemptNext(early, 0, 2, 3, true)));
  // An onset of 2 before element_from belongs to an earlier element: 3 skips this one's 2.
  EXPECT_EQ(ExemptNext(early, 2, 2, 3, true), 0);
  EXPECT_EQ(ExemptNext(early, 99, 2, 3, true), 0);  // element_from past the end is clamped
  EXPECT_EQ(ExemptNext(skip, 0, 2, 0, true), 0);    // no next action: nothing to exempt
  EXPECT_EQ(ExemptNext(skip, 0, 0, 0, true), 0);    // after the chain
}

TEST(TeacherScoringTest, FindOnsetSeesOnlyStartsFromTheGivenTick) {
  const std::vector<int> ex = {0, 1, 1, 0, 2, 2, 1, 0};
  EXPECT_EQ(FindOnset(ex, 0, 1), 1u);
  EXPECT_EQ(FindOnset(ex, 2, 1), 6u);  // tick 2 continues 1; the next start of 1 is at 6
  EXPECT_EQ(FindOnset(ex, 0, 2), 4u);
  EXPECT_EQ(FindOnset(ex, 0, 3), kNoOnset);
  EXPECT_EQ(FindOnset(ex, 0, 0), kNoOnset);  // "no action" has no onset
  EXPECT_EQ(FindOnset(ex, ex.size(), 1), kNoOnset);
  EXPECT_EQ(FindOnset(std::vector<int>{2, 2}, 0, 2), 0u);  // a start at the first tick
}

// --assist: the expected action's onset is held; the next action's only once
// the expected one was (so that the next one begun early, inside the command,
// is not completed); an action already held is not held again, and one the
// agent has already stopped is not restarted.
TEST(TeacherScoringTest, AssistHoldsTheExpectedActionAndThenTheNext) {
  const std::vector<int> none, one = {1}, two = {2}, both = {1, 2};
  const std::vector<int> ex = {0, 2, 0, 1, 1};
  EXPECT_EQ(FindAssistOnset(ex, 0, 1, 2, none), 3u);  // the early 2 at tick 1 is not held
  EXPECT_EQ(FindAssistOnset(ex, 0, 1, 2, one), kNoOnset);  // 1 was held; 2 is not running
  EXPECT_EQ(FindAssistOnset(ex, 0, 3, 4, none), kNoOnset);  // neither 3 nor 4 starts
  const std::vector<int> chain = {0, 1, 1, 0, 2, 2};
  EXPECT_EQ(FindAssistOnset(chain, 0, 1, 2, one), 4u);  // 1 was held: now its successor
  EXPECT_EQ(FindAssistOnset(chain, 0, 1, 2, both), kNoOnset);  // both held already
  EXPECT_EQ(FindAssistOnset(chain, 0, 2, 0, two), kNoOnset);
  EXPECT_EQ(FindAssistOnset(chain, 0, 2, 0, none), 4u);
  // Stopped before the teacher looked: 1 ran at ticks 1-2 and is over.
  const std::vector<int> stopped = {0, 1, 1, 0, 0};
  EXPECT_EQ(FindAssistOnset(stopped, 0, 1, 2, none), kNoOnset);
  // ... but a later start of it, still running, is held.
  const std::vector<int> again = {0, 1, 0, 1, 1};
  EXPECT_EQ(FindAssistOnset(again, 0, 1, 2, none), 3u);
}

TEST(TeacherOrderTest, SeededShuffleIsAPermutationAndReproducible) {
  std::vector<size_t> a(50), b(50);
  for (size_t i = 0; i < 50; ++i) a[i] = b[i] = i;
  uint64_t sa = 7, sb = 7;
  SeededShuffle(a, sa);
  SeededShuffle(b, sb);
  EXPECT_EQ(a, b);
  EXPECT_EQ(sa, sb);
  std::vector<size_t> sorted = a;
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < 50; ++i) EXPECT_EQ(sorted[i], i);
  std::vector<size_t> c(50);
  for (size_t i = 0; i < 50; ++i) c[i] = i;
  uint64_t sc = 8;
  SeededShuffle(c, sc);
  EXPECT_NE(a, c);
}

TEST(TeacherCorpusTest, ScansLabelSpeakerRepFiles) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("sail_teacher_test_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  for (const char* n : {"one_s01_0.wav", "one_s01_1.wav", "two_s02_0.WAV", "README.txt", "bad_name.wav",
                        "x_y_z.wav"}) {
    std::ofstream(dir / n) << "x";
  }
  auto c = ScanCorpus(dir.string());
  ASSERT_TRUE(c.ok()) << c.status().ToString();
  ASSERT_EQ(c->size(), 3u);
  EXPECT_EQ((*c)[0].label, "one");
  EXPECT_EQ((*c)[1].rep, 1);
  EXPECT_EQ((*c)[2].speaker, "s02");
  EXPECT_NE(FindEntry(*c, "two", "s02", 0), nullptr);
  EXPECT_EQ(FindEntry(*c, "two", "s02", 1), nullptr);
  fs::remove_all(dir);
  EXPECT_EQ(ScanCorpus(dir.string()).status().code(), StatusCode::kNotFound);
}

TEST(TeacherPlotTest, DrawsARatesChart) {
  std::vector<RateSeries> s = {{"C.R.1", {0.2, 0.8, 1.0}}, {"C.R.2", {0.0, 0.5}}};
  auto png = DrawRatesPng("t", s, 640, 400);
  ASSERT_TRUE(png.ok()) << png.status().ToString();
  ASSERT_GT(png->size(), 8u);
  EXPECT_EQ(png->substr(1, 3), "PNG");
  EXPECT_FALSE(DrawRatesPng("t", s, 10, 10).ok());
}

}  // namespace
}  // namespace sail::sim
