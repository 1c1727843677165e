// TickLoop's snapshot side (docs/storage.md §9c): create (capture on the tick
// thread, commit on a writer thread), rollback with undo, the loop's own
// state blob, and restart recovery from a snapshot row.
#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <utility>

#include <spdlog/spdlog.h>

#include "daemon/tick_loop.h"
#include "storage/pread_paged_file.h"
#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::daemon {
namespace {

using Clock = std::chrono::steady_clock;

double MsSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

// The loop blob (SaveLoopState), little-endian:
//   "SAILLOP1" | u32 version | u64 tick | i32 imposed action | i32 imposed
//   ticks left | i32 pending reward | f64 x3 arm joints | i32 arm last action |
//   i32 arm last primitive | i32 petal phase | u64 n | n x {u64 zeros,
//   u64 pos, [version 2: bool until idle, bool the arm moved in it],
//   f32s data} (buffered audio) | u64 Checksum64(all before)
// Version 2 added the flags: a silence "until idle" that a shutdown left
// half-played must still end at the same tick after the restart. Version 1
// blobs are read (no flags).
constexpr std::string_view kLoopMagic = "SAILLOP1";
constexpr uint32_t kLoopVersion = 2;
constexpr uint32_t kLoopMinVersion = 1;
// The snapshot's app_meta (BuildAppMeta):
//   "SAILDSN1" | u32 version | bytes agent blob (Agent::SaveState) |
//   bytes loop blob | bytes trees JSON (for `snapshot show`) | u64 Checksum64
constexpr std::string_view kMetaMagic = "SAILDSN1";
constexpr uint32_t kMetaVersion = 1;

// Checks magic, checksum and version (min_version..version); returns the
// body after the version, and the version in *got if given.
StatusOr<std::string_view> Unseal(std::string_view blob, std::string_view magic, uint32_t version,
                                  const char* what, uint32_t min_version = 0, uint32_t* got = nullptr) {
  if (min_version == 0) min_version = version;
  if (blob.size() < magic.size() + 4 + 8 || blob.substr(0, magic.size()) != magic) {
    return Status::Corruption(std::string(what) + ": not a " + std::string(magic) + " blob");
  }
  const std::string_view body = blob.substr(0, blob.size() - 8);
  StateReader tail(blob.substr(blob.size() - 8));
  uint64_t sum = 0;
  tail.GetU64(&sum);
  if (sum != Checksum64(body.data(), body.size())) return Status::Corruption(std::string(what) + ": bad checksum");
  StateReader r(body.substr(magic.size()));
  uint32_t v = 0;
  r.GetU32(&v);
  if (v < min_version || v > version) {
    return Status::InvalidArgument(std::string(what) + ": format version " + std::to_string(v) + " (this saild reads " +
                                   (min_version == version ? "" : std::to_string(min_version) + "..") +
                                   std::to_string(version) + ")");
  }
  if (got != nullptr) *got = v;
  return body.substr(magic.size() + 4);
}

struct AppMeta {
  std::string agent, loop, trees;
};

StatusOr<AppMeta> ParseAppMeta(std::string_view blob) {
  SAIL_ASSIGN_OR_RETURN(std::string_view body, Unseal(blob, kMetaMagic, kMetaVersion, "snapshot state"));
  StateReader r(body);
  AppMeta m;
  if (!r.GetBytes(&m.agent) || !r.GetBytes(&m.loop) || !r.GetBytes(&m.trees) || r.remaining() != 0) {
    return Status::Corruption("snapshot state: bad layout");
  }
  return m;
}

}  // namespace

nlohmann::json SnapshotTreesJson(std::string_view app_meta) {
  auto m = ParseAppMeta(app_meta);
  if (!m.ok()) return nullptr;
  return nlohmann::json::parse(m->trees, nullptr, /*allow_exceptions=*/false);
}

void TickLoop::AttachSnapshots(SnapshotBinding binding) {
  snap_ = std::move(binding);
  if (snap_.store != nullptr) {
    auto head = snap_.store->GetHead();
    if (head.ok() && head->has_value()) head_id_.store((*head)->snapshot_id);
    // The first capture after a start would otherwise fault its segment
    // buffer in on the tick thread (~0.6 s for 64 MB on the dev VM, §8c).
    // 1/16 of the trees holds any snapshot within issue 6's 5 % bar; a
    // bigger one grows the buffer as before.
    uint64_t memory = 0;
    for (const auto& t : agent_->Trees()) memory += t.stats.memory_bytes;
    if (buffer_warmer_.joinable()) buffer_warmer_.join();
    buffer_warmer_ = std::thread([store = snap_.store, bytes = static_cast<size_t>(memory / 16)] {
      store->PrepareCaptureBuffer(bytes);
    });
  }
}

