// speech_probe: the basic-skill curriculum of `sailctl teach` run in process on
// engine::Agent (no daemon), with every tick's telemetry written as CSV. It is
// the analysis tool behind docs/agent.md "Speech": it shows when, in a test
// utterance, each tree proposes and what attention sees, which the daemon's
// correct rates alone cannot.
//
//   speech_probe --corpus DIR --basic one=1,two=2 --train-reps 0,1,2 --test-reps 3,4,5
//                [--speakers a,b] [--epochs 1] [--csv ticks.csv] [--param name=value ...]
//
// Curriculum (as client/cmd_teach.cc): train: utterance, 0-3 ticks (seeded),
// the action imposed for --action-ticks, then --gap seconds of silence; test
// (frozen): utterance then --gap of silence, scored by the first onset; then
// --silence-test seconds of frozen silence, every onset a false fire. With
// --composite, transfer epochs as cmd_teach's (--hint-pause, --hint-wait in
// ticks, --punish-wrong, --assist; --punish-basic for the basic phase). The
// order and delays are seeded differently from cmd_teach's, so figures agree
// in distribution, not run by run.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "audio/audio_file.h"
#include "engine/agent/agent.h"
#include "engine/agent/params.h"
#include "sim/teacher.h"

namespace {

using sail::engine::kHopSamples;
using sail::engine::kSampleRate;

struct Probe {
  std::unique_ptr<sail::engine::Agent> agent;
  std::ofstream csv;
  std::string phase;
  std::string label;
  int trial = 0;
  std::vector<int> executed;
  // Transfer training with --punish-wrong: the action the teacher expects
  // next (0: none), and the reward given on the tick after the agent begins
  // any other action.
  int expect = -1;       // -1: punish nothing
  int expect_next = 0;   // the action after it (an early start of it is not punished)
  int punish = 0;
  int pending_reward = 0;
  int last_executed = 0;
  int punished = 0;
  // --punish-skip (as sailctl teach), and where the current chain element's
  // onset is looked for in trial_exec.
  bool punish_skip = false;
  size_t elem_from = 0;
  // --assist: when the agent begins the expected action on its own, the
  // teacher holds the arm for the rest of --action-ticks.
  int assist_ticks = 0;
  int assist_left = 0;
  int assist_action = 0;
  std::vector<int> held;  // actions held this trial (once per action and trial, as cmd_teach)
  int assisted = 0;
  std::vector<int> trial_exec;  // every executed action of the current transfer trial
  // A hint is being spoken; once a hold begins during it, the rest of the
  // hint is not spoken (hint_cut), as cmd_teach's SayJudged.
  bool in_hint = false;
  bool hint_cut = false;

