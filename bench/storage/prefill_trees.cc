// prefill_trees: makes a saild memory directory whose trees hold >= N MiB, so
// that snapshot and rollback costs can be measured through saild at that size
// (issue 6 items 2 and 3; bench/storage/daemon_gb_bench.sh drives it).
//
// What it does, in the order saild would see it:
//  1. opens the agent once over DIR/live (as saild does: the no-sync live file
//     system), which creates the trees with their real shapes and parameters;
//  2. pre-fills the trees until their files hold --memory-mb MiB (sum of
//     Stats().memory_bytes), with --data
//     - synthetic (default): closes the agent and calls each tree's Learn()
//       directly (as bench/agent/agent_bench does) with synthetic clustered
//       vectors of the trees' own dimensions, round-robin over the trees. Such
//       vectors make deep trees (depth 74-78 at 1 GB): every Learn rewrites
//       the node records along a path that long;
//     - speech: the agent itself learns, tick by tick through Agent::Tick
//       (front end, attention, both levels, PUQ), from the recordings in
//       --wavs (read by path, e.g. the FSDD; never copied), each followed by
//       10 ticks of an imposed action (digit % K + 1, as daemon_gb_bench.sh
//       teaches) and 0.3 s of silence. The corpus is replayed until the size
//       is reached; pass p starts every recording (p * 53) % 200 samples later
//       in the hop and at gain 1 - 0.05 (p % 7), so a replay gives new frames
//       as a re-utterance would, not the same contexts again. The trees are
//       then the ones the agent builds from real speech (--max-ticks bounds
//       it: if the size is not reached, the size reached is reported). Only
//       the trees are kept: the base snapshot below starts a fresh agent (tick
//       0, empty PUQs) over them, as in the synthetic case;
//  3. reopens the agent over them (every chunk verified), builds the real
//     TickLoop with the journal and the snapshot store bound exactly as
//     daemon/main.cc binds them, and takes snapshot "base" through
//     TickLoop::SnapshotCreate. saild --memory DIR then starts from it.
// The synthetic prefill is not learning the agent did; the speech one is.
//
//   build/release/bench/storage/prefill_trees --memory DIR --memory-mb 1024
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <future>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "audio/audio_file.h"
#include "daemon/tick_loop.h"
#include "engine/agent/agent.h"
#include "engine/ihdr/open_regressor.h"
#include "storage/journal.h"
#include "storage/live_file_system.h"
#include "storage/snapshot_store.h"
#include "util/env.h"