std::string TickLoop::SaveLoopState() const {
  std::string out(kLoopMagic);
  StateWriter s;
  s.PutU32(kLoopVersion);
  s.PutU64(agent_->tick());
  s.PutU32(static_cast<uint32_t>(imposed_action_));
  s.PutU32(static_cast<uint32_t>(imposed_left_));
  s.PutU32(static_cast<uint32_t>(reward_));
  for (double q : arm_.joints()) s.PutF64(q);
  s.PutU32(static_cast<uint32_t>(arm_.last_action()));
  s.PutU32(static_cast<uint32_t>(arm_last_primitive_));
  s.PutU32(static_cast<uint32_t>(arm_phase_));
  s.PutU64(segments_.size());
  for (const Segment& seg : segments_) {
    s.PutU64(seg.zeros);
    s.PutU64(seg.pos);
    s.PutBool(seg.until_idle);
    s.PutBool(seg.moved);
    s.PutF32s(seg.data);
  }
  out += s.data();
  StateWriter c;
  c.PutU64(Checksum64(out.data(), out.size()));
  return out + c.data();
}

Status TickLoop::LoadLoopState(std::string_view blob) { return ParseLoopState(blob, agent_->tick(), /*apply=*/true); }

Status TickLoop::ParseLoopState(std::string_view blob, uint64_t expect_tick, bool apply) {
  uint32_t version = 0;
  SAIL_ASSIGN_OR_RETURN(std::string_view body,
                        Unseal(blob, kLoopMagic, kLoopVersion, "loop state", kLoopMinVersion, &version));
  StateReader r(body);
  uint64_t tick = 0, n = 0;
  uint32_t ia = 0, il = 0, rw = 0, la = 0, lp = 0, ph = 0;
  std::array<double, 3> q{};
  r.GetU64(&tick);
  r.GetU32(&ia);
  r.GetU32(&il);
  r.GetU32(&rw);
  for (double& v : q) r.GetF64(&v);
  r.GetU32(&la);
  r.GetU32(&lp);
  r.GetU32(&ph);
  r.GetU64(&n);
  if (!r.ok() || n > body.size()) return Status::Corruption("loop state: truncated header");
  const int k = effectors_;
  const auto in_range = [k](uint32_t v) { return static_cast<int>(v) >= 0 && static_cast<int>(v) <= k; };
  const int reward = static_cast<int>(rw);
  if (!in_range(ia) || static_cast<int>(il) < 0 || !in_range(la) || !in_range(lp) || reward < -1 || reward > 1 ||
      static_cast<int>(ph) < 0 || static_cast<int>(ph) >= arm_.config().steps_per_petal) {
    return Status::Corruption("loop state: a field is out of range");
  }
  std::deque<Segment> segs;
  uint64_t buffered = 0, real = 0;
  for (uint64_t i = 0; i < n; ++i) {
    Segment seg;
    uint64_t len = 0;
    if (!r.GetU64(&seg.zeros) || !r.GetU64(&seg.pos)) return Status::Corruption("loop state: truncated audio");
    if (version >= 2 && (!r.GetBool(&seg.until_idle) || !r.GetBool(&seg.moved))) {
      return Status::Corruption("loop state: bad audio segment flags");
    }
    // GetF32s wants the length up front: peek it.
    StateReader peek = r;
    if (!peek.GetU64(&len) || len > body.size()) return Status::Corruption("loop state: bad audio length");
    seg.data.resize(static_cast<size_t>(len));
    if (!r.GetF32s(seg.data)) return Status::Corruption("loop state: truncated audio");
    if ((seg.data.empty() && seg.pos > seg.zeros) || (!seg.data.empty() && (seg.zeros != 0 || seg.pos > len)) ||
        (seg.until_idle && !seg.data.empty())) {
      return Status::Corruption("loop state: bad audio segment");
    }
    buffered += seg.remaining();
    if (!seg.data.empty()) real += seg.remaining();
    segs.push_back(std::move(seg));
  }
  if (!r.ok() || r.remaining() != 0) return Status::Corruption("loop state: trailing bytes");
  if (tick != expect_tick) {
    return Status::FailedPrecondition("loop state is for tick " + std::to_string(tick) + " but the agent is at tick " +
                                      std::to_string(expect_tick));
  }
  if (!apply) return Status::Ok();
  // All checked: apply.
  imposed_action_ = static_cast<int>(ia);
  imposed_left_ = static_cast<int>(il);
  reward_ = reward;
  // The arm: replay the petal to its phase (only the last primitive's phase
  // matters: switching primitive restarts a petal), then put the pose back.
  arm_ = sim::Arm(arm_.config());
  if (lp != 0) {
    const int steps = ph == 0 ? arm_.config().steps_per_petal : static_cast<int>(ph);
    for (int i = 0; i < steps; ++i) arm_.Step(static_cast<int>(lp));
  }
  if (la == 0) arm_.Step(0);
  arm_.set_joints(q);
  arm_phase_ = static_cast<int>(ph);
  arm_last_primitive_ = static_cast<int>(lp);
  uint64_t old_real = 0;  // real audio the backlog counts for the old buffer
  for (const Segment& seg : segments_) old_real += seg.data.empty() ? 0 : seg.remaining();
  backlog_.fetch_sub(std::min(backlog_.load(), old_real));
  backlog_.fetch_add(real);
  segments_ = std::move(segs);
  buffered_ = buffered;
  audio_out_ = audio_in_;
  audio_in_ += buffered;
  uint64_t end = audio_out_;  // the segments' cumulative ends (EndSilenceIfIdle uses them)
  for (Segment& seg : segments_) {
    end += seg.remaining();
    seg.end = end;
  }
  journaled_tick_ = agent_->tick();
  ++status_version_;
  return Status::Ok();
}

