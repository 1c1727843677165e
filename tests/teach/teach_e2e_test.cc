// `sailctl teach` end to end (issue 7, item 9): the real saild (stepped
// clock), the real sailctl, the built-in espeak-ng corpus (one speaker,
// 5 repetitions). Basic skills one..four -> 1..4 taught with 3 repetitions
// each, then the composite "start" -> 1,2,3,4 with hints. The thresholds are
// set from measured runs with a margin (docs/experiments.md, "CI run"), so
// that a regression in learning turns the suite red.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include "tests/integration/daemon_harness.h"

namespace sail::testing {
namespace {

using nlohmann::json;

// Measured (docs/experiments.md "CI run"): basic accuracy 1.0 (8/8), no
// fire in the 20 s of frozen silence, no wrong action; transfer C.R. of
// epoch 2 = [0, 0, 0, 0] (speech transfer is a tracked known failure, the
// second test below).
constexpr double kMinAccuracy = 0.75;
constexpr int kMaxSilenceFires = 0;
constexpr int kMaxWrongActions = 1;
constexpr double kMinCr1 = 0.5;
constexpr double kMinCr2 = 0.5;
// AssistedTransferReachesTheWholeChain (measured: see the test).
constexpr double kAssistMinAccuracy = 0.75;
constexpr double kAssistMinCr1 = 0.5;
constexpr double kAssistMinCr2 = 0.5;
constexpr double kAssistMinCr3 = 0.5;
constexpr double kAssistMinCr4 = 0.5;

struct TeachRun {
  json j;
  int64_t daemon_tick = -1;
  std::string dir;
  std::string out;
};

// One `sailctl teach` session on a fresh corpus and a fresh stepped daemon
// (started with `saild_flags`; `teach_flags` replace the transfer epochs).
TeachRun RunTeach(const std::vector<std::string>& saild_flags = {},
                  const std::vector<std::string>& teach_flags = {"--transfer-epochs", "2"}) {
  TeachRun t;
  t.dir = MakeTempDir();
  const std::string corpus = t.dir + "/corpus";
  const RunResult synth = Sailctl("", {"corpus", "synth", "--out", corpus, "--speakers", "1", "--reps", "5",
                                       "--words", "one,two,three,four,start", "--seed", "1"});
  EXPECT_EQ(synth.exit_code, 0) << synth.err;
  Daemon d("stepped", saild_flags);
  EXPECT_TRUE(d.ok()) << d.log();
  if (!d.ok()) return t;
  std::vector<std::string> args = {"teach", "--corpus", corpus, "--basic", "one=1,two=2,three=3,four=4",
                                   "--composite", "start=one+two+three+four", "--train-reps", "0,1,2",
                                   "--test-reps", "3,4", "--basic-epochs", "1", "--seed", "1", "--silence-test",
                                   "20", "--plot-dir", t.dir + "/plots", "--json", "--no-progress"};
  args.insert(args.end(), teach_flags.begin(), teach_flags.end());
  const RunResult r = Sailctl(d.socket(), args);
  EXPECT_EQ(r.exit_code, 0) << r.err << "\n" << d.log();
  t.out = r.out;
  t.j = json::parse(r.out, nullptr, false);
  EXPECT_FALSE(t.j.is_discarded()) << r.out;
  t.daemon_tick = Status(d.socket())["tick"].get<int64_t>();
  EXPECT_EQ(d.Terminate(), 0);
  return t;
}

TEST(TeachEndToEndTest, BasicSkillsOnTheBuiltInCorpus) {
  const TeachRun t = RunTeach();
  const json& j = t.j;
  ASSERT_TRUE(j.is_object()) << t.out;

  // Contract fields.
  ASSERT_TRUE(j.contains("basic"));
  ASSERT_TRUE(j["basic"]["accuracy"].is_number());
  ASSERT_TRUE(j["basic"]["per_label"].is_object());
  ASSERT_TRUE(j["basic"]["false_fires"].is_number_integer());
  ASSERT_TRUE(j["transfer"]["epochs"].is_array());
  ASSERT_EQ(j["transfer"]["epochs"].size(), 2u);
  ASSERT_TRUE(j["ticks"].is_number_integer());
  ASSERT_TRUE(j["wall_seconds"].is_number());
  ASSERT_TRUE(j["realtime_factor"].is_number());
  EXPECT_EQ(j["basic"]["per_label"].size(), 4u);
  ASSERT_EQ(j["transfer"]["epochs"].back()["cr"].size(), 4u);

  // Learning: basic skills within 3 repetitions, nothing in silence.
  RecordProperty("accuracy", std::to_string(j["basic"]["accuracy"].get<double>()));
  EXPECT_GE(j["basic"]["accuracy"].get<double>(), kMinAccuracy) << t.out;
  EXPECT_LE(j["basic"]["silence_fires"].get<int>(), kMaxSilenceFires) << t.out;
  EXPECT_LE(j["basic"]["wrong_actions"].get<int>(), kMaxWrongActions) << t.out;

  // The daemon's clock advanced exactly by what the teacher sent.
  EXPECT_EQ(t.daemon_tick, j["ticks"].get<int64_t>());

  // Figures.
  namespace fs = std::filesystem;
  EXPECT_TRUE(fs::exists(t.dir + "/plots/rates.png"));
  EXPECT_TRUE(fs::exists(t.dir + "/plots/transfer-test.png"));
  EXPECT_TRUE(fs::exists(t.dir + "/plots/basic-test-one.png"));
  fs::remove_all(t.dir);
}

// KNOWN FAILURE (ctest entry teach_transfer_test, label known_failure): on
// speech, "start" does not yet elicit the chain (docs/agent.md "Speech").
TEST(TeachEndToEndTest, TransferOnTheBuiltInCorpus) {
  const TeachRun t = RunTeach();
  ASSERT_TRUE(t.j.is_object()) << t.out;
  const json& last = t.j["transfer"]["epochs"].back();
  ASSERT_EQ(last["cr"].size(), 4u);
  EXPECT_GE(last["cr"][0].get<double>(), kMinCr1) << t.out;
  EXPECT_GE(last["cr"][1].get<double>(), kMinCr2) << t.out;
  std::filesystem::remove_all(t.dir);
}

// The session-10 transfer set (docs/agent.md "Sessions 6 to 8", "Session 10"):
// the look-ahead knobs plus value.blur_rival, trees.l1.delta_x = 4, θ = 0.10
// and the attention's salience floor 0.3, and a teacher that holds the arm in
// an action the agent began as expected (--assist, which also cuts a hint
// short once it holds), punishes wrong onsets in both phases and a skip of the
// expected action (--punish-skip), and does not speak a hint whose action
// already ran or begins within 0.11 s. Asserts what the run shows through the real daemon
// (thresholds below the measured figures, docs/experiments.md "CI run") and
// that the teacher's JSON reports the holds and presses.
TEST(TeachEndToEndTest, AssistedTransferReachesTheWholeChain) {
  const TeachRun t = RunTeach(
      {"--param", "puq1.lookahead=1", "--param", "puq2.lookahead=1", "--param", "puq1.n_cap=3000", "--param",
       "puq2.n_cap=3000", "--param", "puq1.mu=0", "--param", "puq2.mu=0", "--param", "context.attention_in_action=1",
       "--param", "value.blur_rival=1", "--param", "trees.l1.delta_x=4", "--param", "value.theta=0.10", "--param",
       "attention.salience_floor=0.3"},
      {"--transfer-epochs", "12", "--hint-pause", "0.2", "--hint-wait", "0.11", "--punish-wrong", "-1",
       "--punish-basic", "-1", "--assist", "--punish-skip"});
  ASSERT_TRUE(t.j.is_object()) << t.out;
  EXPECT_GE(t.j["basic"]["accuracy"].get<double>(), kAssistMinAccuracy) << t.out;
  EXPECT_EQ(t.j["basic"]["silence_fires"].get<int>(), 0) << t.out;
  ASSERT_TRUE(t.j["basic"]["epochs"][0].contains("punished")) << t.out;
  const json& epochs = t.j["transfer"]["epochs"];
  ASSERT_EQ(epochs.size(), 12u) << t.out;
  int assisted = 0;
  for (const json& e : epochs) assisted += e.at("assisted").get<int>();
  EXPECT_GT(assisted, 0) << "the teacher held the arm at least once" << t.out;
  // Best of the last three epochs: each has only 2 test trials, and single
  // epochs collapse and recover (measured: see docs/experiments.md "CI run").
  double cr1 = 0, cr2 = 0, cr3 = 0, cr4 = 0;
  for (size_t i = epochs.size() - 3; i < epochs.size(); ++i) {
    cr1 = std::max(cr1, epochs[i]["cr"][0].get<double>());
    cr2 = std::max(cr2, epochs[i]["cr"][1].get<double>());
    cr3 = std::max(cr3, epochs[i]["cr"][2].get<double>());
    cr4 = std::max(cr4, epochs[i]["cr"][3].get<double>());
  }
  EXPECT_GE(cr1, kAssistMinCr1) << t.out;
  EXPECT_GE(cr2, kAssistMinCr2) << t.out;
  EXPECT_GE(cr3, kAssistMinCr3) << t.out;
  EXPECT_GE(cr4, kAssistMinCr4) << t.out;
  std::printf("assisted transfer: C.R.1/C.R.2/C.R.3/C.R.4 per epoch:");
  for (const json& e : epochs) {
    std::printf(" %.2f/%.2f/%.2f/%.2f", e["cr"][0].get<double>(), e["cr"][1].get<double>(), e["cr"][2].get<double>(),
                e["cr"][3].get<double>());
  }
  std::printf("\n");
  std::filesystem::remove_all(t.dir);
}

// One array of bench/teach/sets.sh (the transfer sets' single definition,
// also sourced by bench/teach/run.sh and scripts/demo.sh), one word per line.
std::vector<std::string> TransferSet(const std::string& array) {
  const char* src = std::getenv("SAIL_SOURCE_DIR");
  EXPECT_NE(src, nullptr) << "SAIL_SOURCE_DIR is not set";
  if (src == nullptr) return {};
  const std::string cmd = "bash -c 'source \"" + std::string(src) + "/bench/teach/sets.sh\" && printf \"%s\\n\" \"${" +
                          array + "[@]}\"'";
  std::vector<std::string> words;
  if (FILE* p = ::popen(cmd.c_str(), "r")) {
    char line[512];
    while (std::fgets(line, sizeof line, p) != nullptr) {
      std::string w(line);
      if (!w.empty() && w.back() == '\n') w.pop_back();
      if (!w.empty()) words.push_back(w);
    }
    EXPECT_EQ(::pclose(p), 0) << cmd;
  }
  EXPECT_FALSE(words.empty()) << "no " << array << " in bench/teach/sets.sh";
  return words;
}

// The session-16 transfer set (docs/agent.md "Session 16"; bench/teach/sets.sh),
// the product's transfer configuration (the demo's and chain20's): the whole
// chain "start" -> 1, 2, 3, 4 on this corpus within a few transfer epochs.
// Measured (release and ASan builds alike, deterministic): basic 1.0, no
// silence fire, no wrong action; C.R. [1, 1, 1, 0] in transfer epoch 1 and
// [1, 1, 1, 1] in epochs 2-8. Asserted: the chain in at least one of the two
// test trials of each of the last three of 6 epochs.
TEST(TeachEndToEndTest, SessionSixteenSetTransfersTheWholeChain) {
  std::vector<std::string> teach = {"--transfer-epochs", "6"};
  const std::vector<std::string> set_teach = TransferSet("s16_teach");
  teach.insert(teach.end(), set_teach.begin(), set_teach.end());
  const TeachRun t = RunTeach(TransferSet("s16_saild"), teach);
  ASSERT_TRUE(t.j.is_object()) << t.out;
  EXPECT_GE(t.j["basic"]["accuracy"].get<double>(), 0.95) << t.out;
  EXPECT_EQ(t.j["basic"]["silence_fires"].get<int>(), 0) << t.out;
  const json& epochs = t.j["transfer"]["epochs"];
  ASSERT_EQ(epochs.size(), 6u) << t.out;
  std::printf("session-16 set: C.R.1/C.R.2/C.R.3/C.R.4 per epoch:");
  for (const json& e : epochs) {
    std::printf(" %.2f/%.2f/%.2f/%.2f", e["cr"][0].get<double>(), e["cr"][1].get<double>(), e["cr"][2].get<double>(),
                e["cr"][3].get<double>());
  }
  std::printf("\n");
  for (size_t i = epochs.size() - 3; i < epochs.size(); ++i)
    EXPECT_GE(epochs[i]["cr"][3].get<double>(), 0.5) << "epoch " << i + 1 << ": " << t.out;
  std::filesystem::remove_all(t.dir);
}

// The look-ahead PUQ (docs/agent.md "Session 4"; off by default): "start"
// -> action 1 transfers on this corpus, with punishment of unexpected
// onsets, within 8 transfer epochs (measured: C.R.1 0 in epochs 1-2, 0.5 in 3,
// 1.0 in 4-8; C.R.2 1.0 in 6-8; the defaults give 0, teach_transfer_test).
// Basic skills stay whole and silence stays silent.
TEST(TeachEndToEndTest, LookaheadPuqTransfersStartToActionOne) {
  const TeachRun t = RunTeach(
      {"--param", "puq1.lookahead=1", "--param", "puq2.lookahead=1", "--param", "value.action_share=0.6", "--param",
       "puq1.n_cap=3000", "--param", "puq2.n_cap=3000", "--param", "puq1.mu=0", "--param", "puq2.mu=0", "--param",
       "context.attention_in_action=1"},
      {"--transfer-epochs", "8", "--hint-pause", "0.2", "--hint-wait", "0.06", "--punish-wrong", "-1"});
  ASSERT_TRUE(t.j.is_object()) << t.out;
  EXPECT_GE(t.j["basic"]["accuracy"].get<double>(), 0.95) << t.out;
  EXPECT_EQ(t.j["basic"]["silence_fires"].get<int>(), 0) << t.out;
  const json& epochs = t.j["transfer"]["epochs"];
  ASSERT_EQ(epochs.size(), 8u) << t.out;
  EXPECT_GE(epochs.back()["cr"][0].get<double>(), kMinCr1) << t.out;
  ASSERT_TRUE(epochs.back().contains("punished")) << t.out;
  std::printf("lookahead transfer: C.R.1/C.R.2 per epoch:");
  for (const json& e : epochs) std::printf(" %.2f/%.2f", e["cr"][0].get<double>(), e["cr"][1].get<double>());
  std::printf("\n");
  std::filesystem::remove_all(t.dir);
}

// Extinction through the teacher (issue 7 item 6, paper Fig. 21): "one" -> 1
// learned with 3 repetitions, then "one" alone, punished 5 ticks into every
// action. Measured on this corpus (docs/experiments.md §6): the two-level agent
// stops after a few punished trials, the single-level one after about thirty.
json RunExtinction(const std::vector<std::string>& saild_flags) {
  const std::string dir = MakeTempDir();
  const std::string corpus = dir + "/corpus";
  const RunResult synth = Sailctl("", {"corpus", "synth", "--out", corpus, "--speakers", "1", "--reps", "5",
                                       "--words", "one,two,three,four,start", "--seed", "1"});
  EXPECT_EQ(synth.exit_code, 0) << synth.err;
  Daemon d("stepped", saild_flags);
  EXPECT_TRUE(d.ok()) << d.log();
  if (!d.ok()) return json();
  const RunResult r = Sailctl(d.socket(), {"teach", "--corpus", corpus, "--basic", "one=1,two=2,three=3,four=4",
                                           "--train-reps", "0,1,2", "--test-reps", "3,4", "--seed", "1",
                                           "--silence-test", "0", "--extinguish", "one", "--extinction-trials", "80",
                                           "--json", "--no-progress"});
  EXPECT_EQ(r.exit_code, 0) << r.err << "\n" << d.log();
  EXPECT_EQ(d.Terminate(), 0);
  std::filesystem::remove_all(dir);
  json j = json::parse(r.out, nullptr, false);
  EXPECT_TRUE(j.is_object()) << r.out;
  return j.is_object() ? j : json();
}

TEST(TeachEndToEndTest, PunishmentExtinguishesACommandFasterWithTwoLevels) {
  const json two = RunExtinction({});
  const json one = RunExtinction({"--ablate", "level2"});
  ASSERT_TRUE(two.contains("extinction") && one.contains("extinction")) << two.dump() << one.dump();
  const json& x2 = two["extinction"];
  const json& x1 = one["extinction"];
  // The command was learned (it fired at the first extinction trial), then
  // punished until it stopped.
  EXPECT_TRUE(x2["acted_per_trial"][0].get<bool>()) << x2.dump();
  EXPECT_TRUE(x1["acted_per_trial"][0].get<bool>()) << x1.dump();
  ASSERT_FALSE(x2["trials_to_stop"].is_null()) << x2.dump();
  EXPECT_GE(x2["punished"].get<int>(), 1);
  EXPECT_EQ(x2["punished"].get<int>(), x2["acted"].get<int>()) << "one press per trial in which it acted";
  // Fig. 21: level 2 learns the punished state at once; level 1 alone needs
  // many more punished trials (or never stops within the 80).
  const int stop1 = x1["trials_to_stop"].is_null() ? 81 : x1["trials_to_stop"].get<int>();
  EXPECT_LT(x2["trials_to_stop"].get<int>(), stop1) << x2.dump() << "\n" << x1.dump();
  EXPECT_LT(x2["punished"].get<int>(), x1["punished"].get<int>()) << x2.dump() << "\n" << x1.dump();
  RecordProperty("two_level_punished", std::to_string(x2["punished"].get<int>()));
  RecordProperty("single_level_punished", std::to_string(x1["punished"].get<int>()));
  std::printf("extinction: two-level stopped at trial %d (%d punished), single-level at %d (%d punished)\n",
              x2["trials_to_stop"].get<int>(), x2["punished"].get<int>(), stop1, x1["punished"].get<int>());
}

TEST(TeachEndToEndTest, BadArgumentsAreOneLineErrors) {
  Daemon d("stepped");
  ASSERT_TRUE(d.ok()) << d.log();
  const RunResult r = Sailctl(d.socket(), {"teach", "--corpus", "/nonexistent/corpus", "--basic", "one=1"});
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.err.find("does not exist"), std::string::npos) << r.err;
  const RunResult r2 = Sailctl(d.socket(), {"teach", "--corpus", "/tmp", "--basic", "one=9"});
  EXPECT_NE(r2.exit_code, 0);
  const RunResult r3 = Sailctl(d.socket(), {"teach", "--corpus", "/tmp", "--basic", "one=1", "--extinguish", "two"});
  EXPECT_NE(r3.exit_code, 0);
  const RunResult r4 = Sailctl(d.socket(), {"teach", "--corpus", "/tmp", "--basic", "one=1", "--judge-ticks", "0"});
  EXPECT_NE(r4.exit_code, 0);
  EXPECT_NE(r4.err.find("--judge-ticks"), std::string::npos) << r4.err;
  EXPECT_EQ(Status(d.socket())["tick"], 0);  // nothing was sent
}

}  // namespace
}  // namespace sail::testing
