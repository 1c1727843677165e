// The AudioTeacher's daemon-independent parts (`sailctl teach`, contract
// "teach"): the corpus index, the curriculum spec (--basic, --composite), the
// seeded trial order, the scoring of test trials from the executed-action
// timeline, and the correct-rate-per-epoch figure (like the paper's Table I).
// The protocol loop that plays the curriculum to saild is client/cmd_teach.cc.
//
// Scoring (docs/experiments.md "Scoring"):
//  - An *onset* is a tick whose executed action k != 0 differs from the
//    previous tick's executed action. Test trials look at onsets only, so an
//    action still running from before the trial is not credited to it.
//  - Basic test: correct iff the first onset in the trial window is the
//    expected action.
//  - Transfer test: the onsets' actions with consecutive repeats collapsed
//    form the trial's sequence; C.R.i holds iff its first i entries are the
//    chain's first i actions (actions in order, each once or several times,
//    no other action in between).
//
// Thread-safety: pure functions and value types (any thread).
// Failure: kInvalidArgument (bad spec), kNotFound (missing corpus entries).
#ifndef SAIL_SIM_TEACHER_H_
#define SAIL_SIM_TEACHER_H_

#include <cstdint>
#include <map>
#include <span>
#include <string>
#include <vector>

#include "util/status.h"

namespace sail::sim {

// One file of a LABEL_SPEAKER_REP corpus.
struct CorpusEntry {
  std::string path;
  std::string label;
  std::string speaker;
  int rep = 0;
};

// Every corpus file of dir (non-matching names are skipped), sorted by
// (label, speaker, rep, path) so that the index is the same on every machine.
// kNotFound if dir is missing or holds no corpus file.
StatusOr<std::vector<CorpusEntry>> ScanCorpus(const std::string& dir);

// "1=1,2=2" -> [(1,1),(2,2)] in the given order. Actions must be 1..effectors,
// labels non-empty and distinct.
struct BasicSkill {
  std::string label;
  int action = 0;
};
StatusOr<std::vector<BasicSkill>> ParseBasicSpec(const std::string& spec, int effectors);

// "9=1+2" -> {label 9, hints [1, 2]}; each hint must be a basic label.
struct Composite {
  std::string label;
  std::vector<std::string> hints;
  std::vector<int> chain;  // the hints' actions
};
StatusOr<std::vector<Composite>> ParseCompositeSpec(const std::string& spec,
                                                    std::span<const BasicSkill> basic);

// "5,6,7" -> {5,6,7}; "" -> {}. Non-negative integers only.
StatusOr<std::vector<int>> ParseIntList(const std::string& list);
// "a,b" -> {"a","b"}; "" -> {}.
std::vector<std::string> ParseStringList(const std::string& list);

// Fisher-Yates with std::mt19937_64 and an explicit modulo draw (the same on
// every standard library).
void SeededShuffle(std::vector<size_t>& order, uint64_t& rng_state);

// The entry of (label, speaker, rep), or nullptr.
const CorpusEntry* FindEntry(std::span<const CorpusEntry> corpus, const std::string& label,
                             const std::string& speaker, int rep);

// Onsets of an executed-action timeline: (index, action) where action != 0
// and action != previous (previous of index 0 is `before`).
struct Onset {
  size_t index = 0;
  int action = 0;
};
std::vector<Onset> Onsets(std::span<const int> executed, int before);

// The collapsed sequence of onset actions (consecutive repeats merged).
std::vector<int> ActionSequence(std::span<const int> executed, int before);

// Basic test: the first onset's action (0 if none).
int FirstOnsetAction(std::span<const int> executed, int before);

// Transfer test: the largest i such that sequence[0..i) == chain[0..i).
int ChainPrefix(std::span<const int> sequence, std::span<const int> chain);

// Transfer training (--punish-wrong): whether executed[from..] holds an onset
// (a tick whose action is not 0 and differs from the tick before; the tick
// before `from` is executed[from − 1], or 0 at the start) of an action that is
// neither `expect` nor `next`. REQUIRES: from <= executed.size().
bool HasWrongOnset(std::span<const int> executed, size_t from, int expect, int next);

// The `next` that HasWrongOnset should exempt under the --punish-skip rule:
// an early onset of the action after the expected one is anticipation only
// once the expected one has begun (an onset of `expect` at or after
// `element_from`); before that it skips the expected action and is wrong, so
// this returns 0. Without skip_rule it returns `next` unchanged.
int ExemptNext(std::span<const int> executed, size_t element_from, int expect, int next, bool skip_rule);

// "No such onset": what FindOnset and FindAssistOnset return when there is none.
inline constexpr size_t kNoOnset = static_cast<size_t>(-1);

// The index of the first onset of `action` (as in HasWrongOnset) at or after
// `from`, or kNoOnset if there is none. REQUIRES: from <= executed.size().
size_t FindOnset(std::span<const int> executed, size_t from, int action);

// The transfer teacher's --assist rule: the first onset at or after `from` of
// the action the teacher expects (`expect`) or, once `expect` is in `held`,
// of the one after it (`next`; 0 = none), that is not in `held` (the actions
// already held, or run to full length, in this trial) and that is still
// running at the end of `executed` (an action the agent has already stopped is
// not restarted). Returns its index, or kNoOnset.
// REQUIRES: from <= executed.size().
size_t FindAssistOnset(std::span<const int> executed, size_t from, int expect, int next,
                       std::span<const int> held);

// A correct-rate-per-epoch chart (PNG): one line per series, epochs on x,
// rate 0..1 on y, with a legend. Series may have different lengths.
struct RateSeries {
  std::string name;
  std::vector<double> rates;  // one per epoch, in [0, 1]
};
StatusOr<std::string> DrawRatesPng(const std::string& title, std::span<const RateSeries> series,
                                   int width, int height);

}  // namespace sail::sim

#endif  // SAIL_SIM_TEACHER_H_
