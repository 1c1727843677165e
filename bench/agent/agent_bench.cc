// agent_bench: the whole two-level agent tick (attention, context, L1 R-tree
// and P-tree + PUQ, L2 P-tree + PUQ, value system, learning) at memory sizes
// of 1e4, 1e5, 1e6 prototypes per tree, against the 18.1 ms frame budget.
//
// Each tree is first filled to N prototypes by direct Learn() calls on
// synthetic clustered data shaped like the real inputs (L1: 30-frame contexts
// of noisy 13-d feature trajectories with action/attention channels; L2:
// clustered 57-d primed sensations), each prototype given a one-entry primed
// list. Then `--ticks` agent ticks run on a synthetic session (patterns,
// imposed actions, silence) with learning on, each timed with steady_clock.
// Single-threaded by construction. Output: a table and (--json) a JSON file.
//
//   build/release/bench/agent/agent_bench --sizes 10000,100000,1000000 --json docs/agent_bench.json
#include <sys/resource.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "audio/context.h"
#include "engine/agent/core.h"
#include "engine/agent/primed.h"
#include "bench/agent/timed_regressor.h"

namespace sail::engine {
namespace {

struct Result {
  uint64_t n = 0;
  std::string kind;
  double fill_s = 0;
  double p50_us = 0, p99_us = 0, mean_us = 0, max_us = 0;
  double own_p50_us = 0, own_p99_us = 0;  // the tick minus the time inside the trees
  // Thread CPU time of a tick (CLOCK_THREAD_CPUTIME_ID): the work without the
  // time the thread spent preempted, which wall time includes.
  double cpu_p50_us = 0, cpu_p99_us = 0, cpu_max_us = 0;
  // Ticks during which the thread was involuntarily switched out, and the wall
  // p99/max over the others.
  int preempted = 0;
  double calm_p99_us = 0, calm_max_us = 0;
  uint64_t prototypes_after[3] = {0, 0, 0};
  uint64_t memory_bytes = 0;
  int ticks = 0;
};

std::array<float, 13> PatternFrame(uint64_t id, int t, double noise, std::mt19937_64& g) {
  std::mt19937_64 pg(0x9e3779b97f4a7c15ull * (id + 1));
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> n(0.0, 1.0);
  std::array<float, 13> f{};
  for (int i = 0; i < 13; ++i) {
    const double freq = 0.05 + 0.25 * u(pg), phase = 6.283185307179586 * u(pg), off = 1.2 * (u(pg) - 0.5);
    f[static_cast<size_t>(i)] = static_cast<float>(off + std::sin(freq * t * 6.283185307179586 + phase) + noise * n(g));
  }
  return f;
}

Status Fill(const std::vector<std::pair<std::string, Regressor*>>& trees, uint64_t n, int k, const AgentParams& p) {
  const audio::ContextLayout layout{k};
  const int s = SensationDim(k, p);
  const PrimedLayout pl{k, s, p.primed.capacity};
  audio::ContextWindow win(layout);
  std::mt19937_64 g(12345);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::uniform_int_distribution<int> act(0, k);
  std::vector<float> ctx(static_cast<size_t>(layout.dim())), y(static_cast<size_t>(k + s)), sens(static_cast<size_t>(s));
  std::vector<float> effectors(static_cast<size_t>(k));
  std::vector<std::vector<float>> centres(4096, std::vector<float>(static_cast<size_t>(s)));
  for (auto& c : centres) for (float& v : c) v = static_cast<float>(nd(g));
  std::vector<float> action(static_cast<size_t>(k));
  uint64_t pattern = 0;
  int t = 0;
  const auto start = std::chrono::steady_clock::now();
  for (uint64_t i = 0; i < n; ++i) {
    if (i > 0 && i % 100000 == 0) {
      const double s_el = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::fprintf(stderr, "agent_bench: filled %llu/%llu per tree (%.0f s)\n", static_cast<unsigned long long>(i),
                   static_cast<unsigned long long>(n), s_el);
    }
    // L1: a sliding 30-frame context over a stream of noisy patterns, with
    // an action channel that is on for a third of the time.
    if (++t >= 45) {
      t = 0;
      ++pattern;
    }
    const bool acting = t >= 25;
    std::fill(effectors.begin(), effectors.end(), 0.0f);
    if (acting) effectors[pattern % static_cast<uint64_t>(k)] = static_cast<float>(p.context.action_gain);
    win.Push(PatternFrame(pattern % 5000, t, 0.15, g), 0.0f, effectors, acting ? 1.0f : 0.0f);
    std::copy(win.vector().begin(), win.vector().end(), ctx.begin());
    audio::ZeroChannel(layout, ctx, acting ? audio::Channel::kAudition : audio::Channel::kAction);
    const int a = act(g);
    std::fill(action.begin(), action.end(), 0.0f);
    if (a > 0) action[static_cast<size_t>(a - 1)] = 1.0f;
    for (size_t j = 0; j < sens.size(); ++j) sens[j] = ctx[j];  // any S floats of the context
    std::copy(action.begin(), action.end(), y.begin());
    std::copy(sens.begin(), sens.end(), y.begin() + k);
    for (const auto& [name, tree] : trees) {
      StatusOr<LearnResult> r = Status::Internal("unset");
      if (name == "l2.p") {
        const auto& c = centres[i % centres.size()];
        std::vector<float> x2(c.size());
        for (size_t j = 0; j < c.size(); ++j) x2[j] = static_cast<float>(c[j] + 0.6 * nd(g));
        r = tree->Learn(x2, y);
      } else {
        r = tree->Learn(ctx, y);
      }
      if (!r.ok()) return r.status();
      PrimedList list(tree->Payload(r.value().prototype), pl);
      if (list.size() == 0) list.Add(action, static_cast<float>(0.5 * (a > 0)), sens);
    }
  }
  return Status::Ok();
}

double Percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())));
  return v[i];
}