std::string TickLoop::BuildAppMeta(uint64_t* state_hash) const {
  nlohmann::json trees = nlohmann::json::array();
  for (const auto& t : agent_->Trees()) {
    trees.push_back({{"name", t.name},
                     {"prototypes", t.stats.prototypes},
                     {"nodes", t.stats.nodes},
                     {"depth", t.stats.depth},
                     {"nodes_per_depth", t.stats.nodes_per_depth},
                     {"prototypes_per_depth", t.stats.prototypes_per_depth},
                     {"memory_bytes", t.stats.memory_bytes}});
  }
  const std::string agent_blob = agent_->SaveState();
  // The blob carries the StateHash() it was saved at: reading it there
  // saves a second hash (cheap since the hash is incremental, but it still
  // hashes every arena's checksum table: ~1 ms per GB on the tick thread).
  auto info = engine::PeekAgentState(agent_blob);
  *state_hash = info.ok() ? info->state_hash : agent_->StateHash();
  std::string out(kMetaMagic);
  StateWriter w;
  w.PutU32(kMetaVersion);
  w.PutBytes(agent_blob);
  w.PutBytes(SaveLoopState());
  w.PutBytes(trees.dump());
  out += w.data();
  StateWriter c;
  c.PutU64(Checksum64(out.data(), out.size()));
  return out + c.data();
}

storage::SnapshotMeta TickLoop::CurrentMeta(const std::string& label, const std::string& kind) const {
  storage::SnapshotMeta m;
  m.label = label;
  m.kind = kind;
  m.tick = static_cast<int64_t>(agent_->tick());
  m.journal_seq = journal_ != nullptr ? journal_->last_seq() : 0;
  m.keys = keys_.Encode();
  m.app_meta = BuildAppMeta(&m.state_hash);
  return m;
}

Status TickLoop::LoadAppMeta(std::string_view app_meta, uint64_t expect_hash) {
  SAIL_ASSIGN_OR_RETURN(AppMeta m, ParseAppMeta(app_meta));
  // LoadState succeeds only if StateHash() then equals the hash saved in the
  // blob, so comparing that one with the row's proves the same without
  // hashing the trees again.
  SAIL_ASSIGN_OR_RETURN(engine::AgentStateInfo info, engine::PeekAgentState(m.agent));
  const uint64_t saved = info.state_hash;
  if (saved != expect_hash) {
    return Status::FailedPrecondition("the agent blob's state_hash " + HexU64(saved) + " differs from the snapshot's " +
                                      HexU64(expect_hash));
  }
  SAIL_RETURN_IF_ERROR(agent_->LoadState(m.agent));
  SAIL_RETURN_IF_ERROR(LoadLoopState(m.loop));
  return Status::Ok();
}

Status TickLoop::LoadSnapshot(const storage::SnapshotRow& row) {
  SAIL_RETURN_IF_ERROR(LoadAppMeta(row.app_meta, row.state_hash).WithContext("snapshot " + std::to_string(row.id)));
  SAIL_RETURN_IF_ERROR(keys_.Decode(row.keys).WithContext("snapshot " + std::to_string(row.id)));
  head_id_.store(row.id);
  // REQUIRES (restart recovery): the live files were restored from row.
  ResetArenaSums();
  return Status::Ok();
}

