// row_sketch_bench: the one-off and per-call costs of IHDR's row sketch
// (engine/ihdr/row_sketch.h; docs/ihdr.md "Session 18"), apart from a tree:
//   - making the basis from the first 1,024 rows (once per open, or when a
//     growing store first holds them);
//   - sketching every row at open (one GEMM per 256 rows), per million rows;
//   - a query's sketch (one 31 × x_dim GEMV), and a row's lower bound.
// Rows are a low-rank model with noise (so the basis captures enough of the
// variance to switch the sketch on); the arithmetic does not depend on them.
// The store is anonymous memory: reopening a file-backed tree from a cold
// page cache adds the reading of its rows, not measured here.
//
//   taskset -c 0 build/release/bench/ihdr/row_sketch_bench [--rows 1000000]
//       [--dim 540] [--json FILE]
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "engine/ihdr/arena.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/prototype_store.h"
#include "engine/ihdr/row_sketch.h"

namespace {

using Clock = std::chrono::steady_clock;
using sail::engine::ihdr::Arena;
using sail::engine::ihdr::ArenaSpec;
using sail::engine::ihdr::PrototypeStore;
using sail::engine::ihdr::RowSketch;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"row_sketch_bench: the row sketch's one-off and per-call costs"};
  uint64_t rows = 1000000;
  uint32_t dim = 540;
  std::string json_path;
  app.add_option("--rows", rows, "rows in the store (sketched at once, as at open)");
  app.add_option("--dim", dim, "x_dim (>= RowSketch::kMinDim)")->check(CLI::Range(RowSketch::kMinDim, 4096u));
  app.add_option("--json", json_path, "where to write the JSON results");
  CLI11_PARSE(app, argc, argv);
  if (rows < RowSketch::kMinRows) {
    std::fprintf(stderr, "row_sketch_bench: --rows must be at least %llu\n",
                 static_cast<unsigned long long>(RowSketch::kMinRows));
    return 2;
  }

  const sail::engine::RegressorShape shape{dim, 1, 0};
  ArenaSpec spec{};
  std::memcpy(spec.magic, sail::engine::ihdr::kPrototypeMagic, 8);
  spec.format_version = spec.oldest_readable = sail::engine::ihdr::kModelFormatVersion;
  spec.stride = PrototypeStore::StrideFor(shape);
  auto arena = Arena::Create(sail::engine::ihdr::DefaultFileSystem(), "", spec, {});
  if (!arena.ok()) {
    std::fprintf(stderr, "row_sketch_bench: %s\n", arena.status().ToString().c_str());
    return 1;
  }
  PrototypeStore store(shape, std::move(arena).value());
  std::mt19937_64 rng(7);
  std::normal_distribution<float> g(0.0f, 1.0f);
  constexpr uint32_t kRank = 16;
  std::vector<float> dirs(size_t{kRank} * dim);
  for (float& v : dirs) v = g(rng);
  std::vector<float> x(dim);
  const std::vector<float> y{0.0f};
  for (uint64_t i = 0; i < rows; ++i) {
    for (uint32_t k = 0; k < dim; ++k) x[k] = 0.3f * g(rng);
    for (uint32_t r = 0; r < kRank; ++r) {
      const float a = 3.0f * g(rng);
      for (uint32_t k = 0; k < dim; ++k) x[k] += a * dirs[size_t{r} * dim + k];
    }
    auto id = store.Create(x, y, 0);
    if (!id.ok()) {
      std::fprintf(stderr, "row_sketch_bench: %s\n", id.status().ToString().c_str());
      return 1;
    }
  }

  // The basis, as at open (from the first 4,096 rows), and every row.
  RowSketch sketch(dim, true);
  const auto t0 = Clock::now();
  sketch.CatchUp(store);
  const auto t1 = Clock::now();
  if (!sketch.ready()) {
    std::fprintf(stderr, "row_sketch_bench: the basis captured %.3f, below %.2f; nothing to measure\n",
                 sketch.captured(), RowSketch::kMinCaptured);
    return 1;
  }
  // A growing tree's one-off step: the basis from the first 1,024 rows, and
  // the sketches of those rows.
  auto small = Arena::Create(sail::engine::ihdr::DefaultFileSystem(), "", spec, {});
  if (!small.ok()) {
    std::fprintf(stderr, "row_sketch_bench: %s\n", small.status().ToString().c_str());
    return 1;
  }
  PrototypeStore first(shape, std::move(small).value());
  for (uint64_t i = 0; i < RowSketch::kMinRows; ++i) {
    if (!first.Create({store.x(i), dim}, y, 0).ok()) return 1;
  }
  RowSketch grow(dim, true);
  const auto t2 = Clock::now();
  grow.CatchUp(first);
  const auto t3 = Clock::now();

  // Per call: a query's sketch, and the lower bounds of random rows (drawn
  // beforehand, so that the timing holds the sketch reads only).
  constexpr int kQueries = 20000;
  constexpr size_t kBounds = 512000;
  std::uniform_int_distribution<uint64_t> pick(0, rows - 1);
  std::vector<uint32_t> qids(kQueries), ids(kBounds);
  for (auto& id : qids) id = static_cast<uint32_t>(pick(rng));
  for (auto& id : ids) id = static_cast<uint32_t>(pick(rng));
  double sink = 0;
  const auto t4 = Clock::now();
  for (uint32_t id : qids) sketch.Query(store.x(id));
  const auto t5 = Clock::now();
  for (uint32_t id : ids) sink += sketch.LowerBoundOf(id);
  const auto t6 = Clock::now();

  const double open_ms = Ms(t1 - t0), basis_ms = Ms(t3 - t2);
  const double query_us = Ms(t5 - t4) * 1000.0 / kQueries;
  const double bound_ns = Ms(t6 - t5) * 1e6 / static_cast<double>(kBounds);
  std::printf("rows %llu, dim %u: captured %.3f\n", static_cast<unsigned long long>(rows), dim, sketch.captured());
  std::printf("open (the basis, then every row; an anonymous arena in memory): %.1f ms = %.2f s per 10^6 rows\n",
              open_ms, open_ms / 1000.0 * 1e6 / static_cast<double>(rows));
  std::printf("a growing tree's one-off step (basis and sketches of the first %llu rows): %.1f ms\n",
              static_cast<unsigned long long>(RowSketch::kMinRows), basis_ms);
  std::printf("query sketch: %.2f us; lower bound of a random row: %.1f ns (checksum %.3g)\n", query_us, bound_ns,
              sink);
  if (!json_path.empty()) {
    nlohmann::json j = {{"rows", rows},
                        {"dim", dim},
                        {"captured", sketch.captured()},
                        {"open_ms", open_ms},
                        {"open_s_per_million_rows", open_ms / 1000.0 * 1e6 / static_cast<double>(rows)},
                        {"basis_ms_at_min_rows", basis_ms},
                        {"query_sketch_us", query_us},
                        {"lower_bound_ns", bound_ns}};
    std::ofstream(json_path) << j.dump(2) << "\n";
  }
  return 0;
}
