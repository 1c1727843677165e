// sailctl teach: the AudioTeacher (contract "teach"; docs/experiments.md).
// It talks to saild over the protocol only: it reads the corpus itself
// (audio/audio_file.h), sends PCM with `say`, advances time with `silence`,
// holds the arm with `impose`, tests under `freeze`, reads the executed
// actions from the replies of `say` and `silence` ("executed": true), waits
// for an action's end with one `silence` "until": "idle", snapshots after
// every epoch and draws figures with `plot` and sim/teacher.h. Fewer round
// trips per tick is what makes stepped teaching fast (issue 7 item 8).
//
// Requires a daemon in stepped clock mode (time must advance only by what the
// teacher sends; otherwise the ticks it scores would not be its trial's).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <span>
#include <string>
#include <vector>

#include "audio/audio_file.h"
#include "client/daemon_command.h"
#include "sim/teacher.h"

namespace sail::client {
namespace {

constexpr int kHop = 200;
constexpr double kRate = 11025.0;
constexpr double kTickSeconds = kHop / kRate;

struct TeachArgs {
  std::string corpus;
  std::string basic;
  std::string composite;
  std::string speakers;
  std::string test_speakers;
  std::string train_reps = "0,1,2";
  std::string test_reps;
  int basic_epochs = 1;
  int transfer_epochs = 1;
  double gap = 3.5;
  double hint_pause = 0.3;  // silence between a composite command and its first hint
  double hint_wait = 0;     // seconds to let the agent begin a hint's action itself (0: always speak it)
  int action_ticks = 20;
  uint64_t seed = 1;
  std::string plot_dir;
  bool json = false;
  bool no_progress = false;
  bool trace = false;
  double silence_test = 30;  // seconds of frozen silence to count false fires
  // Extinction (paper Fig. 21): after the other phases, the command
  // `extinguish` is played alone; each time the agent acts the teacher presses
  // `extinction_reward` (-1) 5 ticks into the action, or nothing (0).
  std::string extinguish;
  int extinction_reward = -1;
  int extinction_trials = 40;
  int extinction_quiet = 3;  // stopped: this many trials in a row without an action
  // Transfer training: reward (-1) pressed when the agent begins an action
  // that is neither the chain's expected one nor the one after it (0: never).
  int punish_wrong = 0;
  // With punish_wrong: the one after the expected action is exempt only once
  // the expected one has begun; before that its onset skips the expected
  // action and is punished too (sim::ExemptNext).
  bool punish_skip = false;
  // Transfer training: when the agent begins the expected action (or, after
  // that, the next one) on its own, hold the arm in it for the rest of
  // action_ticks (the teacher completes what the agent started). A hint
  // being spoken when the hold begins is not spoken to its end.
  bool assist = false;
  // With punish_wrong, punish_basic or assist: audio and silence go in chunks
  // of this many ticks, each judged when it ends (a hold uses at most 2).
  int judge_ticks = 5;
  // Basic training: reward (-1) pressed when the agent begins a wrong action
  // during the utterance or the delay before the imposition (0: never).
  int punish_basic = 0;
};

// An error that ends the run: "teach: <what>".
struct TeachError {
  std::string message;
};

class Teacher {
 public:
  Teacher(Connection& c, const TeachArgs& a) : c_(c), a_(a) {}

  int Run();

 private:
  // ---- protocol
  nlohmann::json Call(const std::string& cmd, const nlohmann::json& args, std::string* payload = nullptr) {
    auto r = c_.Call(cmd, args);
    if (!r.ok()) throw TeachError{cmd + ": " + r.status().message()};
    if (!r->ok) throw TeachError{cmd + ": " + DescribeError(r->error)};
    if (payload) *payload = std::move(r->payload);
    return r->result;
  }
  // Sends audio (11025 Hz mono float); appends the executed actions of the
  // ticks it ran when `executed` is given (the reply carries them).
  void Say(const std::vector<float>& pcm, std::vector<int>* executed) {
    std::string payload(pcm.size() * 4, '\0');
    std::memcpy(payload.data(), pcm.data(), payload.size());
    nlohmann::json args = {{"rate", 11025}, {"channels", 1}, {"format", "f32"}, {"frames", pcm.size()}};
    if (executed) args["executed"] = true;
    Advance(Call2("say", args, payload), executed);
  }
  void Silence(int64_t samples, std::vector<int>* executed) {
    if (samples <= 0) return;
    nlohmann::json args = {{"seconds", static_cast<double>(samples) / kRate}};
    if (executed) args["executed"] = true;
    Advance(Call("silence", args), executed);
  }
  void SilenceTicks(int ticks, std::vector<int>* executed) { Silence(static_cast<int64_t>(ticks) * kHop, executed); }
  nlohmann::json Call2(const std::string& cmd, const nlohmann::json& args, const std::string& payload) {
    auto r = c_.Call(cmd, args, payload);
    if (!r.ok()) throw TeachError{cmd + ": " + r.status().message()};
    if (!r->ok) throw TeachError{cmd + ": " + DescribeError(r->error)};
    return r->result;
  }
  void Advance(const nlohmann::json& r, std::vector<int>* executed) {
    const int64_t first = r.at("first_tick").get<int64_t>();
    const int64_t tick = r.at("tick").get<int64_t>();
    if (executed) {
      const auto& ex = r.at("executed");
      if (static_cast<int64_t>(ex.size()) != tick - first) {
        throw TeachError{"the daemon reported " + std::to_string(ex.size()) + " executed actions for ticks " +
                         std::to_string(first) + ".." + std::to_string(tick - 1)};
      }
      for (const auto& a : ex) executed->push_back(a.get<int>());
    }
    ticks_ += tick - first;
  }
  void Impose(int action, int ticks) { Call("impose", {{"action", action}, {"ticks", ticks}}); }
  void Reward(int value) { Call("reward", {{"value", value}}); }
  void Freeze(bool on) { Call(on ? "freeze" : "unfreeze", nlohmann::json::object()); }
  void Snapshot(const std::string& label);
  void Plot(const std::string& name, double seconds);