namespace {

// An IHDR arena's layout, read from its file (engine/ihdr/arena.cc
// DiskHeader, docs/ihdr.md "Formats"): the header page [0, header_bytes)
// then records of `stride` bytes; chunk c = records [c*rpc, (c+1)*rpc).
struct ArenaLayout {
  uint64_t header_bytes = 0, stride = 0, count = 0, records_per_chunk = 0;
};
constexpr uint64_t kArenaHeaderPage = 4096;
constexpr std::string_view kArenaSumMagic = "SAILSUM1";

uint32_t U32At(const char* p) {
  uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
uint64_t U64At(const char* p) {
  uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}

// The header of the arena at path, checked (its own checksum covers bytes
// [0, 4088)); kCorruption if it does not parse.
StatusOr<ArenaLayout> ReadArenaLayout(Env* env, const std::string& path) {
  SAIL_ASSIGN_OR_RETURN(auto f, env->NewRandomAccessFile(path));
  std::string h(kArenaHeaderPage, '\0');
  SAIL_RETURN_IF_ERROR(f->ReadExact(0, h.size(), h.data()));
  if (U64At(h.data() + kArenaHeaderPage - 8) != Checksum64(h.data(), kArenaHeaderPage - 8)) {
    return Status::Corruption(path + ": arena header checksum mismatch");
  }
  ArenaLayout l;
  l.header_bytes = U32At(h.data() + 16);
  l.stride = U32At(h.data() + 20);
  l.count = U64At(h.data() + 24);
  l.records_per_chunk = U32At(h.data() + 40);
  if (l.header_bytes != kArenaHeaderPage || l.stride == 0 || l.records_per_chunk == 0) {
    return Status::Corruption(path + ": unexpected arena layout");
  }
  return l;
}

// The chunk checksums of an arena's side file "<arena>.sum" (format in
// engine/ihdr/arena.cc SumFile: "SAILSUM1" | u64 chunks | chunks x u64 |
// u64 Checksum64(all before)).
StatusOr<std::vector<uint64_t>> ReadArenaSums(Env* env, const std::string& sum_path) {
  std::string b;
  SAIL_RETURN_IF_ERROR(env->ReadFileToString(sum_path, &b));
  if (b.size() < 24 || std::string_view(b).substr(0, 8) != kArenaSumMagic ||
      U64At(b.data() + b.size() - 8) != Checksum64(b.data(), b.size() - 8)) {
    return Status::Corruption(sum_path + ": not an intact arena checksum table");
  }
  const uint64_t chunks = U64At(b.data() + 8);
  if (b.size() != 24 + chunks * 8) return Status::Corruption(sum_path + ": wrong chunk count");
  std::vector<uint64_t> sums(chunks);
  if (chunks > 0) std::memcpy(sums.data(), b.data() + 16, chunks * 8);
  return sums;
}

// The names ("<tree>/<file>" or "<file>") of the regular files in live_dir
// and one level of subdirectories, sorted.
StatusOr<std::vector<std::string>> LiveFileNames(Env* env, const std::string& live_dir) {
  std::vector<std::string> names;
  SAIL_ASSIGN_OR_RETURN(std::vector<std::string> top, env->GetChildren(live_dir));
  for (const std::string& n : top) {
    if (auto sub = env->GetChildren(live_dir + "/" + n); sub.ok()) {
      for (const std::string& c : *sub) {
        if (env->GetChildren(live_dir + "/" + n + "/" + c).ok()) continue;  // deeper: not ours
        names.push_back(n + "/" + c);
      }
    } else {
      names.push_back(n);
    }
  }
  std::sort(names.begin(), names.end());
  return names;
}

bool IsArena(const std::vector<std::string>& names, const std::string& n) {
  return std::binary_search(names.begin(), names.end(), n + ".sum");
}

// The arena whose side file n is ("<arena>.sum" with "<arena>" among names),
// or "" if n is not one.
std::string IsSideFile(const std::vector<std::string>& names, const std::string& n) {
  constexpr std::string_view kSuffix = ".sum";
  if (n.size() <= kSuffix.size() || std::string_view(n).substr(n.size() - kSuffix.size()) != kSuffix) return "";
  std::string arena = n.substr(0, n.size() - kSuffix.size());
  return std::binary_search(names.begin(), names.end(), arena) ? arena : "";
}

}  // namespace

StatusOr<std::vector<std::unique_ptr<storage::PagedFile>>> TickLoop::OpenLiveFiles(ArenaSums* sums_now,
                                                                                    uint64_t* arena_bytes_marked) {
  // Every regular file in live_dir and one level of subdirectories (the
  // trees' directories). What is marked dirty (the store reads and checksums
  // those pages and writes only those whose checksum differs from the head's):
  //  - an IHDR arena whose chunk checksums are known for the head (sums_base_,
  //    the side file "<arena>.sum" as it was at the last capture or restore):
  //    its header page and the pages of every chunk whose checksum changed or
  //    that is new. The side file is exact after Agent::Flush() (the arena
  //    recomputes every chunk it touched), so this is exactly what changed,
  //    and Capture's cost follows the changes, not the memory size;
  //  - everything else (small files, side files, an arena without a known
  //    base: the first snapshot after a start with no head, or a side file
  //    that does not parse): every page.
  std::vector<std::unique_ptr<storage::PagedFile>> files;
  Env* env = snap_.env;
  SAIL_ASSIGN_OR_RETURN(std::vector<std::string> names, LiveFileNames(env, snap_.live_dir));
  for (const std::string& name : names) {
    const std::string path = snap_.live_dir + "/" + name;
    SAIL_ASSIGN_OR_RETURN(auto f, storage::PreadPagedFile::Open(env, path, name, 4096));
    bool marked = false;
    if (IsArena(names, name)) {
      auto layout = ReadArenaLayout(env, path);
      auto sums = ReadArenaSums(env, path + ".sum");
      if (layout.ok() && sums.ok()) {
        const auto base = sums_base_.find(name);
        if (base != sums_base_.end()) {
          const uint64_t chunk_bytes = layout->records_per_chunk * layout->stride;
          f->MarkDirty(0, kArenaHeaderPage);
          for (uint64_t c = 0; c < sums->size(); ++c) {
            if (c < base->second.size() && base->second[c] == (*sums)[c]) continue;
            f->MarkDirty(layout->header_bytes + c * chunk_bytes, chunk_bytes);
            if (arena_bytes_marked != nullptr) *arena_bytes_marked += chunk_bytes;
          }
          marked = true;
        }
        if (sums_now != nullptr) (*sums_now)[name] = std::move(*sums);
      }
    } else if (const std::string arena = IsSideFile(names, name); !arena.empty() && sums_now != nullptr) {
      // The side file of an arena diffed above (names sort "<a>" before
      // "<a>.sum"): "SAILSUM1" | u64 chunks | chunks x u64 | u64 checksum.
      // Entry c sits at 16 + 8c, so only the pages of changed entries, the
      // count field and the tail (new entries, the trailing checksum) can
      // differ from the head's copy.
      const auto base = sums_base_.find(arena);
      const auto now = sums_now->find(arena);
      if (base != sums_base_.end() && now != sums_now->end() && now->second.size() >= base->second.size()) {
        const std::vector<uint64_t>& b = base->second;
        const std::vector<uint64_t>& n = now->second;
        f->MarkDirty(0, 16);
        for (uint64_t c = 0; c < b.size(); ++c) {
          if (b[c] != n[c]) f->MarkDirty(16 + c * 8, 8);
        }
        f->MarkDirty(16 + b.size() * 8, (n.size() - b.size()) * 8 + 8);
        marked = true;
      }
    }
    if (!marked) f->MarkAllDirty();
    files.push_back(std::move(f));
  }
  return files;
}

void TickLoop::ResetArenaSums() {
  // The live files equal the head now (restored, or rolled back): their side
  // files are the base the next capture diffs against.
  sums_base_.clear();
  if (snap_.env == nullptr) return;
  auto names = LiveFileNames(snap_.env, snap_.live_dir);
  if (!names.ok()) return;
  for (const std::string& name : *names) {
    if (!IsArena(*names, name)) continue;
    auto sums = ReadArenaSums(snap_.env, snap_.live_dir + "/" + name + ".sum");
    if (sums.ok()) sums_base_[name] = std::move(*sums);
  }
}

bool TickLoop::PushControl(std::function<void()> fn) {
  {
    std::lock_guard lk(mu_);
    if (closing_) return false;
    controls_.push_back(Control{inputs_queued_, std::move(fn)});
    has_controls_.store(true);
  }
  cv_.notify_one();
  return true;
}

bool TickLoop::closing() {
  std::lock_guard lk(mu_);
  return closing_;
}

void TickLoop::SnapshotCreate(std::string label, std::string kind, SnapshotDone done) {
  if (kind == "timer") {
    // A timer snapshot is skipped while the previous one is still queued or
    // being written: a period shorter than a snapshot must not starve inputs.
    if (timer_pending_.exchange(true)) return;
    done = [this, done = std::move(done)](StatusOr<nlohmann::json> r) {
      timer_pending_.store(false);
      if (done) done(std::move(r));
    };
  }
  if (!PushControl([this, label = std::move(label), kind = std::move(kind), done] {
        DoSnapshotCreate(label, kind, done);
      })) {
    if (done) done(Status::FailedPrecondition("saild is shutting down"));
  }
}

void TickLoop::SnapshotRollback(uint64_t id, SnapshotDone done) {
  if (!PushControl([this, id, done] { DoRollback(id, done); })) {
    if (done) done(Status::FailedPrecondition("saild is shutting down"));
  }
}

void TickLoop::RunWriterResults() {
  std::vector<std::function<void()>> r;
  {
    std::lock_guard lk(mu_);
    r.swap(writer_results_);
  }
  for (auto& fn : r) fn();
}

void TickLoop::RunControls() {
  if (!has_controls_.load()) return;
  const auto t0 = Clock::now();
  std::vector<std::function<void()>> r, c;
  {
    std::lock_guard lk(mu_);
    pre_.lock_us += std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count();
    r.swap(writer_results_);
    // Controls leave the queue in order, and only once the inputs queued
    // before them have passed: those still in inputs_ or later in this batch
    // are applied first (every such input passes in this batch or the next,
    // so a control left here never waits on the cv for nothing: inputs_ is
    // non-empty, or the batch being applied will call this again).
    size_t n = 0;
    while (n < controls_.size() && controls_[n].after <= inputs_passed_) ++n;
    for (size_t i = 0; i < n; ++i) c.push_back(std::move(controls_[i].fn));
    controls_.erase(controls_.begin(), controls_.begin() + static_cast<std::ptrdiff_t>(n));
    has_controls_.store(!controls_.empty());
  }
  // Writer results first: they never start another snapshot.
  for (auto& fn : r) fn();
  for (auto& fn : c) fn();
  pre_.controls_us += std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - t0).count();
}

