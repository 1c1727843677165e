// stress_probe: issue 7 item 7 in process. The agent hears a long recording
// of non-command sound (bench/teach/stress.sh's all.wav: read speech, a
// plucked melody, pink and brown noise) tick by tick, learning on, stepped (no
// daemon, no clock but the timers), optionally after the basic skills were
// taught from a corpus as stress.sh does. Per minute of sound it reports the
// tick's time and where it went: the audio front end, each tree's Retrieve and
// Learn, the rest of the core (attention, context, primed lists, PUQs), and
// the IHDR work that explains it (search depth, nodes scored, prototypes read
// in beam leaves and in the primary region, creations, spawns, re-homing),
// plus every tree's size and depth at the end of the minute and the level-1
// P-tree's spine (IhdrRegressor::Spine: the path into the largest child; how
// many of its levels route >= 90 % of their prototypes to one child). The table's
// component columns are per-tick medians (they need not add up to the tick's
// median); the JSON has the means as well.
//
//   taskset -c 1 build/release/bench/agent/stress_probe --wav /work/exp/stress/sound/all.wav
//       [--corpus DIR --basic one=1,two=2,three=3,four=4] [--minutes 10] [--json out.json]
//       [--memory DIR] [--verify] [--pause-us 18140 [--spin]]
//
// The front end is engine::Agent's (MFCC, loudness normaliser, relative to
// digital silence), rebuilt here so that the trees can be wrapped with timers;
// --verify runs an engine::Agent on the same input alongside and checks that
// both end with the same learned-state hash (it doubles the run time and is
// not timed).
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "audio/audio_file.h"
#include "audio/mfcc.h"
#include "audio/normalizer.h"
#include "engine/agent/agent.h"
#include "engine/agent/core.h"
#include "bench/agent/timed_regressor.h"
#include "engine/ihdr/ihdr.h"
#include "sim/teacher.h"

