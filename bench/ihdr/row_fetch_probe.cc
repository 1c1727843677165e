// row_fetch_probe: what one query's prototype reads cost on this machine, as
// a function of the memory they are drawn from (docs/ihdr.md, "Shortfalls",
// session 17). It stands apart from IHDR: a buffer of fixed-stride rows, and
// per "query" the squared distances of a vector to R rows at random indices
// (the first lines of all R requested first, as IhdrRegressor::ScanForNearer
// does). Reported: p50 µs per query for each buffer size, row size and page
// mode, so that the cached and the DRAM cost of a row can be read off.
//
//   taskset -c 0 build/release/bench/ihdr/row_fetch_probe
//       [--mb 30,60,100,200,400,800,3200] [--row-bytes 2240,1120,576,128]
//       [--rows 220] [--queries 3000] [--huge 0,1] [--json FILE]
//
// --huge 1 asks for transparent huge pages (madvise(MADV_HUGEPAGE) before
// the first touch); the JSON records how much of the buffer got them.
#include <sys/mman.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

namespace {

constexpr size_t kHuge = size_t{2} << 20;

// AnonHugePages of this process, in kB (0 when the kernel does not say).
long AnonHugeKb() {
  std::FILE* f = std::fopen("/proc/self/smaps_rollup", "r");
  if (f == nullptr) return 0;
  char line[256];
  long kb = 0;
  while (std::fgets(line, sizeof line, f) != nullptr)
    if (std::strncmp(line, "AnonHugePages:", 14) == 0) kb = std::atol(line + 14);
  std::fclose(f);
  return kb;
}

// Eight independent partial sums, so that the loop is bound by loads, not by
// the latency of one chain of additions.
float SquaredDistance(const float* a, const float* b, size_t n) {
  float s[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  size_t i = 0;
  for (; i + 8 <= n; i += 8)
    for (size_t k = 0; k < 8; ++k) {
      const float d = a[i + k] - b[i + k];
      s[k] += d * d;
    }
  for (; i < n; ++i) {
    const float d = a[i] - b[i];
    s[0] += d * d;
  }
  return ((s[0] + s[1]) + (s[2] + s[3])) + ((s[4] + s[5]) + (s[6] + s[7]));
}

struct Result {
  double mb = 0;
  size_t row_bytes = 0;
  int huge = 0;
  double p50_us = 0, p99_us = 0;
  long anon_huge_kb = 0;
};

// Returns false (and says why) when the buffer cannot be mapped.
bool Probe(double mb, size_t row_bytes, int huge, size_t rows_per_query, size_t queries, Result& out) {
  const size_t bytes = static_cast<size_t>(mb * 1048576.0) / row_bytes * row_bytes;
  const size_t rows = bytes / row_bytes;
  if (rows < rows_per_query) {
    std::fprintf(stderr, "row_fetch_probe: %.0f MB holds fewer than %zu rows of %zu B\n", mb, rows_per_query, row_bytes);
    return false;
  }
  void* m = mmap(nullptr, bytes + kHuge, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE, -1, 0);
  if (m == MAP_FAILED) {
    std::fprintf(stderr, "row_fetch_probe: mmap of %zu bytes: %s\n", bytes, std::strerror(errno));
    return false;
  }
  auto* base = reinterpret_cast<std::byte*>((reinterpret_cast<uintptr_t>(m) + kHuge - 1) & ~uintptr_t{kHuge - 1});
  if (huge != 0) (void)madvise(base, bytes, MADV_HUGEPAGE);
  const size_t dim = row_bytes / 4;
  std::mt19937 fill(7);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  for (size_t r = 0; r < rows; ++r) {
    float* row = reinterpret_cast<float*>(base + r * row_bytes);
    for (size_t k = 0; k < dim; k += 16) row[k] = u(fill);  // every line touched
  }
  std::vector<float> q(dim);
  for (float& v : q) v = u(fill);
  std::mt19937_64 pick(1);
  std::vector<size_t> ids(rows_per_query);
  std::vector<double> us;
  us.reserve(queries);
  volatile float sink = 0;
  for (size_t it = 0; it < queries; ++it) {
    for (size_t& id : ids) id = pick() % rows;
    const auto t0 = std::chrono::steady_clock::now();
    for (size_t id : ids)
      for (size_t o = 0; o < std::min<size_t>(256, row_bytes); o += 64) __builtin_prefetch(base + id * row_bytes + o);
    float s = 0;
    for (size_t id : ids) s += SquaredDistance(reinterpret_cast<const float*>(base + id * row_bytes), q.data(), dim);
    const auto t1 = std::chrono::steady_clock::now();
    sink = sink + s;
    us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  std::sort(us.begin(), us.end());
  out.mb = mb;
  out.row_bytes = row_bytes;
  out.huge = huge;
  out.p50_us = us[us.size() / 2];
  out.p99_us = us[us.size() * 99 / 100];
  out.anon_huge_kb = AnonHugeKb();
  munmap(m, bytes + kHuge);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"row_fetch_probe: the cost of a query's prototype reads by memory size"};
  std::vector<double> mbs{30, 60, 100, 200, 400, 800, 3200};
  std::vector<size_t> row_bytes{2240};
  std::vector<int> huge{0};
  size_t rows = 220, queries = 3000;
  std::string json_path;
  app.add_option("--mb", mbs, "buffer sizes, MB")->delimiter(',');
  app.add_option("--row-bytes", row_bytes, "row strides (a multiple of 4)")->delimiter(',');
  app.add_option("--rows", rows, "rows read per query");
  app.add_option("--queries", queries, "queries per configuration");
  app.add_option("--huge", huge, "0: 4 KB pages, 1: madvise(MADV_HUGEPAGE)")->delimiter(',');
  app.add_option("--json", json_path, "write the results here as JSON");
  CLI11_PARSE(app, argc, argv);
  if (rows == 0 || queries == 0) {
    std::fprintf(stderr, "row_fetch_probe: --rows and --queries must be positive\n");
    return 2;
  }
  for (size_t rb : row_bytes)
    if (rb < 64 || rb % 4 != 0) {
      std::fprintf(stderr, "row_fetch_probe: --row-bytes %zu: must be ≥ 64 and a multiple of 4\n", rb);
      return 2;
    }
  nlohmann::json results = nlohmann::json::array();
  std::printf("| MB | row bytes | huge | p50 µs / query | p99 µs | µs / row | AnonHugePages kB |\n|---|---|---|---|---|---|---|\n");
  int failed = 0;
  for (int h : huge)
    for (size_t rb : row_bytes)
      for (double mb : mbs) {
        Result r;
        if (!Probe(mb, rb, h, rows, queries, r)) {
          ++failed;
          continue;
        }
        std::printf("| %.0f | %zu | %d | %.1f | %.1f | %.3f | %ld |\n", r.mb, r.row_bytes, r.huge, r.p50_us, r.p99_us,
                    r.p50_us / static_cast<double>(rows), r.anon_huge_kb);
        std::fflush(stdout);
        results.push_back({{"mb", r.mb},
                           {"row_bytes", r.row_bytes},
                           {"huge", r.huge},
                           {"rows_per_query", rows},
                           {"queries", queries},
                           {"p50_us", r.p50_us},
                           {"p99_us", r.p99_us},
                           {"anon_huge_kb", r.anon_huge_kb}});
      }
  if (!json_path.empty()) {
    std::ofstream f(json_path);
    f << nlohmann::json{{"results", results}}.dump(2) << "\n";
    if (!f) {
      std::fprintf(stderr, "row_fetch_probe: cannot write %s\n", json_path.c_str());
      return 1;
    }
  }
  return failed == 0 ? 0 : 1;
}