  void Tick(const float* samples, int imposed) {
    if (imposed == 0 && assist_left > 0 && expect > 0) {
      imposed = assist_action;
      --assist_left;
    } else if (imposed != 0) {
      assist_left = 0;
    }
    sail::engine::TickInput in;
    in.audio = std::span<const float>(samples, kHopSamples);
    in.imposed_action = imposed;
    in.reward = pending_reward;
    pending_reward = 0;
    sail::engine::TickTelemetry t;
    sail::Status s = agent->Tick(in, &t);
    if (!s.ok()) {
      std::fprintf(stderr, "speech_probe: tick: %s\n", s.ToString().c_str());
      std::exit(1);
    }
    executed.push_back(t.executed_action);
    trial_exec.push_back(t.executed_action);
    const int pair[2] = {last_executed, t.executed_action};
    if (punish != 0 && expect >= 0 &&
        sail::sim::HasWrongOnset(pair, 1, expect,
                                 sail::sim::ExemptNext(trial_exec, elem_from, expect, expect_next, punish_skip))) {
      pending_reward = punish;
      ++punished;
    }
    if (assist_ticks > 0 && expect > 0 && imposed == 0 &&
        sail::sim::FindAssistOnset(trial_exec, trial_exec.size() - 1, expect, expect_next, held) !=
            sail::sim::kNoOnset) {
      assist_left = assist_ticks - 1;
      assist_action = t.executed_action;
      held.push_back(t.executed_action);
      ++assisted;
      if (in_hint) hint_cut = true;
    }
    last_executed = t.executed_action;
    if (csv.is_open()) {
      csv << t.tick << ',' << phase << ',' << label << ',' << trial << ',' << t.energy << ',' << t.imposed_action
          << ',' << t.executed_action << ',' << t.proposed_action << ',' << t.winner_tree << ',' << t.r_action << ','
          << t.r_confidence << ',' << t.p_action << ',' << t.p_confidence << ',' << t.l2_value << ','
          << (t.gated ? 1 : 0) << ',' << t.attention << ',' << t.eligibility_audio << ',' << t.eligibility_action
          << ',' << t.r_value << ',' << t.r_strength << ',' << t.p_value << ',' << t.p_strength << ',' << t.l1_prototype
          << '\n';
    }
  }
  // The samples form one stream, as the daemon's `say` and `silence` do: an
  // utterance's last partial hop is completed by what comes next, and the gap
  // is gap·rate samples, so utterances start at varying hop phases. With
  // --aligned (continuous = false; the probe's behaviour until session 6)
  // every utterance starts on a hop boundary and its last hop is zero-padded,
  // so each replay of a training utterance gives bit-identical frames, which
  // the daemon never does (docs/agent.md "Session 6").
  bool continuous = true;
  std::vector<float> carry;  // samples of a partial hop (continuous only)
  void Push(const float* samples, size_t n, int imposed) {
    for (size_t i = 0; i < n; ++i) {
      carry.push_back(samples[i]);
      if (carry.size() == static_cast<size_t>(kHopSamples)) {
        Tick(carry.data(), imposed);
        carry.clear();
        if (hint_cut) return;
      }
    }
  }
  void Say(const std::vector<float>& pcm) {
    if (continuous) {
      Push(pcm.data(), pcm.size(), 0);
      return;
    }
    std::vector<float> hop(kHopSamples, 0.0f);
    for (size_t i = 0; i < pcm.size(); i += kHopSamples) {
      std::fill(hop.begin(), hop.end(), 0.0f);
      for (size_t j = 0; j < static_cast<size_t>(kHopSamples) && i + j < pcm.size(); ++j) hop[j] = pcm[i + j];
      Tick(hop.data(), 0);
      if (hint_cut) return;
    }
  }
  void Silence(int ticks, int imposed = 0) {
    std::vector<float> hop(kHopSamples, 0.0f);
    if (continuous) {
      for (int i = 0; i < ticks; ++i) Push(hop.data(), hop.size(), imposed);
      return;
    }
    for (int i = 0; i < ticks; ++i) Tick(hop.data(), imposed);
  }
  // The gap after a trial: `seconds` of silence (as samples when continuous).
  void Gap(double seconds) {
    if (!continuous) {
      Silence(static_cast<int>(seconds * kSampleRate / kHopSamples));
      return;
    }
    const std::vector<float> zeros(static_cast<size_t>(std::lround(seconds * kSampleRate)), 0.0f);
    Push(zeros.data(), zeros.size(), 0);
  }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"speech_probe: the basic-skill curriculum in process, per-tick CSV"};
  std::string composite_spec;
  int transfer_epochs = 0;
  double hint_pause = 0;
  int hint_wait = 0;
  int hints_skipped = 0;
  int punish_wrong = 0;
  bool assist = false;
  bool punish_skip = false;
  int punish_basic = 0;
  bool probe_aligned = false;
  std::string corpus_dir, basic_spec, train_list = "0,1,2", test_list = "3,4,5", speakers_list, csv_path;
  std::vector<std::string> params, ablate;
  int epochs = 1, action_ticks = 20;
  double gap = 3.5, silence_test = 30;
  uint64_t seed = 1;
  app.add_option("--corpus", corpus_dir)->required();
  app.add_option("--basic", basic_spec)->required();
  app.add_option("--composite", composite_spec);
  app.add_option("--transfer-epochs", transfer_epochs);
  app.add_option("--hint-pause", hint_pause, "seconds of silence between the composite command and its first hint");
  app.add_option("--hint-wait", hint_wait,
                 "ticks the teacher waits for the agent to begin a hint's action on its own before speaking the hint "
                 "(0: always speak it)");
  app.add_option("--punish-wrong", punish_wrong,
                 "transfer training: reward (-1) given when the agent begins an action other than the chain's next")
      ->check(CLI::Range(-1, 0));
  app.add_flag("--punish-skip", punish_skip,
              "with --punish-wrong: the action after the expected one is punished too while the expected one has not "
              "begun (as sailctl teach)");
  app.add_flag("--assist", assist,
              "transfer training: when the agent begins the expected action on its own, impose it for the rest of "
              "--action-ticks (the teacher holds the arm); a hint being spoken then is cut short (as sailctl teach)");
  app.add_option("--punish-basic", punish_basic,
                 "basic training: reward (-1) given when the agent begins a wrong action during the word or the delay")
      ->check(CLI::Range(-1, 0));
  app.add_flag("--aligned", probe_aligned,
              "start every utterance on a hop boundary (zero-padding its last hop), as the probe did until session 6; "
              "default: one sample stream, as through the daemon");
  app.add_option("--train-reps", train_list);
  app.add_option("--test-reps", test_list);
  app.add_option("--speakers", speakers_list);
  app.add_option("--epochs", epochs);
  app.add_option("--action-ticks", action_ticks);
  app.add_option("--gap", gap);
  app.add_option("--silence-test", silence_test);
  app.add_option("--seed", seed);
  app.add_option("--csv", csv_path);
  app.add_option("--param", params, "agent parameter NAME=VALUE (engine/agent/params.h names)");
  app.add_option("--ablate", ablate);
  CLI11_PARSE(app, argc, argv);