namespace sail::engine {
namespace {

using Clock = std::chrono::steady_clock;

// The IHDR tree under a timed one, for its work counters (nullptr: not IHDR).
const ihdr::IhdrRegressor* AsIhdr(TimedRegressor* t) {
  return t ? dynamic_cast<const ihdr::IhdrRegressor*>(t->underlying()) : nullptr;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
}

double ThreadCpuUs() {
  timespec t{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
  return 1e6 * static_cast<double>(t.tv_sec) + 1e-3 * static_cast<double>(t.tv_nsec);
}

// The core with timed trees and engine::Agent's front end.
class Probe {
 public:
  static constexpr int kTrees = 3;
  static constexpr const char* kNames[kTrees] = {"l1.r", "l1.p", "l2.p"};

  Status Open(const AgentConfig& cfg) {
    cfg_ = cfg;
    RegressorFactory base = MakeTreeFactory(cfg.memory_dir);
    RegressorFactory timed = [this, base](const TreeSpec& spec) -> StatusOr<std::unique_ptr<Regressor>> {
      auto r = base(spec);
      if (!r.ok()) return r.status();
      int i = 0;
      while (i < kTrees && spec.name != kNames[i]) ++i;
      if (i == kTrees) return Status::Internal("unknown tree " + spec.name);
      auto t = std::make_unique<TimedRegressor>(std::move(r).value(), &times_[i]);
      timed_[i] = t.get();
      return std::unique_ptr<Regressor>(std::move(t));
    };
    CoreConfig cc;
    cc.effectors = cfg.effectors;
    cc.ablate = cfg.ablate;
    cc.params = cfg.params;
    SAIL_ASSIGN_OR_RETURN(core_, TwoLevelCore::Create(cc, timed));
    std::vector<float> zeros(audio::MfccExtractor::kFrameSize, 0.0f);
    audio::MfccFrame f = audio::ComputeMfcc(zeros).at(0);
    audio::MfccNormalizer n;
    n.Apply(f);
    last_frame_ = f;
    silence_ = f;
    frames_.reserve(4);
    return Status::Ok();
  }

  // One tick; *front_ns gets the front end's time.
  Status Tick(std::span<const float> hop, int imposed, double* front_ns, CoreTelemetry* tel) {
    const auto t0 = Clock::now();
    frames_.clear();
    mfcc_.Push(hop, &frames_);
    if (!frames_.empty()) {
      last_frame_ = frames_.back();
      norm_.Apply(last_frame_);
    }
    std::array<float, 13> scaled{};
    for (size_t i = 0; i < scaled.size(); ++i) {
      scaled[i] = static_cast<float>((last_frame_[i] - silence_[i]) * cfg_.params.context.mfcc_scale);
    }
    *front_ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    CoreInput ci;
    ci.audio = scaled;
    ci.imposed_action = imposed;
    return core_->Tick(ci, tel);
  }

  TwoLevelCore& core() { return *core_; }
  RegressorTimes times_[kTrees];
  TimedRegressor* timed_[kTrees] = {nullptr, nullptr, nullptr};

 private:
  AgentConfig cfg_;
  std::unique_ptr<TwoLevelCore> core_;
  audio::MfccExtractor mfcc_;
  audio::MfccNormalizer norm_;
  std::vector<audio::MfccFrame> frames_;
  audio::MfccFrame last_frame_{}, silence_{};
};

struct Minute {
  std::vector<double> tick_us, cpu_us;
  // Per tick, µs: front end, each tree's Retrieve and Learn, the core's own.
  std::vector<double> part[2 + 2 * Probe::kTrees];
  double front_ns = 0, tree_ns[Probe::kTrees][2] = {}, core_ns = 0;
  ihdr::IhdrRegressor::WorkCounters w0[Probe::kTrees], w1[Probe::kTrees];
  int fires = 0;
};

}  // namespace
}  // namespace sail::engine

int main(int argc, char** argv) {
  using namespace sail::engine;
  CLI::App app{"stress_probe: the stress sound in process, tick time per minute and where it goes"};
  std::string wav, corpus_dir, basic_spec, json_path, memory_dir;
  double minutes = 10;
  int pause_us = 0;
  bool spin = false;
  bool verify = false;
  std::vector<std::string> params;
  app.add_option("--wav", wav, "the sound (11025 Hz mono), e.g. stress.sh's sound/all.wav")->required();
  app.add_option("--minutes", minutes, "minutes of it to play (at most its length)");
  app.add_option("--corpus", corpus_dir, "teach the basic skills from this corpus first (as stress.sh)");
  app.add_option("--basic", basic_spec, "the basic skills, e.g. one=1,two=2,three=3,four=4");
  app.add_option("--memory", memory_dir, "the trees' directory (default: anonymous memory)");
  app.add_option("--param", params, "agent parameter NAME=VALUE");
  app.add_option("--json", json_path, "write the per-minute results here");
  app.add_option("--pause-us", pause_us,
                 "sleep this long between the timed ticks (18140: the realtime period; a tick then starts as "
                 "saild's does, after a sleep)");
  app.add_flag("--spin", spin, "--pause-us busy-waits instead of sleeping (the CPU stays busy, nothing else runs)");
  app.add_flag("--verify", verify, "also run engine::Agent on the same input and compare the learned hashes");
  CLI11_PARSE(app, argc, argv);
  auto die = [](const sail::Status& s) {
    std::fprintf(stderr, "stress_probe: %s\n", s.ToString().c_str());
    std::exit(1);
  };
  AgentConfig cfg;
  cfg.memory_dir = memory_dir;
  for (const auto& p : params) {
    const auto eq = p.find('=');
    if (eq == std::string::npos) die(sail::Status::InvalidArgument("--param wants NAME=VALUE"));
    if (auto s = SetParam(&cfg.params, p.substr(0, eq), p.substr(eq + 1)); !s.ok()) die(s);
  }
  Probe probe;
  if (auto s = probe.Open(cfg); !s.ok()) die(s);
  std::unique_ptr<Agent> twin;
  if (verify) {
    AgentConfig tc = cfg;
    tc.memory_dir.clear();
    auto a = Agent::Open(tc);
    if (!a.ok()) die(a.status());
    twin = std::move(a).value();
  }
  CoreTelemetry tel;
  double front = 0;
  auto step = [&](std::span<const float> hop, int imposed) {
    if (auto s = probe.Tick(hop, imposed, &front, &tel); !s.ok()) die(s);
    if (twin) {
      TickInput in;
      in.audio = hop;
      in.imposed_action = imposed;
      if (auto s = twin->Tick(in, nullptr); !s.ok()) die(s);
    }
  };
  std::vector<float> silence(kHopSamples, 0.0f);
  auto say = [&](const std::vector<float>& pcm) {
    std::vector<float> hop(kHopSamples);
    for (size_t i = 0; i < pcm.size(); i += kHopSamples) {
      std::fill(hop.begin(), hop.end(), 0.0f);
      for (size_t j = 0; j < static_cast<size_t>(kHopSamples) && i + j < pcm.size(); ++j) hop[j] = pcm[i + j];
      step(hop, 0);
    }
  };

  // 1. The basic skills, as stress.sh teaches them (train reps 0..2, one epoch,
  // the action imposed for 20 ticks after 0-3 ticks, 3.5 s of silence).
  if (!corpus_dir.empty()) {
    auto corpus = sail::sim::ScanCorpus(corpus_dir);
    if (!corpus.ok()) die(corpus.status());
    auto basic = sail::sim::ParseBasicSpec(basic_spec, 4);
    if (!basic.ok()) die(basic.status());
    struct Item {
      std::string path;
      int action;
    };
    std::vector<Item> items;
    std::vector<std::string> speakers;
    for (const auto& e : corpus.value())
      if (std::find(speakers.begin(), speakers.end(), e.speaker) == speakers.end()) speakers.push_back(e.speaker);
    for (const auto& s : speakers)
      for (int rep : {0, 1, 2})
        for (const auto& b : basic.value()) {
          const auto* e = sail::sim::FindEntry(corpus.value(), b.label, s, rep);
          if (e != nullptr) items.push_back({e->path, b.action});
        }
    std::vector<size_t> order(items.size());
    for (size_t i = 0; i < order.size(); ++i) order[i] = i;
    uint64_t rng = 1;
    sail::sim::SeededShuffle(order, rng);
    std::mt19937_64 delay(1);
    const int gap = static_cast<int>(3.5 * kSampleRate / kHopSamples);
    for (size_t k : order) {
      auto buf = sail::audio::ReadAudioFile(items[k].path);
      if (!buf.ok()) die(buf.status());
      say(buf.value().samples);
      for (int t = static_cast<int>(delay() % 4); t > 0; --t) step(silence, 0);
      for (int t = 0; t < 20; ++t) step(silence, items[k].action);
      for (int t = 0; t < gap; ++t) step(silence, 0);
    }
    std::fprintf(stderr, "stress_probe: taught %zu utterances (%llu ticks)\n", items.size(),
                 static_cast<unsigned long long>(probe.core().tick()));
  }

  // 2. The sound, timed.
  auto buf = sail::audio::ReadAudioFile(wav);
  if (!buf.ok()) die(buf.status());
  const std::vector<float>& pcm = buf.value().samples;
  const size_t ticks_per_min = static_cast<size_t>(std::lround(60.0 * kSampleRate / kHopSamples));
  const size_t total = std::min(pcm.size() / kHopSamples, static_cast<size_t>(minutes * ticks_per_min));
  std::vector<Minute> mins;
  std::vector<float> hop(kHopSamples);
  int last_exec = 0;
  nlohmann::json out = nlohmann::json::array();
  std::printf("%3s %7s %7s %7s %7s | %6s %6s %6s %6s %6s %6s %6s %6s | %5s %6s %6s %6s %6s %6s %6s | %s\n", "min",
              "p50us", "p99us", "cpu50", "mean", "front", "r.ret", "r.lrn", "p.ret", "p.lrn", "2.ret", "2.lrn", "own",
              "depth", "nodes", "leafrd", "regrd", "create", "spawn", "rehome", "trees: protos/depth/MB");
  for (size_t t0 = 0; t0 < total; t0 += ticks_per_min) {
    Minute m;
    for (int i = 0; i < Probe::kTrees; ++i)
      if (const auto* ih = AsIhdr(probe.timed_[i])) m.w0[i] = ih->work();
    const size_t t1 = std::min(total, t0 + ticks_per_min);
    for (size_t t = t0; t < t1; ++t) {
      std::copy(pcm.begin() + static_cast<std::ptrdiff_t>(t * kHopSamples),
                pcm.begin() + static_cast<std::ptrdiff_t>((t + 1) * kHopSamples), hop.begin());
      if (pause_us > 0 && spin) {
        const auto until = Clock::now() + std::chrono::microseconds(pause_us);
        while (Clock::now() < until) {
        }
      } else if (pause_us > 0) {
        std::this_thread::sleep_for(std::chrono::microseconds(pause_us));
      }
      for (auto& ot : probe.times_) ot = RegressorTimes{};
      const double c0 = ThreadCpuUs();
      const auto w0 = Clock::now();
      if (auto s = probe.Tick(hop, 0, &front, &tel); !s.ok()) die(s);
      const double ns = std::chrono::duration<double, std::nano>(Clock::now() - w0).count();
      m.cpu_us.push_back(ThreadCpuUs() - c0);
      m.tick_us.push_back(ns / 1000.0);
      double trees = 0;
      for (int i = 0; i < Probe::kTrees; ++i) {
        m.tree_ns[i][0] += probe.times_[i].retrieve_ns;
        m.tree_ns[i][1] += probe.times_[i].learn_ns;
        m.part[1 + 2 * i].push_back(probe.times_[i].retrieve_ns / 1000.0);
        m.part[2 + 2 * i].push_back(probe.times_[i].learn_ns / 1000.0);
        trees += probe.times_[i].retrieve_ns + probe.times_[i].learn_ns;
      }
      m.part[0].push_back(front / 1000.0);
      m.part[1 + 2 * Probe::kTrees].push_back((ns - front - trees) / 1000.0);
      m.front_ns += front;
      m.core_ns += ns - front - trees;
      if (tel.executed_action != 0 && tel.executed_action != last_exec) ++m.fires;
      last_exec = tel.executed_action;
      if (twin) {
        TickInput in;
        in.audio = hop;
        if (auto s = twin->Tick(in, nullptr); !s.ok()) die(s);
      }
    }
    const double n = static_cast<double>(t1 - t0);
    double mean = 0;
    for (double v : m.tick_us) mean += v;
    mean /= n;
    auto us = [&](double ns_sum) { return ns_sum / n / 1000.0; };
    // Work per tick, summed over the trees (per tree in the JSON).
    double depth = 0, nodes = 0, leafrd = 0, regrd = 0, creates = 0, spawns = 0, rehome = 0;
    nlohmann::json per_tree = nlohmann::json::object();
    std::string sizes, spine_txt;
    uint64_t bytes = 0;
    for (int i = 0; i < Probe::kTrees; ++i) {
      if (!probe.timed_[i]) continue;
      const sail::engine::TreeStats st = probe.timed_[i]->Stats();
      bytes += st.memory_bytes;
      char b[96];
      std::snprintf(b, sizeof b, " %s %llu/%u/%.0f", Probe::kNames[i], static_cast<unsigned long long>(st.prototypes),
                    st.depth, static_cast<double>(st.memory_bytes) / 1048576.0);
      sizes += b;
      nlohmann::json jt = {{"retrieve_p50_us", Percentile(m.part[1 + 2 * i], 0.5)},
                           {"learn_p50_us", Percentile(m.part[2 + 2 * i], 0.5)},
                           {"retrieve_p99_us", Percentile(m.part[1 + 2 * i], 0.99)},
                           {"learn_p99_us", Percentile(m.part[2 + 2 * i], 0.99)},
                           {"prototypes", st.prototypes}, {"depth", st.depth}, {"memory_bytes", st.memory_bytes},
                           {"nodes_per_depth", st.nodes_per_depth}, {"prototypes_per_depth", st.prototypes_per_depth},
                           {"retrieve_us", us(m.tree_ns[i][0])}, {"learn_us", us(m.tree_ns[i][1])}};
      if (const auto* ih = AsIhdr(probe.timed_[i])) {
        m.w1[i] = ih->work();
        const auto& a = m.w0[i];
        const auto& z = m.w1[i];
        const double s = static_cast<double>(z.searches - a.searches);
        const double d = s > 0 ? static_cast<double>(z.depth_sum - a.depth_sum) / s : 0;
        depth = std::max(depth, d);
        nodes += static_cast<double>(z.nodes_scored - a.nodes_scored) / n;
        leafrd += static_cast<double>(z.leaf_reads - a.leaf_reads) / n;
        regrd += static_cast<double>(z.region_reads - a.region_reads) / n;
        creates += static_cast<double>(z.creates - a.creates) / n;
        spawns += static_cast<double>(z.spawns - a.spawns) / n;
        rehome += static_cast<double>(z.rehome_reads - a.rehome_reads) / n;
        jt["work_per_tick"] = {
            {"searches", s / n},
            {"search_depth", d},
            {"nodes_scored", static_cast<double>(z.nodes_scored - a.nodes_scored) / n},
            {"leaves_scanned", static_cast<double>(z.leaves_scanned - a.leaves_scanned) / n},
            {"leaf_reads", static_cast<double>(z.leaf_reads - a.leaf_reads) / n},
            {"region_walks", static_cast<double>(z.region_walks - a.region_walks) / n},
            {"region_nodes", static_cast<double>(z.region_nodes - a.region_nodes) / n},
            {"region_reads", static_cast<double>(z.region_reads - a.region_reads) / n},
            {"creates", static_cast<double>(z.creates - a.creates) / n},
            {"spawns", static_cast<double>(z.spawns - a.spawns) / n},
            {"rehome_reads", static_cast<double>(z.rehome_reads - a.rehome_reads) / n},
            {"subtree_walks", static_cast<double>(z.subtree_walks - a.subtree_walks) / n}};
        const auto spine = ih->Spine();
        nlohmann::json js = nlohmann::json::array();
        int skewed = 0;
        for (const auto& lv : spine) {
          js.push_back({lv.prototypes, lv.largest_share});
          if (lv.largest_share >= 0.9) ++skewed;
        }
        jt["spine"] = js;
        jt["spine_levels_share_ge_0.9"] = skewed;
        if (i == 1) {
          char sb[64];
          std::snprintf(sb, sizeof sb, " spine %zu (%d >= 0.9)", spine.size(), skewed);
          spine_txt = sb;
        }
        jt["sync_rehomes"] = ih->sync_rehomes();
        jt["migrations"] = ih->migrations();
      }
      per_tree[Probe::kNames[i]] = jt;
    }
    const size_t mi = t0 / ticks_per_min + 1;
    std::printf("%3zu %7.0f %7.0f %7.0f %7.0f | %6.1f %6.1f %6.1f %6.1f %6.1f %6.1f %6.1f %6.1f | %5.1f %6.1f %6.0f "
                "%6.0f %6.3f %6.4f %6.1f |%s\n",
                mi, Percentile(m.tick_us, 0.5), Percentile(m.tick_us, 0.99), Percentile(m.cpu_us, 0.5), mean,
                Percentile(m.part[0], 0.5), Percentile(m.part[1], 0.5), Percentile(m.part[2], 0.5),
                Percentile(m.part[3], 0.5), Percentile(m.part[4], 0.5), Percentile(m.part[5], 0.5),
                Percentile(m.part[6], 0.5), Percentile(m.part[7], 0.5), depth, nodes, leafrd, regrd, creates, spawns,
                rehome, (sizes + spine_txt).c_str());
    std::fflush(stdout);
    out.push_back({{"minute", mi},
                   {"ticks", t1 - t0},
                   {"p50_us", Percentile(m.tick_us, 0.5)},
                   {"p99_us", Percentile(m.tick_us, 0.99)},
                   {"max_us", Percentile(m.tick_us, 1.0)},
                   {"cpu_p50_us", Percentile(m.cpu_us, 0.5)},
                   {"mean_us", mean},
                   {"front_us", us(m.front_ns)},
                   {"core_own_us", us(m.core_ns)},
                   {"front_p50_us", Percentile(m.part[0], 0.5)},
                   {"core_own_p50_us", Percentile(m.part[7], 0.5)},
                   {"onsets", m.fires},
                   {"memory_bytes", bytes},
                   {"trees", per_tree}});
  }
  if (twin) {
    const uint64_t a = probe.core().LearnedHash(), b = twin->LearnedStateHash();
    std::printf("verify: learned hash probe %016llx, engine::Agent %016llx: %s\n", static_cast<unsigned long long>(a),
                static_cast<unsigned long long>(b), a == b ? "same" : "DIFFERENT");
    if (a != b) return 2;
  }
  if (!json_path.empty()) {
    std::ofstream f(json_path);
    f << out.dump(1) << "\n";
    if (!f) die(sail::Status::IOError("cannot write " + json_path));
  }
  return 0;
}