StatusOr<Result> RunOne(uint64_t n, bool nn, int ticks) {
  CoreConfig c;
  c.effectors = 4;
  c.ablate.ihdr = nn;
  RegressorTimes tree_times;  // every tree's Retrieve and Learn, summed
  RegressorFactory base = MakeTreeFactory("");
  RegressorFactory timed = [&](const TreeSpec& spec) -> StatusOr<std::unique_ptr<Regressor>> {
    auto r = base(spec);
    if (!r.ok()) return r.status();
    return std::unique_ptr<Regressor>(new TimedRegressor(std::move(r).value(), &tree_times));
  };
  auto core_or = TwoLevelCore::Create(c, timed);
  if (!core_or.ok()) return core_or.status();
  auto core = std::move(core_or).value();
  Result res;
  res.n = n;
  res.kind = nn ? "nn" : "ihdr";
  res.ticks = ticks;
  const auto f0 = std::chrono::steady_clock::now();
  SAIL_RETURN_IF_ERROR(Fill(core->Trees(), n, c.effectors, c.params));
  res.fill_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - f0).count();
  // A session: pattern (25 ticks), imposed action (20), silence (40), repeated.
  std::mt19937_64 g(7);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<double> us, own, cpu, calm;
  us.reserve(static_cast<size_t>(ticks));
  own.reserve(static_cast<size_t>(ticks));
  for (int t = 0; t < ticks; ++t) {
    const int phase = t % 85;
    std::array<float, 13> audio{};
    if (phase < 25) {
      audio = PatternFrame(static_cast<uint64_t>(t / 85) % 7, phase, 0.15, g);
    } else {
      for (float& v : audio) v = static_cast<float>(0.02 * nd(g));
    }
    CoreInput in;
    in.audio = audio;
    in.imposed_action = (phase >= 25 && phase < 45) ? 1 + (t / 85) % 4 : 0;
    in.reward = (phase == 50 && (t / 85) % 5 == 4) ? -1 : 0;
    CoreTelemetry tel;
    tree_times = RegressorTimes{};
    rusage ru0{}, ru1{};
    getrusage(RUSAGE_THREAD, &ru0);
    timespec c0{}, c1{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c0);
    const auto t0 = std::chrono::steady_clock::now();
    SAIL_RETURN_IF_ERROR(core->Tick(in, &tel));
    const double tick_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &c1);
    getrusage(RUSAGE_THREAD, &ru1);
    us.push_back(tick_us);
    own.push_back(tick_us - tree_times.total_ns() / 1000.0);
    cpu.push_back(1e6 * static_cast<double>(c1.tv_sec - c0.tv_sec) + 1e-3 * static_cast<double>(c1.tv_nsec - c0.tv_nsec));
    if (ru1.ru_nivcsw != ru0.ru_nivcsw) {
      ++res.preempted;
    } else {
      calm.push_back(tick_us);
    }
  }
  res.cpu_p50_us = Percentile(cpu, 0.50);
  res.cpu_p99_us = Percentile(cpu, 0.99);
  res.cpu_max_us = *std::max_element(cpu.begin(), cpu.end());
  if (!calm.empty()) {
    res.calm_p99_us = Percentile(calm, 0.99);
    res.calm_max_us = *std::max_element(calm.begin(), calm.end());
  }
  res.p50_us = Percentile(us, 0.50);
  res.p99_us = Percentile(us, 0.99);
  res.max_us = *std::max_element(us.begin(), us.end());
  res.own_p50_us = Percentile(own, 0.50);
  res.own_p99_us = Percentile(own, 0.99);
  double sum = 0;
  for (double v : us) sum += v;
  res.mean_us = sum / static_cast<double>(us.size());
  int i = 0;
  for (const auto& [name, tree] : core->Trees()) {
    const TreeStats st = tree->Stats();
    res.prototypes_after[i++] = st.prototypes;
    res.memory_bytes += st.memory_bytes;
  }
  return res;
}

}  // namespace
}  // namespace sail::engine