namespace sail {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

int Fail(const std::string& what, const Status& s) {
  std::fprintf(stderr, "prefill_trees: %s: %s\n", what.c_str(), s.ToString().c_str());
  return 1;
}

uint64_t TreeBytes(const engine::Agent& a) {
  uint64_t b = 0;
  for (const auto& t : a.Trees()) b += t.stats.memory_bytes;
  return b;
}

void PrintTrees(const engine::Agent& a) {
  for (const auto& t : a.Trees()) {
    std::printf("prefill_trees: %s: %llu prototypes, %llu nodes, depth %u, %.1f MiB\n", t.name.c_str(),
                static_cast<unsigned long long>(t.stats.prototypes), static_cast<unsigned long long>(t.stats.nodes),
                t.stats.depth, static_cast<double>(t.stats.memory_bytes) / (1 << 20));
  }
}

// The speech prefill (header comment, --data speech): the agent learns from
// the recordings until its trees hold target bytes or max_ticks ran.
int SpeechPrefill(const engine::AgentConfig& cfg, const std::string& wavs, uint64_t target, uint64_t max_ticks) {
  std::vector<fs::path> files;
  for (const auto& e : fs::directory_iterator(wavs)) {
    if (e.path().extension() == ".wav") files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty()) {
    std::fprintf(stderr, "prefill_trees: no .wav files in %s\n", wavs.c_str());
    return 1;
  }
  std::vector<std::vector<float>> audio;
  std::vector<int> digit;
  for (const auto& f : files) {
    auto b = audio::ReadAudioFile(f.string());
    if (!b.ok()) return Fail("reading " + f.string(), b.status());
    audio.push_back(std::move(b->samples));
    digit.push_back(std::atoi(f.filename().string().c_str()));
  }
  auto a = engine::Agent::Open(cfg);
  if (!a.ok()) return Fail("opening the agent", a.status());
  engine::Agent& agent = **a;
  const int k = agent.effectors();
  const auto t0 = Clock::now();
  std::vector<float> hop(engine::kHopSamples, 0.0f);
  uint64_t ticks = 0, bytes = TreeBytes(agent), utterances = 0;
  engine::TickTelemetry tel;
  auto tick = [&](int imposed) -> Status {
    engine::TickInput in;
    in.audio = hop;
    in.imposed_action = imposed;
    SAIL_RETURN_IF_ERROR(agent.Tick(in, &tel));
    if (++ticks % 2000 == 0) {
      bytes = TreeBytes(agent);
      if (ticks % 20000 == 0) {
        std::fprintf(stderr, "prefill_trees: %llu ticks, %llu utterances, %.0f MiB, %.0f s\n",
                     static_cast<unsigned long long>(ticks), static_cast<unsigned long long>(utterances),
                     static_cast<double>(bytes) / (1 << 20), Seconds(t0));
      }
    }
    return Status::Ok();
  };
  for (uint64_t pass = 0; bytes < target && ticks < max_ticks; ++pass) {
    const size_t lead = (pass * 53) % engine::kHopSamples;
    const float gain = 1.0f - 0.05f * static_cast<float>(pass % 7);
    for (size_t u = 0; u < audio.size() && bytes < target && ticks < max_ticks; ++u) {
      // The utterance, after `lead` zeros, cut into hops (the last one
      // zero-padded, as the tick loop pads with silence).
      std::vector<float> x(lead, 0.0f);
      for (float v : audio[u]) x.push_back(gain * v);
      for (size_t at = 0; at < x.size(); at += engine::kHopSamples) {
        std::fill(hop.begin(), hop.end(), 0.0f);
        std::copy(x.begin() + static_cast<std::ptrdiff_t>(at),
                  x.begin() + static_cast<std::ptrdiff_t>(std::min(x.size(), at + engine::kHopSamples)), hop.begin());
        if (Status s = tick(0); !s.ok()) return Fail("tick", s);
      }
      std::fill(hop.begin(), hop.end(), 0.0f);
      for (int i = 0; i < 10; ++i) {
        if (Status s = tick(digit[u] % k + 1); !s.ok()) return Fail("tick", s);
      }
      for (int i = 0; i < 16; ++i) {  // 0.3 s
        if (Status s = tick(0); !s.ok()) return Fail("tick", s);
      }
      ++utterances;
    }
  }
  bytes = TreeBytes(agent);
  if (Status s = agent.Flush(); !s.ok()) return Fail("flushing the trees", s);
  PrintTrees(agent);
  std::printf("prefill_trees: speech: %llu ticks (%.0f s of agent time), %llu utterances from %zu files, %.1f MiB in "
              "%.1f s%s\n",
              static_cast<unsigned long long>(ticks), static_cast<double>(ticks) * engine::kHopSamples / engine::kSampleRate,
              static_cast<unsigned long long>(utterances), files.size(), static_cast<double>(bytes) / (1 << 20),
              Seconds(t0), bytes < target ? " (size NOT reached: --max-ticks)" : "");
  return 0;
}

int SyntheticPrefill(const engine::AgentConfig& cfg, const std::string& live, uint64_t target, uint64_t seed);
int BaseSnapshot(const engine::AgentConfig& cfg, const std::string& memory, const std::string& live);

int Run(const std::string& memory, uint64_t memory_mb, int effectors, uint64_t seed, const std::string& data,
        const std::string& wavs, uint64_t max_ticks) {
  const std::string live = memory + "/live";
  if (fs::exists(memory)) {
    std::fprintf(stderr, "prefill_trees: %s exists; give a new directory\n", memory.c_str());
    return 1;
  }
  engine::AgentConfig cfg;
  cfg.effectors = effectors;
  cfg.memory_dir = live;
  cfg.fs = storage::DefaultLiveFileSystem();
  {
    auto a = engine::Agent::Open(cfg);
    if (!a.ok()) return Fail("creating the agent", a.status());
    if (Status s = (*a)->Flush(); !s.ok()) return Fail("flushing the new trees", s);
  }
  if (data == "speech") {
    if (int rc = SpeechPrefill(cfg, wavs, memory_mb << 20, max_ticks); rc != 0) return rc;
  } else if (int rc = SyntheticPrefill(cfg, live, memory_mb << 20, seed); rc != 0) {
    return rc;
  }
  return BaseSnapshot(cfg, memory, live);
}

// The synthetic prefill (header comment, --data synthetic).
int SyntheticPrefill(const engine::AgentConfig& cfg, const std::string& live, uint64_t target, uint64_t seed) {
  std::vector<std::unique_ptr<engine::Regressor>> trees;
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(live)) {
    if (!e.is_directory()) continue;
    engine::RegressorOptions o;
    o.kind = engine::RegressorKind::kAny;
    o.directory = e.path().string();
    o.fs = cfg.fs;
    auto r = engine::OpenRegressor(o);
    if (!r.ok()) return Fail("opening " + o.directory, r.status());
    names.push_back(e.path().filename().string());
    trees.push_back(std::move(r).value());
  }
  // Clustered data: 4096 centres per tree, unit-variance noise around them
  // (so leaves split as with real contexts, and almost every sample is new).
  std::mt19937_64 g(seed);
  std::normal_distribution<float> nd(0.0f, 1.0f);
  std::vector<std::vector<std::vector<float>>> centres(trees.size());
  for (size_t t = 0; t < trees.size(); ++t) {
    centres[t].resize(4096);
    for (auto& c : centres[t]) {
      c.resize(trees[t]->shape().x_dim);
      for (float& v : c) v = 4.0f * nd(g);
    }
  }
  const auto t0 = Clock::now();
  uint64_t bytes = 0, samples = 0;
  std::vector<float> x, y;
  while (bytes < target) {
    for (size_t t = 0; t < trees.size(); ++t) {
      const auto& sh = trees[t]->shape();
      const auto& c = centres[t][g() % centres[t].size()];
      x.resize(sh.x_dim);
      for (size_t i = 0; i < x.size(); ++i) x[i] = c[i] + nd(g);
      y.assign(sh.y_dim, 0.0f);
      if (!y.empty()) y[g() % y.size()] = 1.0f;
      auto r = trees[t]->Learn(x, y);
      if (!r.ok()) return Fail("learning into " + names[t], r.status());
    }
    ++samples;
    if (samples % 2000 == 0) {
      bytes = 0;
      for (const auto& tr : trees) bytes += tr->Stats().memory_bytes;
      if (samples % 20000 == 0) {
        std::fprintf(stderr, "prefill_trees: %llu samples per tree, %.0f MiB, %.0f s\n",
                     static_cast<unsigned long long>(samples), static_cast<double>(bytes) / (1 << 20), Seconds(t0));
      }
    }
  }
  for (size_t t = 0; t < trees.size(); ++t) {
    if (Status s = trees[t]->Flush(); !s.ok()) return Fail("flushing " + names[t], s);
    const engine::TreeStats st = trees[t]->Stats();
    std::printf("prefill_trees: %s: %llu prototypes, %llu nodes, depth %u, %.1f MiB\n", names[t].c_str(),
                static_cast<unsigned long long>(st.prototypes), static_cast<unsigned long long>(st.nodes), st.depth,
                static_cast<double>(st.memory_bytes) / (1 << 20));
  }
  trees.clear();
  std::printf("prefill_trees: %llu samples per tree, %.1f MiB in %.1f s\n", static_cast<unsigned long long>(samples),
              static_cast<double>(bytes) / (1 << 20), Seconds(t0));
  return 0;
}