void TickLoop::WaitForWriter() {
  if (writer_.joinable()) writer_.join();
  // Only the writer's result (head, journal compaction, reply): running the
  // other queued controls here would start a snapshot inside a snapshot.
  RunWriterResults();
}

Status TickLoop::SnapshotRefusal() {
  if (closing()) return Status::FailedPrecondition("saild is shutting down");
  if (snap_.store == nullptr) return Status::Unsupported("this saild has no snapshot store");
  return Status::Ok();
}

void TickLoop::DoSnapshotCreate(const std::string& label, const std::string& kind, const SnapshotDone& done) {
  if (Status refused = SnapshotRefusal(); !refused.ok()) {
    if (done) done(refused);
    return;
  }
  WaitForWriter();  // one capture pending at a time
  const auto t0 = Clock::now();
  auto fail = [&](const Status& s) {
    ++snapshot_errors_;
    snapshot_error_ = s.ToString();
    ++status_version_;
    spdlog::error("snapshot failed: {}", snapshot_error_);
    if (done) done(s);
  };
  // The arenas' headers and checksum side files must be current.
  if (Status s = agent_->Flush(); !s.ok()) return fail(s.WithContext("snapshot: flushing the trees"));
  const double flush_ms = MsSince(t0);
  ArenaSums sums_now;
  uint64_t arena_bytes_marked = 0;
  auto files = OpenLiveFiles(&sums_now, &arena_bytes_marked);
  if (!files.ok()) return fail(files.status().WithContext("snapshot: opening the live files"));
  std::vector<storage::PagedFile*> ptrs;
  for (auto& f : *files) ptrs.push_back(f.get());
  const double files_ms = MsSince(t0) - flush_ms;
  const auto t_meta = Clock::now();
  const storage::SnapshotMeta meta = CurrentMeta(label, kind);
  const double meta_ms = MsSince(t_meta);
  storage::CreateStats stats;
  auto pending = snap_.store->Capture(ptrs, meta, /*set_head=*/true, &stats);
  files->clear();
  if (!pending.ok()) return fail(pending.status().WithContext("snapshot"));
  // The capture is the new base of the diff (a failed commit's pages are
  // carried by the store into the next snapshot).
  sums_base_ = std::move(sums_now);
  const double capture_ms = MsSince(t0);
  writer_ = std::thread([this, p = std::move(*pending), done, capture_ms, flush_ms, files_ms, meta_ms, stats,
                         arena_bytes_marked]() mutable {
    const auto t1 = Clock::now();
    auto row = snap_.store->Commit(std::move(p));
    const double commit_ms = MsSince(t1);
    storage::GcStats gc;
    Status gc_status;
    if (row.ok()) {
      ++snapshots_committed_;
      if (snap_.keep > 0) gc_status = snap_.store->Retain(snap_.keep, &gc);
      if (gc_status.ok() && snap_.compact_every > 0 && snapshots_committed_ % snap_.compact_every == 0) {
        gc_status = snap_.store->Compact(0.5);
      }
    }
    // Back to the tick thread for the journal and the status. Never refused:
    // the tick thread joins the writer and runs this before it closes.
    std::lock_guard lk(mu_);
    writer_results_.push_back([this, row = std::move(row), done, capture_ms, flush_ms, files_ms, meta_ms, commit_ms,
                               stats, arena_bytes_marked, gc, gc_status] {
      if (!row.ok()) {
        ++snapshot_errors_;
        snapshot_error_ = row.status().ToString();
        ++status_version_;
        spdlog::error("snapshot commit failed: {}", snapshot_error_);
        if (done) done(row.status());
        return;
      }
      if (!gc_status.ok()) spdlog::warn("snapshot {}: retention/compaction failed: {}", row->id, gc_status.ToString());
      ++snapshots_taken_;
      snapshot_error_.clear();
      AfterCommit(row->journal_seq);
      if (done) {
        done(nlohmann::json{{"id", std::to_string(row->id)},
                            {"label", row->label},
                            {"kind", row->kind},
                            {"tick", row->tick},
                            {"state_hash", HexU64(row->state_hash)},
                            {"journal_seq", row->journal_seq},
                            {"bytes", row->bytes},
                            {"written_bytes", row->written_bytes},
                            {"pages_total", stats.pages_total},
                            {"pages_examined", stats.pages_examined},
                            {"arena_bytes_marked", arena_bytes_marked},
                            {"pages_written", stats.pages_written},
                            {"capture_ms", capture_ms},
                            {"flush_ms", flush_ms},
                            {"files_ms", files_ms},
                            {"meta_ms", meta_ms},
                            {"commit_ms", commit_ms},
                            {"snapshots_deleted", gc.snapshots_deleted},
                            {"segments_deleted", gc.segments_deleted}});
      }
    });
    has_controls_.store(true);
    cv_.notify_one();
  });
}

