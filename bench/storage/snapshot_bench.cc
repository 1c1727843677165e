// snapshot_bench: what a snapshot costs as a function of the pages that
// changed, at a large memory size (issue 6, "it must show" 2 and 3).
//
//   snapshot_bench [--dir DIR] [--memory-mb 1024] [--files 4] [--page-size 4096]
//                  [--dirty-pct 0.1,1,3,5] [--pattern scattered|clustered] [--rounds 3]
//                  [--pages-per-block 256] [--json FILE]
//
// Builds --files memory-mapped files totalling --memory-mb of non-zero
// pseudo-random bytes (the worst case: nothing is a zero page), takes a base
// snapshot, then for each dirty percentage dirties that share of the pages
// (one 8-byte store per page; scattered = uniformly random pages, clustered =
// runs of 64 pages) and times SnapshotStore::Create (write + fdatasync +
// rename + fsync dir + SQLite FULL commit). Then it times a rollback to the
// base snapshot, its undo, a crash-recovery restore (every live page compared)
// and a full verify. Prints a table and writes JSON. Real files, real fsyncs:
// run on the disk you care about, with the machine otherwise quiet.
#include <algorithm>
#include <chrono>
#include <ctime>
#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "storage/paged_file.h"
#include "storage/snapshot_store.h"
#include "util/env.h"