  // ---- curriculum
  const std::vector<float>& Audio(const sim::CorpusEntry& e);
  const sim::CorpusEntry& Entry(const std::string& label, const std::string& speaker, int rep);
  // 0..n-1 in the seeded order of the next phase.
  std::vector<size_t> ShuffledOrder(size_t n) {
    std::vector<size_t> order(n);
    for (size_t i = 0; i < n; ++i) order[i] = i;
    sim::SeededShuffle(order, shuffle_state_);
    return order;
  }
  int Delay() {  // 0..3 ticks, seeded
    rng_ = rng_ * 6364136223846793005ULL + 1442695040888963407ULL;
    return static_cast<int>((rng_ >> 33) % 4);
  }
  void BasicEpoch(int epoch);
  void TransferEpoch(int epoch);
  void WaitActionEnd(int max_ticks, std::vector<int>* executed = nullptr);
  nlohmann::json BasicTest(const std::string& plot_prefix);
  std::vector<double> TransferTest(const std::string& plot_prefix);
  int SilenceTest();
  nlohmann::json Extinction();
  void Progress(const std::string& phase, size_t step, size_t steps, double rate, bool done = false);

  Connection& c_;
  const TeachArgs& a_;
  std::vector<sim::CorpusEntry> corpus_;
  std::vector<sim::BasicSkill> basic_;
  std::vector<sim::Composite> composite_;
  std::vector<std::string> speakers_, test_speakers_;
  std::vector<int> train_reps_, test_reps_;
  std::map<std::string, std::vector<float>> audio_;
  uint64_t rng_ = 1;
  uint64_t shuffle_state_ = 1;
  int64_t ticks_ = 0;
  int gap_samples_ = 0;
  bool snapshots_unsupported_ = false;
  std::string snapshot_note_;
  int snapshots_made_ = 0;
  bool tty_ = false;
  int correct_ = 0, tried_ = 0;  // running rate of the current phase (training: agent fired right)
  std::vector<double> basic_epoch_accuracy_;
  std::vector<nlohmann::json> transfer_epochs_;
  int wrong_actions_ = 0;
  const sim::BasicSkill* extinguish_ = nullptr;  // --extinguish's skill (points into basic_)
  int hints_spoken_ = 0, hints_skipped_ = 0;  // this transfer epoch (--hint-wait skips)
  int punished_ = 0;                          // this epoch (--punish-wrong, --punish-basic)
  int assisted_ = 0;                          // this transfer epoch (--assist)
  std::vector<int> held_;                     // --assist: actions held (or run to full length) this trial
  size_t element_from_ = 0;                   // this trial: where the expected action's onset is looked for
  // What Judge does in the current phase: the reward pressed on a wrong onset
  // (0: none) and whether --assist holds the arm.
  int press_ = 0;
  bool assist_now_ = false;
  // --punish-wrong, --punish-basic, --assist: audio and silence go in chunks
  // of --judge-ticks (default 5), so that the punishment (or the held arm)
  // lands within a few ticks of the onset it answers (the reward is credited
  // to the latest action start before it, and the P-tree's credit needs it
  // still in the 30-tick queue). The hold needs chunks of at most 2: an action
  // the agent stops before the chunk ends is not held at all. With 1, every
  // tick is judged, as speech_probe does (docs/experiments.md §2).
  static constexpr int kAssistJudgeTicks = 2;
  int JudgeTicks() const { return assist_now_ ? std::min(kAssistJudgeTicks, a_.judge_ticks) : a_.judge_ticks; }
  // WaitActionEnd in judged chunks when punishing or assisting (a hold
  // imposed meanwhile is waited for as well).
  void WaitActionEndJudged(int max_ticks, std::vector<int>* trial, size_t* seen, int expect, int next);
  // With cut_on_hold (a hint, --assist), the rest of the utterance is not
  // spoken once Judge holds the arm in the action the hint asks for.
  void SayJudged(const std::vector<float>& pcm, std::vector<int>* trial, size_t* seen, int expect, int next,
                 bool cut_on_hold = false);
  void SilenceJudged(int ticks, std::vector<int>* trial, size_t* seen, int expect, int next);
  // Punishes a wrong onset (press_) and, with --assist, holds the arm in an
  // expected action the agent is running; returns whether it began a hold.
  bool Judge(const std::vector<int>& trial, size_t* seen, int expect, int next);
  nlohmann::json trials_ = nlohmann::json::array();  // --trace: the last test's trials
  static nlohmann::json TrialJson(const char* kind, const std::string& label, const std::string& speaker, int rep,
                                  const std::vector<int>& ex) {
    nlohmann::json on = nlohmann::json::array();
    for (const auto& o : sim::Onsets(ex, 0)) on.push_back({o.index, o.action});
    return {{"test", kind}, {"label", label}, {"speaker", speaker}, {"rep", rep}, {"onsets", on}};
  }
};

const std::vector<float>& Teacher::Audio(const sim::CorpusEntry& e) {
  auto it = audio_.find(e.path);
  if (it != audio_.end()) return it->second;
  auto buf = audio::ReadAudioFile(e.path);
  if (!buf.ok()) throw TeachError{buf.status().ToString()};
  return audio_.emplace(e.path, std::move(buf->samples)).first->second;
}

const sim::CorpusEntry& Teacher::Entry(const std::string& label, const std::string& speaker, int rep) {
  const sim::CorpusEntry* e = sim::FindEntry(corpus_, label, speaker, rep);
  if (!e) {
    throw TeachError{"corpus " + a_.corpus + " has no file " + label + "_" + speaker + "_" + std::to_string(rep) +
                     ".wav"};
  }
  return *e;
}

void Teacher::Progress(const std::string& phase, size_t step, size_t steps, double rate, bool done) {
  if (!tty_) return;
  const int width = 30;
  const int fill = steps ? static_cast<int>(width * step / steps) : width;
  std::string bar(static_cast<size_t>(fill), '#');
  bar.resize(width, '.');
  std::fprintf(stderr, "\r%-14s [%s] %4zu/%-4zu correct %5.1f%%  tick %lld ", phase.c_str(), bar.c_str(), step,
               steps, 100.0 * rate, static_cast<long long>(ticks_));
  if (done) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

void Teacher::Snapshot(const std::string& label) {
  if (snapshots_unsupported_) return;
  auto r = c_.Call("snapshot.create", {{"label", label}});
  if (!r.ok()) throw TeachError{"snapshot.create: " + r.status().message()};
  if (!r->ok) {
    if (r->error.code == protocol::WireCode::kUnsupported) {
      snapshots_unsupported_ = true;
      snapshot_note_ = DescribeError(r->error);
      std::fprintf(stderr, "sailctl: teach: snapshots unavailable (%s); going on without them\n",
                   snapshot_note_.c_str());
      return;
    }
    throw TeachError{"snapshot.create: " + DescribeError(r->error)};
  }
  ++snapshots_made_;
}

void Teacher::Plot(const std::string& name, double seconds) {
  if (a_.plot_dir.empty()) return;
  std::string png;
  Call("plot", {{"last", std::clamp(seconds, 0.01, 86400.0)}}, &png);
  if (Status s = WriteFileAtomic(a_.plot_dir + "/" + name + ".png", png); !s.ok()) throw TeachError{s.ToString()};
}

// Basic training: (speaker, train rep, label) shuffled; utterance, 0-3 ticks,
// imposed action for --action-ticks, gap.
void Teacher::BasicEpoch(int epoch) {
  struct Item {
    const sim::CorpusEntry* e;
    int action;
  };
  std::vector<Item> items;
  for (const auto& s : speakers_) {
    for (int rep : train_reps_) {
      for (const auto& b : basic_) items.push_back({&Entry(b.label, s, rep), b.action});
    }
  }
  const std::vector<size_t> order = ShuffledOrder(items.size());
  correct_ = tried_ = 0;
  punished_ = 0;
  press_ = a_.punish_basic;
  assist_now_ = false;
  const std::string phase = "basic " + std::to_string(epoch) + "/" + std::to_string(a_.basic_epochs);
  for (size_t k = 0; k < order.size(); ++k) {
    const Item& it = items[order[k]];
    std::vector<int> ex;
    size_t seen = 0;
    SayJudged(Audio(*it.e), &ex, &seen, it.action, 0);
    const int d = Delay();
    SilenceJudged(d, &ex, &seen, it.action, 0);
    // Training "correct": the agent's own first action before the imposition.
    const int own = sim::FirstOnsetAction(ex, 0);
    ++tried_;
    if (own == it.action) ++correct_;
    Impose(it.action, a_.action_ticks);
    SilenceTicks(a_.action_ticks, nullptr);
    Silence(gap_samples_, nullptr);
    Progress(phase, k + 1, order.size(), tried_ ? static_cast<double>(correct_) / tried_ : 0);
  }
  Progress(phase, order.size(), order.size(), tried_ ? static_cast<double>(correct_) / tried_ : 0, true);
}

// Silence until the action running (or starting within max_ticks) ends: one
// request (`silence` "until": "idle") that the daemon cuts short at the first
// idle tick after a moving one.
void Teacher::WaitActionEnd(int max_ticks, std::vector<int>* executed) {
  if (max_ticks <= 0) return;
  const double seconds = static_cast<double>(max_ticks) * kHop / kRate;
  nlohmann::json args = {{"seconds", seconds}, {"until", "idle"}};
  if (executed) args["executed"] = true;
  Advance(Call("silence", args), executed);
}

bool Teacher::Judge(const std::vector<int>& trial, size_t* seen, int expect, int next) {
  const bool wrong =
      sim::HasWrongOnset(trial, *seen, expect, sim::ExemptNext(trial, element_from_, expect, next, a_.punish_skip));
  bool hold = false;
  if (assist_now_ && expect > 0) {
    const size_t at = sim::FindAssistOnset(trial, *seen, expect, next, held_);
    if (at != sim::kNoOnset) {
      // The agent is still running the action it began at `at`; the teacher
      // holds the arm for the rest of --action-ticks (an action it already
      // ran that long counts as held).
      const int ran = static_cast<int>(trial.size() - at);
      held_.push_back(trial[at]);
      if (ran < a_.action_ticks) {
        Impose(trial[at], a_.action_ticks - ran);
        ++assisted_;
        hold = true;
      }
    }
  }
  *seen = trial.size();
  if (wrong && press_ != 0) {
    Reward(press_);
    ++punished_;
  }
  return hold;
}

void Teacher::SayJudged(const std::vector<float>& pcm, std::vector<int>* trial, size_t* seen, int expect,
                        int next, bool cut_on_hold) {
  if (press_ == 0 && !assist_now_) {
    Say(pcm, trial);
    return;
  }
  const size_t chunk = static_cast<size_t>(JudgeTicks()) * kHop;
  for (size_t off = 0; off < pcm.size(); off += chunk) {
    const size_t n = std::min(chunk, pcm.size() - off);
    Say(std::vector<float>(pcm.begin() + static_cast<std::ptrdiff_t>(off),
                           pcm.begin() + static_cast<std::ptrdiff_t>(off + n)),
        trial);
    // The teacher stops speaking once it holds the arm: the rest of the hint
    // would sound while the arm is held, and the word's first frames (shared
    // by every word) would learn the held action (docs/agent.md "Session 7").
    if (Judge(*trial, seen, expect, next) && cut_on_hold) return;
  }
}

void Teacher::SilenceJudged(int ticks, std::vector<int>* trial, size_t* seen, int expect, int next) {
  if (press_ == 0 && !assist_now_) {
    SilenceTicks(ticks, trial);
    return;
  }
  for (int t = 0; t < ticks; t += JudgeTicks()) {
    SilenceTicks(std::min(JudgeTicks(), ticks - t), trial);
    Judge(*trial, seen, expect, next);
  }
}

void Teacher::WaitActionEndJudged(int max_ticks, std::vector<int>* trial, size_t* seen, int expect, int next) {
  if (press_ == 0 && !assist_now_) {
    WaitActionEnd(max_ticks, trial);
    return;
  }
  bool moving = false;
  for (int t = 0; t < max_ticks; t += JudgeTicks()) {
    const size_t before = trial->size();
    SilenceTicks(std::min(JudgeTicks(), max_ticks - t), trial);
    Judge(*trial, seen, expect, next);
    for (size_t i = before; i < trial->size(); ++i) {
      if ((*trial)[i] != 0) {
        moving = true;
      } else if (moving) {
        return;  // the first idle tick after a moving one, as WaitActionEnd
      }
    }
  }
}

void Teacher::TransferEpoch(int epoch) {
  struct Item {
    const sim::Composite* c;
    std::string speaker;
    int rep;
  };
  std::vector<Item> items;
  for (const auto& s : speakers_) {
    for (int rep : train_reps_) {
      for (const auto& c : composite_) items.push_back({&c, s, rep});
    }
  }
  const std::vector<size_t> order = ShuffledOrder(items.size());
  correct_ = tried_ = 0;
  hints_spoken_ = hints_skipped_ = punished_ = assisted_ = 0;
  press_ = a_.punish_wrong;
  assist_now_ = a_.assist;
  const std::string phase = "transfer " + std::to_string(epoch) + "/" + std::to_string(a_.transfer_epochs);
  const int wait = static_cast<int>(std::lround(a_.gap / kTickSeconds));
  for (size_t k = 0; k < order.size(); ++k) {
    const Item& it = items[order[k]];
    const std::vector<int>& chain = it.c->chain;
    auto next_of = [&](size_t i) { return i + 1 < chain.size() ? chain[i + 1] : 0; };
    std::vector<int> ex;
    size_t seen = 0;
    held_.clear();
    element_from_ = 0;
    SayJudged(Audio(Entry(it.c->label, it.speaker, it.rep)), &ex, &seen, chain.front(), next_of(0));
    // The paper keeps consecutive commands "well separated" (its footnote
    // 2): a hint spoken with no pause after the command is, in the 30-frame
    // context, a different sound from the word the agent learned, and it
    // elicits nothing (docs/experiments.md "The teacher").
    SilenceJudged(static_cast<int>(std::lround(a_.hint_pause / kTickSeconds)), &ex, &seen, chain.front(),
                  next_of(0));
    // No imposed action: each hint as soon as the previous action ends.
    // --hint-wait (the paper's Step 2, items 2 and 4: "at the end of action
    // one, do not speak 'two'"): a hint whose action the agent has begun on
    // its own since the previous action began (during the command, or right
    // after the previous action; it may be over already), or begins within
    // the wait, is not spoken.
    std::vector<int> trial = ex;
    const int hint_wait = static_cast<int>(std::lround(a_.hint_wait / kTickSeconds));
    for (size_t i = 0; i < it.c->hints.size(); ++i) {
      const int want = chain[i];
      if (hint_wait > 0) {
        bool began = sim::FindOnset(trial, element_from_, want) != sim::kNoOnset;
        for (int t = 0; t < hint_wait && !began; ++t) {
          SilenceTicks(1, &trial);
          Judge(trial, &seen, want, next_of(i));
          began = sim::FindOnset(trial, element_from_, want) != sim::kNoOnset;
        }
        if (began) {
          ++hints_skipped_;
          if (trial.back() == want) WaitActionEndJudged(wait, &trial, &seen, want, next_of(i));
          Judge(trial, &seen, want, next_of(i));
          const size_t at = sim::FindOnset(trial, element_from_, want);
          element_from_ = at + 1;
          continue;
        }
      }
      ++hints_spoken_;
      SayJudged(Audio(Entry(it.c->hints[i], it.speaker, it.rep)), &trial, &seen, want, next_of(i), true);
      // An action begun and ended during the hint is over: waiting for the
      // end of one would wait out the whole gap.
      const size_t began_at = sim::FindOnset(trial, element_from_, want);
      if (began_at == sim::kNoOnset || trial.back() == want) WaitActionEndJudged(wait, &trial, &seen, want, next_of(i));
      Judge(trial, &seen, want, next_of(i));
      const size_t at = sim::FindOnset(trial, element_from_, want);
      element_from_ = at != sim::kNoOnset ? at + 1 : trial.size();
    }
    ++tried_;
    if (sim::FirstOnsetAction(ex, 0) == it.c->chain.front()) ++correct_;
    if (a_.punish_wrong != 0) {
      // After the chain every onset is wrong. The remainder of a hop keeps
      // the stream's phase the same as the unjudged gap's.
      SilenceJudged(static_cast<int>(gap_samples_ / kHop), &trial, &seen, 0, 0);
      Silence(gap_samples_ % kHop, &trial);
    } else {
      Silence(gap_samples_, nullptr);
    }
    Progress(phase, k + 1, order.size(), static_cast<double>(correct_) / tried_);
  }
  Progress(phase, order.size(), order.size(), tried_ ? static_cast<double>(correct_) / tried_ : 0, true);
}

std::vector<std::string> Concat(const std::vector<std::string>& a, const std::vector<std::string>& b) {
  std::vector<std::string> out = a;
  out.insert(out.end(), b.begin(), b.end());
  return out;
}

nlohmann::json Teacher::BasicTest(const std::string& plot_prefix) {
  Freeze(true);
  trials_ = nlohmann::json::array();
  const auto speakers = test_speakers_.empty() ? speakers_ : test_speakers_;
  std::map<std::string, std::pair<int, int>> per;  // label -> (correct, tried)
  int correct = 0, tried = 0, wrong = 0, correct_after = 0;
  std::set<std::string> plotted;
  for (const auto& s : speakers) {
    for (int rep : test_reps_) {
      for (const auto& b : basic_) {
        std::vector<int> ex;
        Say(Audio(Entry(b.label, s, rep)), &ex);
        const size_t utterance_ticks = ex.size();
        Silence(gap_samples_, &ex);
        const int got = sim::FirstOnsetAction(ex, 0);
        // Diagnostic: the first action starting in the last utterance tick or
        // later (what the agent answered, ignoring fires during the word).
        if (utterance_ticks > 0) {
          const std::span<const int> tail(ex.data() + utterance_ticks - 1, ex.size() - utterance_ticks + 1);
          if (sim::FirstOnsetAction(tail, utterance_ticks >= 2 ? ex[utterance_ticks - 2] : 0) == b.action) {
            ++correct_after;
          }
        }
        trials_.push_back(TrialJson("basic", b.label, s, rep, ex));
        auto& [c, n] = per[b.label];
        ++n;
        ++tried;
        if (got == b.action) {
          ++c;
          ++correct;
        } else if (got != 0) {
          ++wrong;
        }
        if (!plot_prefix.empty() && plotted.insert(b.label).second) {
          Plot(plot_prefix + "-" + b.label, static_cast<double>(ex.size()) * kTickSeconds + 0.5);
        }
        Progress("basic test", static_cast<size_t>(tried), speakers.size() * test_reps_.size() * basic_.size(),
                 static_cast<double>(correct) / tried);
      }
    }
  }
  Progress("basic test", static_cast<size_t>(tried), static_cast<size_t>(tried),
           tried ? static_cast<double>(correct) / tried : 0, true);
  Freeze(false);
  nlohmann::json per_label = nlohmann::json::object();
  for (const auto& [l, cn] : per) per_label[l] = cn.second ? static_cast<double>(cn.first) / cn.second : 0.0;
  wrong_actions_ = wrong;
  return {{"accuracy", tried ? static_cast<double>(correct) / tried : 0.0},
          {"per_label", per_label},
          {"trials", tried},
          {"wrong_actions", wrong},
          {"accuracy_after_utterance", tried ? static_cast<double>(correct_after) / tried : 0.0}};
}

std::vector<double> Teacher::TransferTest(const std::string& plot_prefix) {
  Freeze(true);
  if (!composite_.empty()) {
    // Keep the basic test's trials only until the first transfer test.
    nlohmann::json kept = nlohmann::json::array();
    for (auto& t : trials_) {
      if (t["test"] == "basic") kept.push_back(t);
    }
    trials_ = kept;
  }
  const auto speakers = test_speakers_.empty() ? speakers_ : test_speakers_;
  size_t longest = 0;
  for (const auto& c : composite_) longest = std::max(longest, c.chain.size());
  std::vector<int> holds(longest, 0);
  int tried = 0;
  bool plotted = false;
  const size_t total = speakers.size() * test_reps_.size() * composite_.size();
  for (const auto& s : speakers) {
    for (int rep : test_reps_) {
      for (const auto& c : composite_) {
        std::vector<int> ex;
        Say(Audio(Entry(c.label, s, rep)), &ex);
        Silence(gap_samples_, &ex);
        const int prefix = sim::ChainPrefix(sim::ActionSequence(ex, 0), c.chain);
        trials_.push_back(TrialJson("transfer", c.label, s, rep, ex));
        for (int i = 0; i < prefix; ++i) ++holds[static_cast<size_t>(i)];
        ++tried;
        if (!plot_prefix.empty() && !plotted) {
          Plot(plot_prefix, static_cast<double>(ex.size()) * kTickSeconds + 0.5);
          plotted = true;
        }
        Progress("transfer test", static_cast<size_t>(tried), total,
                 holds.empty() ? 0 : static_cast<double>(holds.back()) / tried);
      }
    }
  }
  Progress("transfer test", total, total, tried && !holds.empty() ? static_cast<double>(holds.back()) / tried : 0,
           true);
  Freeze(false);
  std::vector<double> cr;
  for (int h : holds) cr.push_back(tried ? static_cast<double>(h) / tried : 0.0);
  return cr;
}

// Extinction trials (learning on): the command alone; when the agent acts,
// the teacher presses the reward sensor once, 5 ticks after the action's
// onset (as in the agent-level test, tests/agent/extinction_test.cc), unless
// the reward is 0 (persistent zero reward: no press at all). Stops after
// --extinction-quiet trials in a row without an action; trials_to_stop is
// the first of them (null if it never stopped within --extinction-trials).
nlohmann::json Teacher::Extinction() {
  const sim::BasicSkill* skill = extinguish_;
  struct Item {
    std::string speaker;
    int rep;
  };
  std::vector<Item> items;
  for (const auto& sp : speakers_) {
    for (int rep : train_reps_) items.push_back({sp, rep});
  }
  const std::vector<size_t> order = ShuffledOrder(items.size());
  constexpr int kPressAfter = 5;  // ticks after the onset
  const int gap_ticks = static_cast<int>(gap_samples_ / kHop);
  nlohmann::json acted_per_trial = nlohmann::json::array();
  int run = 0, acted_total = 0, punished = 0, own_action = 0;
  nlohmann::json trials_to_stop = nullptr;
  for (int t = 1; t <= a_.extinction_trials; ++t) {
    const Item& it = items[order[static_cast<size_t>(t - 1) % order.size()]];
    std::vector<int> ex;
    Say(Audio(Entry(skill->label, it.speaker, it.rep)), &ex);
    bool pressed = false;
    // Through the gap in steps of at most 5 ticks while an onset may still
    // come, so that the press lands exactly 5 ticks after it (a reward applies
    // at the next tick); then the rest of the gap in one request.
    for (int left = gap_ticks; left > 0;) {
      int step = left;
      if (!pressed && a_.extinction_reward != 0) {
        const auto on = sim::Onsets(ex, 0);
        const size_t since = on.empty() ? 0 : ex.size() - on.front().index;
        if (!on.empty() && since >= static_cast<size_t>(kPressAfter)) {
          Reward(a_.extinction_reward);
          pressed = true;
          ++punished;
          continue;
        }
        step = std::min(left, kPressAfter - static_cast<int>(since));
      }
      SilenceTicks(step, &ex);
      left -= step;
    }
    const auto on = sim::Onsets(ex, 0);
    const bool acted = !on.empty();
    if (acted && on.front().action == skill->action) ++own_action;
    acted_per_trial.push_back(acted);
    acted_total += acted ? 1 : 0;
    run = acted ? 0 : run + 1;
    Progress("extinction", static_cast<size_t>(t), static_cast<size_t>(a_.extinction_trials),
             static_cast<double>(acted_total) / t);
    if (run == a_.extinction_quiet) {
      trials_to_stop = t - a_.extinction_quiet + 1;
      break;
    }
  }
  Progress("extinction", acted_per_trial.size(), acted_per_trial.size(),
           acted_per_trial.empty() ? 0 : static_cast<double>(acted_total) / static_cast<double>(acted_per_trial.size()),
           true);
  return {{"label", skill->label},
          {"reward", a_.extinction_reward},
          {"trials", acted_per_trial.size()},
          {"acted", acted_total},
          {"acted_with_its_action", own_action},
          {"punished", punished},
          {"quiet", a_.extinction_quiet},
          {"trials_to_stop", trials_to_stop},
          {"acted_per_trial", acted_per_trial}};
}

// Frozen silence: every action onset in it is a false fire.
int Teacher::SilenceTest() {
  if (a_.silence_test <= 0) return 0;
  Freeze(true);
  std::vector<int> ex;
  const int64_t total = static_cast<int64_t>(std::lround(a_.silence_test * kRate));
  // Chunks of 10 s keep each telemetry reply small.
  for (int64_t done = 0; done < total;) {
    const int64_t n = std::min<int64_t>(total - done, static_cast<int64_t>(10 * kRate));
    Silence(n, &ex);
    done += n;
  }
  Freeze(false);
  return static_cast<int>(sim::Onsets(ex, 0).size());
}

int Teacher::Run() {
  tty_ = !a_.no_progress && isatty(STDERR_FILENO);
  rng_ = a_.seed * 0x9E3779B97F4A7C15ULL + 1;
  shuffle_state_ = a_.seed;
  if (c_.greeting().clock != "stepped") {
    throw TeachError{"the daemon runs the " + c_.greeting().clock +
                     " clock; teach needs `saild --clock stepped` (time must advance only by the teacher's audio)"};
  }
  auto corpus = sim::ScanCorpus(a_.corpus);
  if (!corpus.ok()) throw TeachError{corpus.status().message()};
  corpus_ = std::move(*corpus);
  auto basic = sim::ParseBasicSpec(a_.basic, c_.greeting().effectors);
  if (!basic.ok()) throw TeachError{basic.status().message()};
  basic_ = std::move(*basic);
  if (!a_.composite.empty()) {
    auto comp = sim::ParseCompositeSpec(a_.composite, basic_);
    if (!comp.ok()) throw TeachError{comp.status().message()};
    composite_ = std::move(*comp);
  }
  if (!a_.extinguish.empty()) {
    const auto it = std::find_if(basic_.begin(), basic_.end(), [&](const auto& b) { return b.label == a_.extinguish; });
    if (it == basic_.end()) throw TeachError{"--extinguish " + a_.extinguish + " is not a --basic label"};
    extinguish_ = &*it;
    if (a_.extinction_reward != 0 && a_.extinction_reward != -1) {
      throw TeachError{"--extinction-reward must be -1 (punish) or 0 (no reward), not " +
                       std::to_string(a_.extinction_reward)};
    }
  }
  auto tr = sim::ParseIntList(a_.train_reps);
  if (!tr.ok() || tr->empty()) throw TeachError{"--train-reps: " + (tr.ok() ? "empty" : tr.status().message())};
  train_reps_ = *tr;
  test_speakers_ = sim::ParseStringList(a_.test_speakers);
  speakers_ = sim::ParseStringList(a_.speakers);
  std::set<std::string> all_speakers;
  std::set<int> all_reps;
  for (const auto& e : corpus_) {
    all_speakers.insert(e.speaker);
    all_reps.insert(e.rep);
  }
  if (speakers_.empty()) {
    for (const auto& s : all_speakers) {
      if (std::find(test_speakers_.begin(), test_speakers_.end(), s) == test_speakers_.end()) speakers_.push_back(s);
    }
  }
  if (speakers_.empty()) throw TeachError{"no training speaker (all are --test-speakers?)"};
  if (a_.test_reps.empty()) {
    for (int r : all_reps) {
      if (std::find(train_reps_.begin(), train_reps_.end(), r) == train_reps_.end()) test_reps_.push_back(r);
    }
  } else {
    auto te = sim::ParseIntList(a_.test_reps);
    if (!te.ok()) throw TeachError{"--test-reps: " + te.status().message()};
    test_reps_ = *te;
  }
  if (test_reps_.empty()) throw TeachError{"no test repetition: give --test-reps (the corpus has no rep beyond --train-reps)"};
  // Check every file the curriculum needs before the first tick.
  for (const auto& s : Concat(speakers_, test_speakers_)) {
    const bool test_only = std::find(test_speakers_.begin(), test_speakers_.end(), s) != test_speakers_.end();
    std::vector<int> reps = test_only ? std::vector<int>{} : train_reps_;
    if (test_only || test_speakers_.empty()) reps.insert(reps.end(), test_reps_.begin(), test_reps_.end());
    for (int rep : reps) {
      for (const auto& b : basic_) Entry(b.label, s, rep);
      for (const auto& c : composite_) Entry(c.label, s, rep);
    }
  }
  gap_samples_ = static_cast<int>(std::lround(a_.gap * kRate));
  if (!a_.plot_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(a_.plot_dir, ec);
    if (ec) throw TeachError{"--plot-dir " + a_.plot_dir + ": " + ec.message()};
  }

  const auto t0 = std::chrono::steady_clock::now();
  nlohmann::json basic_result;
  nlohmann::json basic_epochs = nlohmann::json::array();
  for (int e = 1; e <= a_.basic_epochs; ++e) {
    BasicEpoch(e);
    const bool last = e == a_.basic_epochs;
    const int punished = punished_;  // this basic epoch's presses, before the test
    basic_result = BasicTest(last ? "basic-test" : "");
    basic_epochs.push_back({{"epoch", e}, {"accuracy", basic_result["accuracy"]}, {"punished", punished}});
    Snapshot("basic-" + std::to_string(e));
  }
  if (a_.basic_epochs == 0) basic_result = BasicTest("basic-test");
  const int silence_fires = SilenceTest();
  basic_result["false_fires"] = silence_fires + basic_result["wrong_actions"].get<int>();
  basic_result["silence_fires"] = silence_fires;
  basic_result["silence_seconds"] = a_.silence_test;
  basic_result["epochs"] = basic_epochs;

  nlohmann::json out;
  out["basic"] = basic_result;
  std::vector<sim::RateSeries> series;
  if (!composite_.empty()) {
    nlohmann::json epochs = nlohmann::json::array();
    for (int e = 1; e <= a_.transfer_epochs; ++e) {
      TransferEpoch(e);
      const auto cr = TransferTest(e == a_.transfer_epochs ? "transfer-test" : "");
      epochs.push_back({{"epoch", e}, {"cr", cr}, {"hints_spoken", hints_spoken_}, {"hints_skipped", hints_skipped_},
                      {"punished", punished_}, {"assisted", assisted_}});
      if (series.size() < cr.size()) {
        for (size_t i = series.size(); i < cr.size(); ++i) series.push_back({"C.R." + std::to_string(i + 1), {}});
      }
      for (size_t i = 0; i < cr.size(); ++i) series[i].rates.push_back(cr[i]);
      Snapshot("transfer-" + std::to_string(e));
    }
    out["transfer"] = {{"epochs", epochs}};
  }
  if (!a_.extinguish.empty()) {
    out["extinction"] = Extinction();
    Snapshot("extinction");
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out["ticks"] = ticks_;
  out["wall_seconds"] = wall;
  out["realtime_factor"] = wall > 0 ? static_cast<double>(ticks_) * kTickSeconds / wall : 0.0;
  out["snapshots"] = snapshots_unsupported_ ? nlohmann::json(snapshot_note_) : nlohmann::json(snapshots_made_);
  out["speakers"] = speakers_;
  if (!test_speakers_.empty()) out["test_speakers"] = test_speakers_;
  out["seed"] = a_.seed;
  if (a_.trace) out["trials"] = trials_;

  if (!a_.plot_dir.empty()) {
    std::vector<double> b;
    for (const auto& e : basic_epochs) b.push_back(e["accuracy"].get<double>());
    std::vector<sim::RateSeries> all = {{"basic accuracy", b}};
    all.insert(all.end(), series.begin(), series.end());
    auto png = sim::DrawRatesPng("correct rate per epoch: basic accuracy per basic epoch, C.R.i per transfer epoch", all, 900, 500);
    if (!png.ok()) throw TeachError{png.status().ToString()};
    if (Status s = WriteFileAtomic(a_.plot_dir + "/rates.png", *png); !s.ok()) throw TeachError{s.ToString()};
  }

  if (a_.json) return PrintJson(out);
  std::printf("basic accuracy %.3f (%d trials), false fires %d (%d in %.0f s of silence)\n",
              basic_result["accuracy"].get<double>(), basic_result["trials"].get<int>(),
              basic_result["false_fires"].get<int>(), silence_fires, a_.silence_test);
  for (const auto& [l, v] : basic_result["per_label"].items()) std::printf("  %-8s %.3f\n", l.c_str(), v.get<double>());
  if (out.contains("transfer")) {
    for (const auto& e : out["transfer"]["epochs"]) {
      std::printf("transfer epoch %3d  C.R.", e["epoch"].get<int>());
      for (const auto& v : e["cr"]) std::printf(" %.3f", v.get<double>());
      std::printf("\n");
    }
  }
  if (out.contains("extinction")) {
    const auto& x = out["extinction"];
    std::printf("extinction of %s (reward %d): ", x["label"].get<std::string>().c_str(), x["reward"].get<int>());
    if (x["trials_to_stop"].is_null()) {
      std::printf("still acting after %d trials", x["trials"].get<int>());
    } else {
      std::printf("stopped at trial %d", x["trials_to_stop"].get<int>());
    }
    std::printf(" (%d trials acted, %d punished)\n", x["acted"].get<int>(), x["punished"].get<int>());
  }
  std::printf("%lld ticks in %.1f s: %.1fx real time\n", static_cast<long long>(ticks_), wall,
              out["realtime_factor"].get<double>());
  return kExitOk;
}

}  // namespace

void RegisterTeachCommand(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<TeachArgs>();
  CLI::App* cmd = app.add_subcommand("teach", "the AudioTeacher: teach basic skills and task transfer from a corpus");
  cmd->add_option("--corpus", a->corpus, "corpus directory of LABEL_SPEAKER_REP audio files")->required();
  cmd->add_option("--basic", a->basic, "basic skills LABEL=ACTION,... (e.g. one=1,two=2)")->required();
  cmd->add_option("--composite", a->composite, "composite commands LABEL=LABEL+LABEL+... (e.g. start=one+two)");
  cmd->add_option("--speakers", a->speakers, "training speakers (default: all but --test-speakers)");
  cmd->add_option("--test-speakers", a->test_speakers, "speakers heard only in tests (default: none)");
  cmd->add_option("--train-reps", a->train_reps, "repetitions to train on (default 0,1,2)");
  cmd->add_option("--test-reps", a->test_reps, "repetitions to test on (default: all others)");
  cmd->add_option("--basic-epochs", a->basic_epochs, "basic epochs (default 1)")->check(CLI::Range(0, 1000));
  cmd->add_option("--transfer-epochs", a->transfer_epochs, "transfer epochs (default 1; only with --composite)")->check(CLI::Range(0, 1000));
  cmd->add_option("--hint-pause", a->hint_pause,
                  "seconds of silence between a composite command and its first hint (default 0.3)")
      ->check(CLI::Range(0.0, 10.0));
  cmd->add_option("--hint-wait", a->hint_wait,
                  "transfer training: a hint whose action the agent begins on its own within this many seconds is "
                  "not spoken (the paper's Step 2; default 0: always speak it)")
      ->check(CLI::Range(0.0, 10.0));
  cmd->add_option("--punish-wrong", a->punish_wrong,
                  "transfer training: press this reward (-1) when the agent begins an action that is neither the "
                  "chain's next nor the one after it (default 0: never)")
      ->check(CLI::Range(-1, 0));
  cmd->add_flag("--punish-skip", a->punish_skip,
               "with --punish-wrong: the action after the expected one is punished too while the expected one has "
               "not begun (it skips it)");
  cmd->add_flag("--assist", a->assist,
               "transfer training: when the agent begins the expected action (or, after it, the next one) on its "
               "own, hold the arm in it for the rest of --action-ticks (once per action and trial); a hint being "
               "spoken then is cut short");
  cmd->add_option("--judge-ticks", a->judge_ticks,
                  "with --punish-wrong, --punish-basic or --assist: send audio and silence in chunks of this many "
                  "ticks and judge each (a hold uses at most 2; default 5)")
      ->check(CLI::Range(1, 100));
  cmd->add_option("--punish-basic", a->punish_basic,
                  "basic training: press this reward (-1) when the agent begins a wrong action during the utterance "
                  "or the delay before the imposed action (default 0: never)")
      ->check(CLI::Range(-1, 0));
  cmd->add_option("--gap", a->gap, "seconds of silence after each trial (default 3.5)")->check(CLI::Range(0.5, 60.0));
  cmd->add_option("--action-ticks", a->action_ticks, "ticks an imposed action is held (default 20)")
      ->check(CLI::Range(1, 10000));
  cmd->add_option("--seed", a->seed, "seed of the trial order and delays (default 1)");
  cmd->add_option("--silence-test", a->silence_test,
                  "seconds of frozen silence in which any action is a false fire (default 30)")
      ->check(CLI::Range(0.0, 3600.0));
  cmd->add_option("--extinguish", a->extinguish,
                  "after the other phases, play this basic label alone until the agent stops acting on it");
  cmd->add_option("--extinction-reward", a->extinction_reward,
                  "-1: press the punishment 5 ticks into each action (default); 0: never any reward");
  cmd->add_option("--extinction-trials", a->extinction_trials, "the most extinction trials (default 40)")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--extinction-quiet", a->extinction_quiet,
                  "stopped = this many trials in a row without an action (default 3)")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--plot-dir", a->plot_dir, "write PNG figures here (test timelines, rates per epoch)");
  cmd->add_flag("--no-progress", a->no_progress, "no progress bar on stderr");
  cmd->add_flag("--trace", a->trace,
                "JSON gets \"trials\": each trial of the last basic and transfer tests with its action onsets "
                "[tick offset, action]");
  cmd->add_flag("--json", a->json, "print the result as one JSON object");
  cmd->callback([&ctx, a] {
    ctx.exit_code = WithConnection(ctx, "teach", [&](Connection& c) {
      Teacher t(c, *a);
      try {
        return t.Run();
      } catch (const TeachError& e) {
        std::string m = e.message;
        for (char& ch : m) {
          if (ch == '\n') ch = ' ';
        }
        return Fail("teach: " + m);
      }
    });
  });
}

}  // namespace sail::client