  auto die = [](const sail::Status& s) {
    std::fprintf(stderr, "speech_probe: %s\n", s.ToString().c_str());
    std::exit(1);
  };
  auto corpus = sail::sim::ScanCorpus(corpus_dir);
  if (!corpus.ok()) die(corpus.status());
  auto basic = sail::sim::ParseBasicSpec(basic_spec, 4);
  if (!basic.ok()) die(basic.status());
  auto train = sail::sim::ParseIntList(train_list);
  auto test = sail::sim::ParseIntList(test_list);
  if (!train.ok()) die(train.status());
  if (!test.ok()) die(test.status());
  std::vector<std::string> speakers = sail::sim::ParseStringList(speakers_list);
  if (speakers.empty()) {
    for (const auto& e : corpus.value()) {
      if (std::find(speakers.begin(), speakers.end(), e.speaker) == speakers.end()) speakers.push_back(e.speaker);
    }
  }

  sail::engine::AgentConfig cfg;
  for (const auto& a : ablate) {
    if (a == "ptree") cfg.ablate.ptree = true;
    else if (a == "attention") cfg.ablate.attention = true;
    else if (a == "level2") cfg.ablate.level2 = true;
    else if (a == "ihdr") cfg.ablate.ihdr = true;
    else die(sail::Status::InvalidArgument("unknown ablation " + a));
  }
  for (const auto& p : params) {
    const auto eq = p.find('=');
    if (eq == std::string::npos) die(sail::Status::InvalidArgument("--param wants NAME=VALUE"));
    if (auto s = sail::engine::SetParam(&cfg.params, p.substr(0, eq), p.substr(eq + 1)); !s.ok()) die(s);
  }
  auto agent = sail::engine::Agent::Open(cfg);
  if (!agent.ok()) die(agent.status());
  Probe probe;
  probe.punish_skip = punish_skip;
  probe.agent = std::move(agent).value();
  probe.continuous = !probe_aligned;
  if (!csv_path.empty()) {
    probe.csv.open(csv_path);
    probe.csv << "tick,phase,label,trial,energy,imposed,executed,proposed,winner,r_action,r_conf,p_action,p_conf,"
                 "l2_value,gated,attention,elig_audio,elig_action,r_value,r_strength,p_value,p_strength,proto\n";
  }
  std::map<std::string, std::vector<float>> cache;
  auto audio = [&](const std::string& label, const std::string& spk, int rep) -> const std::vector<float>& {
    const auto* e = sail::sim::FindEntry(corpus.value(), label, spk, rep);
    if (e == nullptr) die(sail::Status::NotFound("no corpus file for " + label + "_" + spk + "_" + std::to_string(rep)));
    auto it = cache.find(e->path);
    if (it != cache.end()) return it->second;
    auto buf = sail::audio::ReadAudioFile(e->path);
    if (!buf.ok()) die(buf.status());
    return cache.emplace(e->path, std::move(buf.value().samples)).first->second;
  };
  const int gap_ticks = static_cast<int>(gap * kSampleRate / kHopSamples);
  uint64_t rng = seed;
  std::mt19937_64 delay_rng(seed);
  for (int ep = 1; ep <= epochs; ++ep) {
    struct Item {
      std::string label, spk;
      int rep, action;
    };
    std::vector<Item> items;
    for (const auto& s : speakers)
      for (int rep : train.value())
        for (const auto& b : basic.value()) items.push_back({b.label, s, rep, b.action});
    std::vector<size_t> order(items.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    sail::sim::SeededShuffle(order, rng);
    probe.phase = "train";
    for (size_t k : order) {
      const Item& it = items[k];
      probe.label = it.label;
      ++probe.trial;
      // --punish-basic: a wrong action begun during the word (or the delay)
      // is answered by a press of the reward sensor.
      probe.punish = punish_basic;
      probe.expect = it.action;
      probe.expect_next = 0;
      probe.Say(audio(it.label, it.spk, it.rep));
      probe.Silence(static_cast<int>(delay_rng() % 4));
      probe.punish = 0;
      probe.expect = -1;
      probe.Silence(action_ticks, it.action);
      probe.Gap(gap);
    }
  }
  probe.agent->SetFrozen(true);
  probe.phase = "test";
  int correct = 0, tried = 0, wrong = 0;
  std::printf("label speaker rep | first onset (action@tick offset)\n");
  for (const auto& s : speakers) {
    for (int rep : test.value()) {
      for (const auto& b : basic.value()) {
        probe.label = b.label;
        ++probe.trial;
        probe.executed.clear();
        const auto& pcm = audio(b.label, s, rep);
        probe.Say(pcm);
        probe.Gap(gap);
        const auto onsets = sail::sim::Onsets(probe.executed, 0);
        const int got = onsets.empty() ? 0 : onsets.front().action;
        ++tried;
        if (got == b.action) ++correct;
        else if (got != 0) ++wrong;
        std::printf("%s %s %d | word %zu ticks |", b.label.c_str(), s.c_str(), rep,
                    (pcm.size() + kHopSamples - 1) / kHopSamples);
        for (size_t i = 0; i < onsets.size() && i < 6; ++i) std::printf(" %d@%zu", onsets[i].action, onsets[i].index);
        std::printf("\n");
      }
    }
  }
  std::vector<sail::sim::Composite> composite;
  if (!composite_spec.empty()) {
    auto c = sail::sim::ParseCompositeSpec(composite_spec, basic.value());
    if (!c.ok()) die(c.status());
    composite = c.value();
  }
  for (int ep = 1; ep <= transfer_epochs && !composite.empty(); ++ep) {
    probe.agent->SetFrozen(false);
    probe.phase = "transfer";
    std::vector<std::pair<std::string, int>> items;
    for (const auto& s : speakers)
      for (int rep : train.value()) items.emplace_back(s, rep);
    std::vector<size_t> order(items.size() * composite.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    sail::sim::SeededShuffle(order, rng);
    for (size_t k : order) {
      const auto& c = composite[k % composite.size()];
      const auto& [s, rep] = items[k / composite.size()];
      probe.label = c.label;
      ++probe.trial;
      probe.punish = punish_wrong;
      probe.assist_ticks = assist ? action_ticks : 0;
      probe.expect = c.chain[0];
      probe.expect_next = c.chain.size() > 1 ? c.chain[1] : 0;
      probe.trial_exec.clear();
      probe.held.clear();
      probe.assist_left = 0;
      probe.elem_from = 0;
      probe.Say(audio(c.label, s, rep));
      probe.executed.clear();
      probe.Silence(static_cast<int>(hint_pause * kSampleRate / kHopSamples));
      for (size_t hi = 0; hi < c.hints.size(); ++hi) {
        const std::string& h = c.hints[hi];
        probe.expect = c.chain[hi];
        probe.expect_next = hi + 1 < c.chain.size() ? c.chain[hi + 1] : 0;
        // --hint-wait: the paper's step 2)/4) teacher does not speak a hint
        // whose action the agent already began on its own (at the end of the
        // previous action, or after the command).
        // As cmd_teach: with --hint-wait, an action the agent began on its own
        // since the previous one began (during the command, or right after the
        // previous action; it may be over already), or begins within the wait,
        // gets no hint.
        auto begun = [&] {
          return sail::sim::FindOnset(probe.trial_exec, probe.elem_from, c.chain[hi]) != sail::sim::kNoOnset;
        };
        bool skip = hint_wait > 0 && begun();
        for (int t = 0; t < hint_wait && !skip; ++t) {
          probe.Silence(1);
          skip = begun();
        }
        if (skip) ++hints_skipped;
        else {
          probe.in_hint = true;
          probe.hint_cut = false;
          probe.Say(audio(h, s, rep));
          probe.in_hint = false;
          probe.hint_cut = false;
        }
        // The next hint as soon as the running action ends (cmd_teach's WaitActionEnd).
        bool seen = false;
        // An action begun (on its own, or after the hint) and already ended:
        // no waiting for its end (as cmd_teach).
        const bool over = begun() && probe.trial_exec.back() != c.chain[hi];
        for (int t = 0; t < gap_ticks && !over; ++t) {
          probe.executed.clear();
          probe.Silence(1);
          if (probe.executed.back() != 0) seen = true;
          if (seen && probe.executed.back() == 0) break;
        }
        const size_t at = sail::sim::FindOnset(probe.trial_exec, probe.elem_from, c.chain[hi]);
        probe.elem_from = at != sail::sim::kNoOnset ? at + 1 : probe.trial_exec.size();
      }
      probe.expect = 0;
      probe.expect_next = 0;
      probe.Gap(gap);
      probe.expect = -1;
    }
    probe.punish = 0;
    probe.assist_ticks = 0;
    probe.assist_left = 0;
    probe.agent->SetFrozen(true);
    probe.phase = "transfer-test";
    std::vector<int> holds(4, 0);
    int n = 0;
    std::printf("transfer epoch %d:", ep);
    for (const auto& s : speakers) {
      for (int rep : test.value()) {
        for (const auto& c : composite) {
          probe.label = c.label;
          ++probe.trial;
          probe.executed.clear();
          probe.Say(audio(c.label, s, rep));
          probe.Gap(gap);
          const auto seq = sail::sim::ActionSequence(probe.executed, 0);
          const int prefix = sail::sim::ChainPrefix(seq, c.chain);
          for (int i = 0; i < prefix && i < 4; ++i) ++holds[static_cast<size_t>(i)];
          ++n;
          std::printf(" [");
          for (int a : seq) std::printf("%d", a);
          std::printf("]");
        }
      }
    }
    if (hint_wait > 0) std::printf(" hints skipped %d", hints_skipped);
    if (punish_wrong != 0) std::printf(" punished %d", probe.punished);
    if (assist) std::printf(" assisted %d", probe.assisted);
    probe.punished = 0;
    probe.assisted = 0;
    hints_skipped = 0;
    std::printf(" C.R. %.2f %.2f %.2f %.2f\n", 1.0 * holds[0] / n, 1.0 * holds[1] / n, 1.0 * holds[2] / n,
                1.0 * holds[3] / n);
  }
  probe.phase = "silence";
  probe.label = "";
  probe.executed.clear();
  probe.Silence(static_cast<int>(silence_test * kSampleRate / kHopSamples));
  const size_t fires = sail::sim::Onsets(probe.executed, 0).size();
  std::printf("accuracy %.3f (%d/%d), wrong %d, silence fires %zu in %.0f s\n",
              tried ? static_cast<double>(correct) / tried : 0.0, correct, tried, wrong, fires, silence_test);
  return 0;
}