namespace {

using sail::Env;
using sail::Status;
using namespace sail::storage;

double Ms(std::chrono::steady_clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

// CPU time of this process (user + system), to separate our work from
// waiting for the disk or for a CPU on a loaded machine.
double CpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e3 + static_cast<double>(ts.tv_nsec) / 1e6;
}

[[noreturn]] void Die(const std::string& what, const Status& s) {
  std::fprintf(stderr, "snapshot_bench: %s: %s\n", what.c_str(), s.ToString().c_str());
  std::exit(1);
}

struct Args {
  std::string dir;
  uint64_t memory_mb = 1024;
  int files = 4;
  uint32_t page_size = 4096;
  std::vector<double> dirty_pct = {0.1, 1, 3, 5};
  std::string pattern = "scattered";
  int rounds = 3;
  uint32_t pages_per_block = SnapshotStoreOptions{}.pages_per_block;
  std::string json;
};

Args Parse(int argc, char** argv) {
  Args a;
  const char* tmp = std::getenv("TMPDIR");
  a.dir = std::string(tmp != nullptr ? tmp : "/tmp") + "/sail-snapshot-bench";
  for (int i = 1; i < argc; ++i) {
    std::string k = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "snapshot_bench: %s needs a value\n", k.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (k == "--dir") a.dir = next();
    else if (k == "--memory-mb") a.memory_mb = std::stoull(next());
    else if (k == "--files") a.files = std::stoi(next());
    else if (k == "--page-size") a.page_size = static_cast<uint32_t>(std::stoul(next()));
    else if (k == "--pattern") a.pattern = next();
    else if (k == "--rounds") a.rounds = std::stoi(next());
    else if (k == "--pages-per-block") a.pages_per_block = static_cast<uint32_t>(std::stoul(next()));
    else if (k == "--json") a.json = next();
    else if (k == "--dirty-pct") {
      a.dirty_pct.clear();
      std::stringstream ss(next());
      std::string item;
      while (std::getline(ss, item, ',')) a.dirty_pct.push_back(std::stod(item));
    } else {
      std::fprintf(stderr, "snapshot_bench: unknown option %s\n", k.c_str());
      std::exit(2);
    }
  }
  if (a.files < 1 || a.memory_mb < 1 || (a.pattern != "scattered" && a.pattern != "clustered")) {
    std::fprintf(stderr, "snapshot_bench: bad arguments\n");
    std::exit(2);
  }
  return a;
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = Parse(argc, argv);
  Env* env = Env::Default();
  std::error_code ec;
  std::filesystem::remove_all(a.dir, ec);
  const std::string live_dir = a.dir + "/live";
  if (Status s = env->CreateDirIfMissing(a.dir); !s.ok()) Die("mkdir", s);
  if (Status s = env->CreateDirIfMissing(live_dir); !s.ok()) Die("mkdir", s);

  const uint64_t total = a.memory_mb << 20;
  const uint64_t per_file = total / static_cast<uint64_t>(a.files) / a.page_size * a.page_size;
  std::vector<std::unique_ptr<MappedPagedFile>> files;
  auto open_files = [&] {
    files.clear();
    for (int i = 0; i < a.files; ++i) {
      auto f = MappedPagedFile::Open(env, live_dir, "arena" + std::to_string(i), a.page_size);
      if (!f.ok()) Die("open file", f.status());
      files.push_back(std::move(*f));
    }
  };
  open_files();
  std::mt19937_64 rng(20071001);
  for (auto& f : files) {
    if (Status s = f->Resize(per_file); !s.ok()) Die("resize", s);
    auto* p = reinterpret_cast<uint64_t*>(f->data());
    uint64_t x = rng() | 1;
    for (uint64_t i = 0; i < per_file / 8; ++i) {
      x ^= x << 13, x ^= x >> 7, x ^= x << 17;
      p[i] = x;
    }
  }
  // Write the 1 GiB fill back now: left to the kernel's flusher it would
  // compete with the measured fdatasyncs for the next minute (an artefact of
  // the benchmark's bulk fill; a learning agent dirties a few MB per minute).
  for (auto& f : files) {
    if (Status s = f->Sync(); !s.ok()) Die("msync", s);
  }
  std::vector<PagedFile*> ptrs;
  for (auto& f : files) ptrs.push_back(f.get());
  const uint64_t pages_per_file = per_file / a.page_size;
  const uint64_t pages = pages_per_file * files.size();

  SnapshotStoreOptions opts;
  opts.pages_per_block = a.pages_per_block;
  auto store_or = SnapshotStore::Open(env, a.dir + "/store", opts);
  if (!store_or.ok()) Die("open store", store_or.status());
  auto store = std::move(*store_or);

  int64_t tick = 0;
  double last_cpu_ms = 0;
  auto snap = [&](const std::string& label, CreateStats* st) {
    SnapshotMeta m;
    m.label = label;
    m.tick = ++tick;
    const double c0 = CpuMs();
    auto t0 = std::chrono::steady_clock::now();
    auto r = store->Create(ptrs, m, true, st);
    auto t1 = std::chrono::steady_clock::now();
    last_cpu_ms = CpuMs() - c0;
    if (!r.ok()) Die("create", r.status());
    return std::make_pair(*r, Ms(t1 - t0));
  };

  std::printf("memory: %" PRIu64 " MiB in %d files, page %u B, %" PRIu64 " pages, %u pages/index block, pattern %s, dir %s\n",
              (per_file * files.size()) >> 20, a.files, a.page_size, pages, a.pages_per_block, a.pattern.c_str(),
              a.dir.c_str());
  CreateStats base_st;
  auto [base, base_ms] = snap("base", &base_st);
  std::printf("base snapshot (all pages): %.0f ms, %" PRIu64 " MiB written\n", base_ms, base_st.segment_bytes >> 20);

  std::string json = "{\"memory_bytes\":" + std::to_string(per_file * files.size()) +
                     ",\"page_size\":" + std::to_string(a.page_size) +
                     ",\"pages_per_block\":" + std::to_string(a.pages_per_block) + ",\"pattern\":\"" + a.pattern +
                     "\",\"base_ms\":" + std::to_string(base_ms) + ",\"runs\":[";
  std::printf("\n%9s %9s %12s %12s %10s %10s %10s %10s %10s %10s\n", "dirty%", "pages", "written MiB", "written %",
              "ms p50", "ms max", "cpu ms p50", "blocks", "capture ms", "commit ms");
  bool first_run = true;
  SnapshotRow last_row = base;
  for (double pct : a.dirty_pct) {
    const uint64_t n = std::max<uint64_t>(1, static_cast<uint64_t>(static_cast<double>(pages) * pct / 100.0));
    std::vector<double> ms, cpu;
    CreateStats st;
    double capture_ms = 0, commit_ms = 0;
    for (int r = 0; r <= a.rounds; ++r) {
      uint64_t done = 0;
      while (done < n) {
        const uint64_t run = a.pattern == "clustered" ? std::min<uint64_t>(64, n - done) : 1;
        const uint64_t g = rng() % pages;
        const uint64_t fi = g / pages_per_file;
        const uint64_t start = std::min(g % pages_per_file, pages_per_file - run);
        for (uint64_t k = 0; k < run; ++k) {
          const uint64_t v = rng();
          files[fi]->Write((start + k) * a.page_size + (v % (a.page_size / 8)) * 8,
                           std::string_view(reinterpret_cast<const char*>(&v), 8));
        }
        done += run;
      }
      if (r == a.rounds) {
        // One more round through the two-phase API: what the tick loop waits
        // for (Capture) and what a background thread then does (Commit).
        SnapshotMeta m;
        m.tick = ++tick;
        auto c0 = std::chrono::steady_clock::now();
        auto pending = store->Capture(ptrs, m);
        auto c1 = std::chrono::steady_clock::now();
        if (!pending.ok()) Die("capture", pending.status());
        auto row = store->Commit(std::move(*pending));
        auto c2 = std::chrono::steady_clock::now();
        if (!row.ok()) Die("commit", row.status());
        capture_ms = Ms(c1 - c0);
        commit_ms = Ms(c2 - c1);
        last_row = *row;
        break;
      }
      auto [row, t] = snap("dirty", &st);
      ms.push_back(t);
      cpu.push_back(last_cpu_ms);
      last_row = row;
    }
    std::sort(ms.begin(), ms.end());
    std::sort(cpu.begin(), cpu.end());
    const double p50 = ms[ms.size() / 2];
    const double cpu50 = cpu[cpu.size() / 2];
    const double written_pct = 100.0 * static_cast<double>(st.segment_bytes) / static_cast<double>(per_file * files.size());
    std::printf("%9.2f %9" PRIu64 " %12.1f %12.2f %10.1f %10.1f %10.1f %10" PRIu64 " %10.1f %10.1f\n", pct,
                st.pages_written, static_cast<double>(st.segment_bytes) / (1 << 20), written_pct, p50, ms.back(), cpu50,
                st.blocks_written, capture_ms, commit_ms);
    json += std::string(first_run ? "" : ",") + "{\"dirty_pct\":" + std::to_string(pct) +
            ",\"pages_written\":" + std::to_string(st.pages_written) +
            ",\"bytes_written\":" + std::to_string(st.segment_bytes) + ",\"written_pct\":" +
            std::to_string(written_pct) + ",\"ms_p50\":" + std::to_string(p50) + ",\"ms_max\":" +
            std::to_string(ms.back()) + ",\"cpu_ms_p50\":" + std::to_string(cpu50) +
            ",\"capture_ms\":" + std::to_string(capture_ms) + ",\"commit_ms\":" + std::to_string(commit_ms) + "}";
    first_run = false;
  }

  auto reopen = [&] {
    files.clear();
    open_files();
    ptrs.clear();
    for (auto& f : files) ptrs.push_back(f.get());
  };
  SnapshotMeta cur;
  cur.tick = ++tick;
  // Rollback to the previous snapshot (one round of the last dirty share differs).
  auto prev = store->Get(last_row.parent.value_or(base.id));
  if (!prev.ok()) Die("get", prev.status());
  RestoreStats rs_prev;
  auto t0 = std::chrono::steady_clock::now();
  auto undo_prev = store->Rollback(prev->id, ptrs, live_dir, cur, &rs_prev);
  auto t1 = std::chrono::steady_clock::now();
  if (!undo_prev.ok()) Die("rollback", undo_prev.status());
  const double rollback_prev_ms = Ms(t1 - t0);
  reopen();
  RestoreStats rs_prev_undo;
  t0 = std::chrono::steady_clock::now();
  auto redo_prev = store->Rollback(undo_prev->id, ptrs, live_dir, cur, &rs_prev_undo);
  t1 = std::chrono::steady_clock::now();
  if (!redo_prev.ok()) Die("undo rollback", redo_prev.status());
  const double undo_prev_ms = Ms(t1 - t0);
  reopen();
  // Rollback to the base (everything dirtied since must be rewritten), then undo.
  RestoreStats rs;
  t0 = std::chrono::steady_clock::now();
  auto undo = store->Rollback(base.id, ptrs, live_dir, cur, &rs);
  t1 = std::chrono::steady_clock::now();
  if (!undo.ok()) Die("rollback", undo.status());
  const double rollback_ms = Ms(t1 - t0);
  reopen();
  RestoreStats rs2;
  t0 = std::chrono::steady_clock::now();
  auto redo = store->Rollback(undo->id, ptrs, live_dir, cur, &rs2);
  t1 = std::chrono::steady_clock::now();
  if (!redo.ok()) Die("undo rollback", redo.status());
  const double undo_ms = Ms(t1 - t0);
  files.clear();
  // Crash recovery: compare every live page with the head's checksums.
  RestoreStats rs3;
  t0 = std::chrono::steady_clock::now();
  if (Status s = store->Restore(undo->id, live_dir, 0, &rs3); !s.ok()) Die("restore", s);
  t1 = std::chrono::steady_clock::now();
  const double recover_ms = Ms(t1 - t0);
  VerifyReport vr;
  t0 = std::chrono::steady_clock::now();
  if (Status s = store->Verify(0, &vr); !s.ok()) Die("verify", s);
  t1 = std::chrono::steady_clock::now();
  const double verify_ms = Ms(t1 - t0);
  GcStats gc;
  if (Status s = store->Retain(3, &gc); !s.ok()) Die("retain", s);
  // Space: compaction of segments less than half referenced, then the live size.
  CompactStats cs;
  t0 = std::chrono::steady_clock::now();
  if (Status s = store->Compact(0.5, &cs); !s.ok()) Die("compact", s);
  t1 = std::chrono::steady_clock::now();
  const double compact_ms = Ms(t1 - t0);
  GcStats gc2;
  if (Status s = store->CollectGarbage(&gc2); !s.ok()) Die("gc", s);

  std::printf("\nrollback to previous snapshot: %.0f ms (%" PRIu64 " pages rewritten); undo: %.0f ms (%" PRIu64 " pages)\n",
              rollback_prev_ms, rs_prev.pages_written, undo_prev_ms, rs_prev_undo.pages_written);
  std::printf("rollback to base: %.0f ms (%" PRIu64 " pages rewritten); undo: %.0f ms (%" PRIu64 " pages)\n",
              rollback_ms, rs.pages_written, undo_ms, rs2.pages_written);
  std::printf("recovery restore (every page compared): %.0f ms (%" PRIu64 " pages compared, %" PRIu64 " written)\n",
              recover_ms, rs3.pages_compared, rs3.pages_written);
  std::printf("verify all: %.0f ms (%" PRIu64 " MiB read)\n", verify_ms, vr.bytes_checked >> 20);
  std::printf("retain 3: %" PRIu64 " snapshots deleted, %" PRIu64 " segments freed (%" PRIu64 " MiB); live %" PRIu64
              " MiB in %" PRIu64 " segments, of which %" PRIu64 " MiB referenced pages\n",
              gc.snapshots_deleted, gc.segments_deleted, gc.bytes_freed >> 20, gc.bytes_live >> 20, gc.segments_live,
              gc.live_page_bytes >> 20);
  std::printf("compact(0.5): %.0f ms, %" PRIu64 " segments, %" PRIu64 " pages copied, %" PRIu64
              " MiB written; store now %" PRIu64 " MiB for %" PRIu64 " MiB of referenced pages\n",
              compact_ms, cs.segments_compacted, cs.pages_copied, cs.bytes_written >> 20, gc2.bytes_live >> 20,
              gc2.live_page_bytes >> 20);
  json += "],\"compact_ms\":" + std::to_string(compact_ms) + ",\"store_bytes_after_compact\":" +
          std::to_string(gc2.bytes_live) + ",\"rollback_prev_ms\":" + std::to_string(rollback_prev_ms) + ",\"rollback_prev_pages\":" +
          std::to_string(rs_prev.pages_written) + ",\"undo_prev_ms\":" + std::to_string(undo_prev_ms) +
          ",\"rollback_ms\":" + std::to_string(rollback_ms) + ",\"rollback_pages\":" + std::to_string(rs.pages_written) +
          ",\"undo_ms\":" + std::to_string(undo_ms) + ",\"recover_ms\":" + std::to_string(recover_ms) +
          ",\"verify_ms\":" + std::to_string(verify_ms) + ",\"store_live_bytes\":" + std::to_string(gc.bytes_live) +
          ",\"store_referenced_page_bytes\":" + std::to_string(gc.live_page_bytes) + "}\n";
  if (!a.json.empty()) {
    if (Status s = env->WriteFileAtomically(a.json, json); !s.ok()) Die("write json", s);
  }
  std::printf("%s", json.c_str());
  store.reset();
  std::filesystem::remove_all(a.dir, ec);
  return 0;
}