int main(int argc, char** argv) {
  CLI::App app{"agent_bench: the two-level agent's tick at 1e4/1e5/1e6 prototypes per tree"};
  std::vector<uint64_t> sizes = {10000, 100000, 1000000};
  int ticks = 3000;
  std::string regressor = "ihdr", json_path;
  app.add_option("--sizes", sizes, "prototypes per tree")->delimiter(',');
  app.add_option("--ticks", ticks, "timed ticks per size")->check(CLI::PositiveNumber);
  app.add_option("--regressor", regressor, "ihdr | nn")->check(CLI::IsMember({"ihdr", "nn"}));
  app.add_option("--json", json_path, "write the results here");
  CLI11_PARSE(app, argc, argv);
  nlohmann::json out = nlohmann::json::array();
  std::printf("%-5s %9s %8s %9s %9s %9s %9s %10s %10s %9s %9s %9s %9s %10s %10s %12s %s\n", "kind", "N/tree",
              "fill_s", "p50_us", "p99_us", "mean_us", "max_us", "own_p50", "own_p99", "cpu_p50", "cpu_p99", "cpu_max",
              "preempt", "calm_p99", "calm_max", "memory_MB", "budget 18.1 ms");
  for (uint64_t n : sizes) {
    auto r = sail::engine::RunOne(n, regressor == "nn", ticks);
    if (!r.ok()) {
      std::fprintf(stderr, "agent_bench: N=%llu: %s\n", static_cast<unsigned long long>(n),
                   r.status().ToString().c_str());
      return 1;
    }
    const auto& v = r.value();
    std::printf("%-5s %9llu %8.1f %9.1f %9.1f %9.1f %9.1f %10.1f %10.1f %9.1f %9.1f %9.1f %9d %10.1f %10.1f %12.1f %s\n",
                v.kind.c_str(), static_cast<unsigned long long>(v.n), v.fill_s, v.p50_us, v.p99_us, v.mean_us,
                v.max_us, v.own_p50_us, v.own_p99_us, v.cpu_p50_us, v.cpu_p99_us, v.cpu_max_us, v.preempted,
                v.calm_p99_us, v.calm_max_us,
                static_cast<double>(v.memory_bytes) / 1048576.0, v.p99_us < 18100 ? "ok" : "OVER");
    std::fflush(stdout);
    out.push_back({{"kind", v.kind}, {"prototypes_per_tree", v.n}, {"fill_seconds", v.fill_s},
                   {"ticks", v.ticks}, {"p50_us", v.p50_us}, {"p99_us", v.p99_us}, {"mean_us", v.mean_us},
                   {"max_us", v.max_us}, {"own_p50_us", v.own_p50_us}, {"own_p99_us", v.own_p99_us},
                   {"cpu_p50_us", v.cpu_p50_us}, {"cpu_p99_us", v.cpu_p99_us}, {"cpu_max_us", v.cpu_max_us},
                   {"preempted_ticks", v.preempted}, {"calm_p99_us", v.calm_p99_us}, {"calm_max_us", v.calm_max_us},
                   {"memory_bytes", v.memory_bytes},
                   {"prototypes_after", {v.prototypes_after[0], v.prototypes_after[1], v.prototypes_after[2]}}});
  }
  if (!json_path.empty()) {
    std::ofstream f(json_path);
    f << out.dump(2) << "\n";
    if (!f) {
      std::fprintf(stderr, "agent_bench: cannot write %s\n", json_path.c_str());
      return 1;
    }
  }
  return 0;
}