// The base snapshot, through the daemon's own code (TickLoop), bound as
// daemon/main.cc binds it.
int BaseSnapshot(const engine::AgentConfig& cfg, const std::string& memory, const std::string& live) {
  Env* env = Env::Default();
  auto store = storage::SnapshotStore::Open(env, memory + "/store");
  if (!store.ok()) return Fail("opening the store", store.status());
  auto journal = storage::Journal::Open(env, memory + "/journal", {}, nullptr, 1);
  if (!journal.ok()) return Fail("opening the journal", journal.status());
  const auto t1 = Clock::now();
  auto agent = engine::Agent::Open(cfg);
  if (!agent.ok()) return Fail("reopening the agent", agent.status());
  std::printf("prefill_trees: reopened the agent (every chunk verified) in %.2f s\n", Seconds(t1));
  daemon::TickLoopConfig tc;
  tc.clock = daemon::ClockMode::kStepped;
  tc.rt_priority = 0;
  daemon::TickLoop loop(std::move(agent).value(), tc);
  loop.AttachJournal(journal.value().get());
  daemon::SnapshotBinding sb;
  sb.store = store.value().get();
  sb.env = env;
  sb.live_dir = live;
  sb.reopen = [cfg] { return engine::Agent::Open(cfg); };
  loop.AttachSnapshots(std::move(sb));
  loop.Start();
  auto p = std::make_shared<std::promise<StatusOr<nlohmann::json>>>();
  auto f = p->get_future();
  const auto t2 = Clock::now();
  loop.SnapshotCreate("base", "manual", [p](StatusOr<nlohmann::json> r) { p->set_value(std::move(r)); });
  StatusOr<nlohmann::json> r = f.get();
  if (!r.ok()) return Fail("base snapshot", r.status());
  std::printf("prefill_trees: base snapshot in %.1f s: %s\n", Seconds(t2), r->dump().c_str());
  if (Status s = loop.Stop(); !s.ok()) return Fail("stopping", s);
  return 0;
}

}  // namespace
}  // namespace sail

int main(int argc, char** argv) {
  CLI::App app{"prefill_trees: a saild memory directory with big trees (docs/storage.md §8c)"};
  std::string memory;
  uint64_t memory_mb = 1024;
  int effectors = 4;
  uint64_t seed = 1;
  app.add_option("--memory", memory, "new saild --memory directory")->required();
  app.add_option("--memory-mb", memory_mb, "MiB the trees' files hold at least");
  app.add_option("--effectors", effectors, "K (saild's default is 4)");
  app.add_option("--seed", seed, "RNG seed of the synthetic data");
  std::string data = "synthetic";
  std::string wavs = "/work/shared/fsdd/recordings";
  uint64_t max_ticks = 5'000'000;
  app.add_option("--data", data, "synthetic (direct Learn of clustered vectors) or speech (the agent learns --wavs)")
      ->check(CLI::IsMember({"synthetic", "speech"}));
  app.add_option("--wavs", wavs, "directory of .wav recordings for --data speech (read by path)");
  app.add_option("--max-ticks", max_ticks, "--data speech stops after this many ticks even below --memory-mb");
  CLI11_PARSE(app, argc, argv);
  return sail::Run(memory, memory_mb, effectors, seed, data, wavs, max_ticks);
}