void TickLoop::AfterCommit(uint64_t) {
  // The head may have moved meanwhile (a rollback waits for the writer, but
  // its own head change can be applied before this result): ask the store.
  auto head = snap_.store->GetHead();
  if (!head.ok() || !head->has_value()) return;
  head_id_.store((*head)->snapshot_id);
  ++status_version_;
  if (journal_ != nullptr) {
    // Records up to the head's journal_seq are in the head: whole segments
    // before it are no longer needed by any recovery.
    if (Status s = journal_->DropBefore((*head)->journal_seq + 1); !s.ok()) {
      spdlog::warn("journal compaction failed (retried after the next snapshot): {}", s.ToString());
    }
  }
}

void TickLoop::DoRollback(uint64_t id, const SnapshotDone& done) {
  if (Status refused = SnapshotRefusal(); !refused.ok()) {
    if (done) done(refused);
    return;
  }
  WaitForWriter();
  const auto t0 = Clock::now();
  auto target = snap_.store->Get(id);
  if (!target.ok()) {
    if (done) done(target.status().WithContext("rollback"));
    return;
  }
  // Check everything of the target that can be checked without its trees
  // before anything is switched: the app_meta layout, the loop blob, the
  // idempotency keys. (The agent blob is checked below, once the current
  // state has been captured.)
  const std::string what = "rollback to snapshot " + std::to_string(id);
  auto parsed = ParseAppMeta(target->app_meta);
  if (!parsed.ok()) {
    if (done) done(parsed.status().WithContext(what));
    return;
  }
  if (target->tick < 0) {
    if (done) done(Status::Corruption(what + ": negative tick in the catalog"));
    return;
  }
  if (Status s = ParseLoopState(parsed->loop, static_cast<uint64_t>(target->tick), /*apply=*/false); !s.ok()) {
    if (done) done(s.WithContext(what));
    return;
  }
  {
    IdempotencyKeys probe(config_.idempotency_capacity);
    if (Status s = probe.Decode(target->keys); !s.ok()) {
      if (done) done(s.WithContext(what + ": idempotency keys"));
      return;
    }
  }
  if (Status s = agent_->Flush(); !s.ok()) {
    if (done) done(s.WithContext("rollback: flushing the trees"));
    return;
  }
  auto files = OpenLiveFiles();
  if (!files.ok()) {
    if (done) done(files.status().WithContext("rollback: opening the live files"));
    return;
  }
  std::vector<storage::PagedFile*> ptrs;
  for (auto& f : *files) ptrs.push_back(f.get());
  const storage::SnapshotMeta current = CurrentMeta("pre-rollback-" + std::to_string(id), "pre-rollback");
  // The agent blob: intact (its checksum) and of this agent's version and
  // shape (K, ablations: those of the blob just saved for `current`).
  // Whether it fits the target's trees (its state_hash) can only be known
  // once they are live: that late failure puts the replaced state back (below).
  {
    auto target_info = engine::PeekAgentState(parsed->agent);
    if (!target_info.ok()) {
      if (done) done(Status::Corruption(what + ": the agent state blob is damaged"));
      return;
    }
    auto cur = ParseAppMeta(current.app_meta);
    auto cur_info = cur.ok() ? engine::PeekAgentState(cur->agent) : StatusOr<engine::AgentStateInfo>(cur.status());
    if (!cur_info.ok() || !target_info->SameShape(*cur_info)) {
      if (done) {
        done(Status::InvalidArgument(what + ": its agent state was saved by an agent of another version or shape "
                                            "(effectors, ablations) than this saild's"));
      }
      return;
    }
  }
  // Audio applied but not yet played belongs to the state being replaced.
  for (auto& p : pending_audio_) {
    if (p.done) p.done({Status::FailedPrecondition("rolled back to snapshot " + std::to_string(id) +
                                                   " before this audio was played"), false, {}});
  }
  pending_audio_.clear();
  // The agent's mappings must be gone before the store rewrites the files.
  agent_.reset();
  storage::RestoreStats rs;
  auto undo = snap_.store->Rollback(id, ptrs, snap_.live_dir, current, &rs);
  files->clear();
  const auto reopen_or_exit = [this](const char* when) {
    auto reopened = snap_.reopen();
    if (!reopened.ok()) {
      // The durable state is consistent (head = the target or the undo
      // snapshot), but this process has no agent: restart recovers it.
      spdlog::critical("rollback: cannot reopen the agent {} ({}); exiting so that a restart recovers the head", when,
                       reopened.status().ToString());
      std::_Exit(3);
    }
    agent_ = std::move(*reopened);
  };
  reopen_or_exit(undo.ok() ? "over the target's trees" : "after the failed rollback");
  Status loaded = undo.ok() ? LoadAppMeta(target->app_meta, target->state_hash)
                            : LoadAppMeta(current.app_meta, current.state_hash);
  if (loaded.ok() && undo.ok()) loaded = keys_.Decode(target->keys);
  Status late;  // the target's trees are live but its state does not load
  if (!loaded.ok() && undo.ok()) {
    // Put the replaced state back, so that neither this process nor a restart
    // is left on a head it cannot load: head = the undo snapshot (it holds
    // exactly the replaced state; its journal_seq is the current one) first,
    // then its files (only the pages that differ from the target's), then its
    // blobs. A failure in between exits: the head is then the undo snapshot
    // and a restart restores it from scratch.
    late = loaded.WithContext(what);
    spdlog::error("{}; restoring the replaced state (snapshot {})", late.ToString(), undo->id);
    agent_.reset();
    Status back = snap_.store->SetHead(storage::Head{undo->id, current.journal_seq});
    if (!back.ok()) {
      spdlog::critical("rollback: cannot make the undo snapshot {} the head again ({}); start with "
                       "saild --rollback-to {}",
                       undo->id, back.ToString(), undo->id);
      std::_Exit(3);
    }
    back = snap_.store->Restore(undo->id, snap_.live_dir, /*basis=*/id);
    if (!back.ok()) {
      spdlog::critical("rollback: cannot restore the undo snapshot {} ({}); exiting so that a restart recovers it",
                       undo->id, back.ToString());
      std::_Exit(3);
    }
    reopen_or_exit("over the restored trees");
    loaded = LoadAppMeta(current.app_meta, current.state_hash);
  }
  if (!loaded.ok()) {
    spdlog::critical("rollback: cannot load the state blob ({}); exiting so that a restart recovers the head",
                     loaded.ToString());
    std::_Exit(3);
  }
  auto head = snap_.store->GetHead();
  if (head.ok() && head->has_value()) head_id_.store((*head)->snapshot_id);
  ResetArenaSums();  // the live files equal the head again (whichever path got here)
  journaled_tick_ = agent_->tick();
  ++status_version_;
  if (!undo.ok() || !late.ok()) {
    const Status err = undo.ok() ? late : undo.status();
    spdlog::error("rollback to snapshot {} failed, state unchanged: {}", id, err.ToString());
    if (done) done(err);
    return;
  }
  const double ms = MsSince(t0);
  spdlog::info("rolled back to snapshot {} (tick {}) in {:.1f} ms; snapshot {} undoes it", id, target->tick, ms,
               undo->id);
  if (done) {
    done(nlohmann::json{{"snapshot", std::to_string(id)},
                        {"undo", std::to_string(undo->id)},
                        {"tick", agent_->tick()},
                        {"state_hash", HexU64(target->state_hash)},  // == StateHash() (LoadAppMeta checked)
                        {"pages_written", rs.pages_written},
                        {"ms", ms}});
  }
}

}  // namespace sail::daemon
