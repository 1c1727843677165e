#include "engine/ihdr/ihdr.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "engine/ihdr/kernels.h"

namespace sail::engine::ihdr {
namespace {

constexpr uint32_t kLeafBit = 0x80000000u;
constexpr uint32_t kNoNode = 0xffffffffu;
constexpr int kMaxDim = static_cast<int>(kMaxQ) - 1;
constexpr int kSpawnRefine = 3;
// Incremental re-homing (docs/ihdr.md "Incremental re-homing"): a subtree of at
// most kSyncRehome prototypes is re-homed at once; larger ones migrate, whole
// leaves until kMigrateBudget prototypes per Learn call (so up to
// kMigrateBudget + leaf_capacity − 1), one migration at a time. Both were set
// for 64-row leaves and not re-tuned for session 21's 256.
constexpr uint64_t kSyncRehome = 192;
constexpr uint32_t kMigrateBudget = 160;
constexpr size_t kMaxCursor = 256;
constexpr size_t kMaxQueue = 512;
// Internal-node header flags (u32 at byte 20; 0 in version-2 files).
constexpr uint32_t kFlagNoPrune = 1;  // some prototype below is not where routing sends it
constexpr uint32_t kFlagShadow = 2;   // the migration's shadow record, not a tree node
constexpr uint32_t kFlagDrift = 4;    // the factor-drift bounds below are tracked (v3)
// A prototype's x̄ moves by amnesic updates after it was placed. Once its
// accumulated movement exceeds kDriftFraction·δx, its placement is re-checked
// from the root (and it is moved if routing now sends it elsewhere), so the
// beam's feasibility ball is δx(1 + kDriftFraction) (docs/ihdr.md, Retrieval).
constexpr double kDriftFraction = 0.5;
// Factor drift per cluster i, kept in the unused upper triangle of L_i⁻¹
// (needs q − 1 ≥ 3): E_i at (0,1) bounds ‖W_i⁻¹(t) − W_i⁻¹(t')‖₂ and G_i at
// (0,2) bounds |ln|W_i(t)| − ln|W_i(t')||/2 for any two times since the snapshot.
constexpr uint32_t kDriftE = 1, kDriftG = 2;
// Retrieve's primary region (docs/ihdr.md, Retrieval, "Answer"): the subtree
// kRegionLevels above the primary leaf, read up to kRegionBudget prototypes;
// its nearest replaces the discriminant answer (the primary leaf's nearest, or
// the beam's when that leaf is empty) when its squared distance is below
// (1 − kRegionMargin) × the answer's.
constexpr uint32_t kRegionLevels = 1;
// 384 since session 21 (192 before): with 256-row leaves (the default since
// then), 192 rows were less than one sibling leaf.
constexpr uint32_t kRegionBudget = 384;
constexpr double kRegionMargin = 0.1;
// What PrepareLearn reserves in the node and leaf arenas before every Learn:
// at most 16 node and 58 leaf records were appended by one Learn on the
// streams of the benchmark and item 2 (2,020,400 Learns with 64-row leaves,
// docs/ihdr.md "Storage failures"), so about 4x that. With session 21's
// 256-row leaves the benchmark's runs at 1e4-1e6 stayed within it
// (unreserved_growths 0).
constexpr uint64_t kLearnHeadroomNodes = 64;
constexpr uint64_t kLearnHeadroomLeaves = 256;
// Retrieve's priority backtracking (session 13, docs/ihdr.md "Session 13"):
// leaves scanned beyond the region, by the smallest summed SDNLL gap. 2 since
// session 21 (4 before), when leaves became 4x larger.
constexpr uint32_t kBacktrackLeaves = 2;
// At most this many heap pops per backtracking leaf (empty leaves and the
// internal nodes on the way to a leaf are pops too).
constexpr uint64_t kMaxBacktrackPopsPerLeaf = 64;
// The temporal chain (session 19, docs/ihdr.md "Session 19") is
// IhdrRegressor::kTemporalChain long; its tree metadata (version 4) needs
// format version 5.
constexpr uint32_t kTemporalFormatVersion = 5;


bool IsLeaf(uint32_t ref) { return (ref & kLeafBit) != 0; }
uint32_t Index(uint32_t ref) { return ref & ~kLeafBit; }

size_t Align8(size_t v) { return (v + 7) / 8 * 8; }

// Tree metadata stored in the internal arena's metadata. Version 2: exactly
// these 16 bytes (version = 0). Version 3 (version = 3) appends the migration
// state: active u32, shadow u32, cursor_len u32, queue_len u32,
// cursor u8[cursor_len], queue u32[queue_len]. Version 4 (version = 4, format
// version 5 only) appends the temporal chain: u32[kTemporalChain].
struct TreeMeta {
  uint32_t root;
  uint32_t version;
  uint64_t samples;
};
constexpr uint32_t kTreeMetaVersion = 3;
constexpr uint32_t kTreeMetaChainVersion = 4;
// owners.arena (version 4): prototype id's leaf is u32 [id % 1024] of record
// id / 1024, one page each.
constexpr uint32_t kOwnerRecordBytes = 4096;
constexpr uint32_t kOwnersPerRecord = kOwnerRecordBytes / 4;

}  // namespace

namespace {
template <class T>
T Get(const std::byte* p) { T v; std::memcpy(&v, p, sizeof v); return v; }
template <class T>
void Put(std::byte* p, T v) { std::memcpy(p, &v, sizeof v); }
inline float* Fl(std::byte* p) { return reinterpret_cast<float*>(p); }
inline const float* Fl(const std::byte* p) { return reinterpret_cast<const float*>(p); }
inline uint32_t* U32(std::byte* p) { return reinterpret_cast<uint32_t*>(p); }
inline const uint32_t* U32(const std::byte* p) { return reinterpret_cast<const uint32_t*>(p); }
inline uint64_t* U64(std::byte* p) { return reinterpret_cast<uint64_t*>(p); }
inline double* D64(std::byte* p) { return reinterpret_cast<double*>(p); }
inline const double* D64(const std::byte* p) { return reinterpret_cast<const double*>(p); }
inline const uint64_t* U64(const std::byte* p) { return reinterpret_cast<const uint64_t*>(p); }
constexpr size_t kPage = 4096;
size_t RoundUpTo(size_t v, size_t a) { return (v + a - 1) / a * a; }
size_t PowerOfTwoAtLeast(size_t v) {
  size_t p = 8;
  while (p < v) p *= 2;
  return p;
}
}  // namespace

// Offsets inside one internal-node record (docs/ihdr.md "Storage formats").
// Routing fields are one array each. Per-slot fields (count, x-mean, y-mean,
// live c', live Γ) of cluster slot i sit at `field + i * field_step`.
//  - Version 3 (and 2): every field is one array (step = one row), in the
//    order header, child, count, xmean, ymean, c̄, basis, Mᵀc̄, c', Γ, live c',
//    live Γ, L⁻¹, ln|W|/2, ‖W⁻¹‖; header word 0 is n.
//  - Version 4: the routing block first (header, child, Mᵀc̄, c', ln|W|/2,
//    ‖W⁻¹‖, L⁻¹, basis: everything the descent reads, contiguous; then the
//    cold Γ and c̄, written only at refits), then one block per slot holding
//    everything a Learn updates for that slot (count, live c', live Γ, ȳ, x̄).
//    When the record is larger than a page, the slot blocks start on a page
//    and each occupies a power-of-two share of a page (or whole pages), so a
//    slot's update never straddles pages and the stride is a page multiple.
//    Header word 0 holds n − Σ count (constant between spawns), so n is
//    derived and a Learn writes only its slot's block: one page per node of
//    the path where v3 wrote 4–5 (measured: tests/ihdr/layout_test.cc).
struct IhdrRegressor::Layout {
  uint32_t X, Y, q, d, bl, version;
  size_t child, cbar, basis, bc, cproj, gamma, linv, logdet, wnorm;
  size_t count, count_step, xmean, xmean_step, ymean, ymean_step, cproj_live, cpl_step, gamma_live, gml_step;
  size_t read_end;  // v4: the descent reads [0, read_end)
  bool n_derived;
  size_t stride;
  size_t leaf_stride;

  Layout(const RegressorShape& s, const IhdrParams& p, uint32_t format_version)
      : X(s.x_dim), Y(s.y_dim), q(p.q), d(p.q - 1), bl(p.leaf_capacity), version(format_version) {
    leaf_stride = Align8(16 + 4ull * bl);
    size_t at = 32;  // n (v4: n − Σ count) u64, nc u32, dim u32, depth u32, flags u32, n_route u64
    if (version <= 3) {
      n_derived = false;
      child = at; at = Align8(at + 4ull * q);
      count = at; count_step = 8; at += 8ull * q;
      xmean = at; xmean_step = 4ull * X; at = Align8(at + 4ull * q * X);
      ymean = at; ymean_step = 4ull * Y; at = Align8(at + 4ull * q * Y);
      cbar = at; at = Align8(at + 4ull * X);
      basis = at; at = Align8(at + 4ull * d * X);
      bc = at; at = Align8(at + 4ull * d);
      cproj = at; at = Align8(at + 4ull * q * d);
      gamma = at; at = Align8(at + 4ull * q * d * d);
      cproj_live = at; cpl_step = 4ull * d; at = Align8(at + 4ull * q * d);
      gamma_live = at; gml_step = 4ull * d * d; at = Align8(at + 4ull * q * d * d);
      // Routing factors of the snapshot (format version 2): per cluster the
      // inverse Cholesky factor L_i⁻¹ of W_i (lower triangle, row-major d×d) and
      // ln|W_i|/2, so an SDNLL costs d²/2 MACs instead of a Cholesky per call.
      linv = at; at += 8ull * q * d * d;
      logdet = at; at += 8ull * q;
      wnorm = at; at += 8ull * q;  // ‖W_i⁻¹‖₂ = 1/λ_min(W_i), for the beam's δx bound
      read_end = 0;
      stride = Align8(at);
      return;
    }
    n_derived = true;
    child = at; at = Align8(at + 4ull * q);
    bc = at; at = Align8(at + 4ull * d);
    cproj = at; at = Align8(at + 4ull * q * d);
    logdet = at; at += 8ull * q;
    wnorm = at; at += 8ull * q;
    linv = at; at += 8ull * q * d * d;
    basis = at; at = Align8(at + 4ull * d * X);
    read_end = at;
    gamma = at; at = Align8(at + 4ull * q * d * d);
    cbar = at; at = Align8(at + 4ull * X);
    const size_t routing = at;
    size_t b = 0;
    const size_t s_count = b; b += 8;
    const size_t s_cpl = b; b = Align8(b + 4ull * d);
    const size_t s_gml = b; b = Align8(b + 4ull * d * d);
    const size_t s_ym = b; b = Align8(b + 4ull * Y);
    const size_t s_xm = b; b = Align8(b + 4ull * X);
    size_t base = routing, step = b;
    const bool paged = routing + q * b > kPage;
    if (paged) {
      base = RoundUpTo(routing, kPage);
      step = b <= kPage ? PowerOfTwoAtLeast(b) : RoundUpTo(b, kPage);
    }
    count = base + s_count; cproj_live = base + s_cpl; gamma_live = base + s_gml;
    ymean = base + s_ym; xmean = base + s_xm;
    count_step = cpl_step = gml_step = ymean_step = xmean_step = step;
    stride = paged ? RoundUpTo(base + q * step, kPage) : Align8(base + q * step);
  }

  float* Xm(std::byte* r, uint32_t i) const { return Fl(r + xmean + i * xmean_step); }
  const float* Xm(const std::byte* r, uint32_t i) const { return Fl(r + xmean + i * xmean_step); }
  float* Ym(std::byte* r, uint32_t i) const { return Fl(r + ymean + i * ymean_step); }
  const float* Ym(const std::byte* r, uint32_t i) const { return Fl(r + ymean + i * ymean_step); }
  float* Cpl(std::byte* r, uint32_t i) const { return Fl(r + cproj_live + i * cpl_step); }
  float* Gml(std::byte* r, uint32_t i) const { return Fl(r + gamma_live + i * gml_step); }
  uint64_t Count(const std::byte* r, uint32_t i) const { return Get<uint64_t>(r + count + i * count_step); }
  void SetCount(std::byte* r, uint32_t i, uint64_t c) const { Put<uint64_t>(r + count + i * count_step, c); }
  // The node's sample count n. v4: header word 0 + Σ count over its pairs
  // (both only change together, so n needs no write per Learn).
  uint64_t N(const std::byte* r) const {
    uint64_t n = Get<uint64_t>(r);
    if (!n_derived) return n;
    const uint32_t nc = Get<uint32_t>(r + 8);
    for (uint32_t i = 0; i < nc; ++i) n += Count(r, i);  // mod 2^64, as the offset was stored
    return n;
  }
  // REQUIRES: the counts (and nc) already hold their new values.
  void SetN(std::byte* r, uint64_t n) const {
    if (!n_derived) {
      Put<uint64_t>(r, n);
      return;
    }
    const uint64_t offset = n - (N(r) - Get<uint64_t>(r));
    if (offset != Get<uint64_t>(r)) Put<uint64_t>(r, offset);
  }
};

namespace {

// Accessors over one internal-node record.
struct NodeView {
  std::byte* b;
  const void* l;
};

}  // namespace

#define L (*layout_)
#define NODE(i) (internal_->mutable_record(i))
#define CNODE(i) (internal_->record(i))

namespace {
// Internal header fields.
inline uint32_t NodeNc(const std::byte* r) { return Get<uint32_t>(r + 8); }
inline uint32_t NodeDim(const std::byte* r) { return Get<uint32_t>(r + 12); }
inline uint32_t NodeDepth(const std::byte* r) { return Get<uint32_t>(r + 16); }
inline uint32_t NodeFlags(const std::byte* r) { return Get<uint32_t>(r + 20); }
// Leaf fields: n u64, n_mc u32, depth u32, ids[bl] u32.
inline uint64_t LeafN(const std::byte* r) { return Get<uint64_t>(r); }
inline uint32_t LeafCount(const std::byte* r) { return Get<uint32_t>(r + 8); }
inline uint32_t LeafDepth(const std::byte* r) { return Get<uint32_t>(r + 12); }
inline const uint32_t* LeafIds(const std::byte* r) { return U32(r + 16); }
inline uint32_t* LeafIds(std::byte* r) { return U32(r + 16); }
}  // namespace

IhdrRegressor::IhdrRegressor(const ModelConfig& config, std::unique_ptr<PrototypeStore> store,
                             std::unique_ptr<Arena> internal, std::unique_ptr<Arena> leaves,
                             std::unique_ptr<Arena> owners)
    : config_(config), store_(std::move(store)), internal_(std::move(internal)),
      leaves_(std::move(leaves)), owners_(std::move(owners)), layout_(std::make_unique<Layout>(config.shape, config.params, internal_->format_version())) {
  region_levels_ = kRegionLevels;
  region_budget_ = kRegionBudget;
  region_margin_ = kRegionMargin;
  backtrack_leaves_ = kBacktrackLeaves;
  chain_on_ = internal_->format_version() >= kTemporalFormatVersion;
  sketch_ = std::make_unique<RowSketch>(config_.shape.x_dim, true);
  InitScratch();
}

void IhdrRegressor::set_row_sketch(bool on) {
  sketch_ = std::make_unique<RowSketch>(config_.shape.x_dim, on);
  sketch_->CatchUp(*store_);
  cache_valid_ = false;
}

IhdrRegressor::~IhdrRegressor() { (void)Flush(); }

void IhdrRegressor::InitScratch() {
  const size_t k = config_.params.beam, q = config_.params.q;
  entries_.reserve(64 * k * q);
  xp_.reserve(64 * k * q * kMaxQ);
  frontier_.reserve(k + 2);
  next_.reserve(k + 2);
  leaf_entries_.reserve(64 * k);
  cand_.reserve(k * q + q);
  scores_.resize(kMaxQ);
  old_linv_.reserve(size_t{q} * kMaxQ * kMaxQ);
  path_.reserve(64);
  region_stack_.reserve(64 * q);
  scan_ids_.reserve(size_t{kRegionBudget} + size_t{kBacktrackLeaves} * config_.params.leaf_capacity);
  sketch_lb_.resize(std::max<size_t>(config_.params.leaf_capacity, scan_ids_.capacity()));
  cache_x_.assign(config_.shape.x_dim, 0.0f);
}

StatusOr<std::unique_ptr<IhdrRegressor>> IhdrRegressor::Create(FileSystem* fs, const std::string& dir,
                                                               const ModelConfig& config,
                                                               std::unique_ptr<PrototypeStore> store,
                                                               uint32_t format_version) {
  if (format_version < 3 || format_version > kModelFormatVersion) {
    return Status::InvalidArgument("a tree can be written as format version 3, 4 or 5, not " +
                                   std::to_string(format_version));
  }
  Layout layout(config.shape, config.params, format_version);
  ArenaSpec in{}, lf{};
  std::memcpy(in.magic, kInternalMagic, 8);
  std::memcpy(lf.magic, kLeafMagic, 8);
  in.format_version = lf.format_version = format_version;
  in.oldest_readable = lf.oldest_readable = format_version;
  in.stride = static_cast<uint32_t>(layout.stride);
  lf.stride = static_cast<uint32_t>(layout.leaf_stride);
  TreeMeta meta{kLeafBit | 0u, kTreeMetaVersion, 0};
  const std::span<const std::byte> mb(reinterpret_cast<const std::byte*>(&meta), sizeof meta);
  auto path = [&](const char* f) { return dir.empty() ? std::string() : dir + "/" + f; };
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> internal, Arena::Create(fs, path(kInternalFile), in, mb));
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> leaves, Arena::Create(fs, path(kLeafFile), lf, {}));
  std::unique_ptr<Arena> owners;
  if (format_version >= 4) {
    ArenaSpec ow{};
    std::memcpy(ow.magic, kOwnerMagic, 8);
    ow.format_version = ow.oldest_readable = format_version;
    ow.stride = kOwnerRecordBytes;
    SAIL_ASSIGN_OR_RETURN(owners, Arena::Create(fs, path(kOwnerFile), ow, {}));
  }
  std::unique_ptr<IhdrRegressor> r(
      new IhdrRegressor(config, std::move(store), std::move(internal), std::move(leaves), std::move(owners)));
  SAIL_ASSIGN_OR_RETURN(uint32_t root_leaf, r->NewLeaf(0));
  r->root_ = kLeafBit | root_leaf;
  r->SaveMeta();
  SAIL_RETURN_IF_ERROR(r->Flush());
  return r;
}

StatusOr<std::unique_ptr<IhdrRegressor>> IhdrRegressor::Open(FileSystem* fs, const std::string& dir,
                                                             const ModelConfig& config,
                                                             std::unique_ptr<PrototypeStore> store) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> internal,
                        Arena::Open(fs, dir + "/" + kInternalFile, kInternalMagic, kModelFormatVersion));
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<Arena> leaves,
                        Arena::Open(fs, dir + "/" + kLeafFile, kLeafMagic, kModelFormatVersion));
  if (internal->format_version() < 2) {
    // Version 1 nodes lack the routing factors (docs/ihdr.md "Storage formats").
    return Status::Unsupported(dir + ": tree written by format version " +
                               std::to_string(internal->format_version()) + "; this build reads versions 2 to 5");
  }
  // The node layout is the file's own: version 4's (also version 5's), or
  // version 3's (also version 2's) for a tree written before it, which keeps
  // that layout.
  const Layout layout(config.shape, config.params, internal->format_version());
  if (internal->stride() != layout.stride || leaves->stride() != layout.leaf_stride) {
    return Status::Corruption(dir + ": tree record strides do not match the stored shape");
  }
  const std::span<const std::byte> mb = internal->meta();
  if (mb.size() < sizeof(TreeMeta)) return Status::Corruption(dir + ": tree metadata missing");
  TreeMeta meta;
  std::memcpy(&meta, mb.data(), sizeof meta);
  const uint64_t nodes = internal->size();
  std::unique_ptr<Arena> owners;
  if (internal->format_version() >= 4) {
    SAIL_ASSIGN_OR_RETURN(owners, Arena::Open(fs, dir + "/" + kOwnerFile, kOwnerMagic, kModelFormatVersion));
    if (owners->stride() != kOwnerRecordBytes || owners->size() * kOwnersPerRecord < store->size()) {
      return Status::Corruption(dir + ": " + kOwnerFile + " does not cover every prototype");
    }
  }
  std::unique_ptr<IhdrRegressor> r(
      new IhdrRegressor(config, std::move(store), std::move(internal), std::move(leaves), std::move(owners)));
  r->root_ = meta.root;
  r->samples_ = meta.samples;
  if (meta.version == 0) {
    // Version 2: no migration state (and no migration can be pending).
    if (mb.size() != sizeof(TreeMeta)) return Status::Corruption(dir + ": tree metadata size mismatch");
  } else if (meta.version == (r->chain_on_ ? kTreeMetaChainVersion : kTreeMetaVersion)) {
    // A format-5 tree always writes version 4 (Create saves it before its
    // first flush), an older one version 3.
    uint32_t f[4];
    if (mb.size() < sizeof(TreeMeta) + sizeof f) return Status::Corruption(dir + ": tree metadata truncated");
    std::memcpy(f, mb.data() + sizeof(TreeMeta), sizeof f);
    const size_t chain = r->chain_on_ ? sizeof r->chain_ : 0;
    const size_t need = sizeof(TreeMeta) + sizeof f + f[2] + 4ull * f[3] + chain;
    if (f[2] > kMaxCursor || f[3] > kMaxQueue || mb.size() != need) {
      return Status::Corruption(dir + ": tree metadata size mismatch");
    }
    if (chain > 0) {
      std::memcpy(r->chain_, mb.data() + need - chain, chain);
      for (uint32_t m : r->chain_) {
        if (m != kNoPrototype && m >= r->store_->size()) {
          return Status::Corruption(dir + ": tree temporal chain out of range");
        }
      }
    }
    r->active_ = f[0];
    r->shadow_ = f[1];
    const std::byte* at = mb.data() + sizeof(TreeMeta) + sizeof f;
    r->cursor_.assign(reinterpret_cast<const uint8_t*>(at), reinterpret_cast<const uint8_t*>(at) + f[2]);
    r->queue_.resize(f[3]);
    if (f[3] > 0) std::memcpy(r->queue_.data(), at + f[2], 4ull * f[3]);
    auto bad = [&](uint32_t i) { return i != kNoNode && i >= nodes; };
    bool ok = !bad(r->active_) && !bad(r->shadow_) && (r->active_ == kNoNode || r->shadow_ != kNoNode);
    for (uint32_t q : r->queue_) ok = ok && q < nodes && q != r->shadow_;
    if (!ok) return Status::Corruption(dir + ": tree migration state out of range");
  } else {
    return Status::Corruption(dir + ": unknown tree metadata version " + std::to_string(meta.version));
  }
  SAIL_RETURN_IF_ERROR(r->CheckInvariants().WithContext(dir));
  // Rebuilt at open, off the first Retrieve's clock (bench/ihdr/row_sketch_bench).
  r->sketch_->CatchUp(*r->store_);
  return r;
}

void IhdrRegressor::SaveMeta() {
  // Trees of format versions 3 and 4 keep tree metadata version 3 (a build of
  // their time must still read them), and have no chain.
  const TreeMeta meta{root_, chain_on_ ? kTreeMetaChainVersion : kTreeMetaVersion, samples_};
  const uint32_t f[4] = {active_, shadow_, static_cast<uint32_t>(cursor_.size()),
                         static_cast<uint32_t>(queue_.size())};
  const size_t base = sizeof meta + sizeof f + cursor_.size() + 4 * queue_.size();
  meta_buf_.resize(base + (chain_on_ ? sizeof chain_ : 0));
  std::byte* at = meta_buf_.data();
  std::memcpy(at, &meta, sizeof meta);
  std::memcpy(at + sizeof meta, f, sizeof f);
  if (!cursor_.empty()) std::memcpy(at + sizeof meta + sizeof f, cursor_.data(), cursor_.size());
  if (!queue_.empty()) std::memcpy(at + sizeof meta + sizeof f + cursor_.size(), queue_.data(), 4 * queue_.size());
  if (chain_on_) std::memcpy(at + base, chain_, sizeof chain_);
  internal_->SetMeta(meta_buf_);
  if (internal_->format_version() < 3) {
    // An opened version-2 tree now carries version-3 metadata (its node
    // layout is version 3's; a version-3 tree stays version 3).
    internal_->SetVersion(3, 3);
  }
}

StatusOr<uint32_t> IhdrRegressor::NewLeaf(uint32_t depth) {
  SAIL_ASSIGN_OR_RETURN(uint64_t i, leaves_->Append());
  if (i >= kLeafBit) return Status::OutOfRange("too many leaves");
  Put<uint32_t>(leaves_->mutable_record(i) + 12, depth);
  return static_cast<uint32_t>(i);
}

uint32_t IhdrRegressor::LeafOf(uint32_t id) const noexcept {
  if (!owners_) return store_->leaf(id);
  return Get<uint32_t>(owners_->record(id / kOwnersPerRecord) + 4ull * (id % kOwnersPerRecord));
}

void IhdrRegressor::SetLeafOf(uint32_t id, uint32_t leaf) noexcept {
  if (!owners_) {
    store_->set_leaf(id, leaf);
    return;
  }
  // Unchanged entries are not written (nor marked): a spawn re-assigns the
  // leaf of every prototype it keeps in place.
  if (LeafOf(id) == leaf) return;
  Put<uint32_t>(owners_->mutable_record(id / kOwnersPerRecord) + 4ull * (id % kOwnersPerRecord), leaf);
}

Status IhdrRegressor::EnsureOwner(uint32_t id) {
  if (!owners_) return Status::Ok();
  while (owners_->size() <= id / kOwnersPerRecord) SAIL_RETURN_IF_ERROR(owners_->Append().status());
  return Status::Ok();
}

// ---- MDF and SDNLL --------------------------------------------------------

void IhdrRegressor::Project(uint32_t node, const float* x, double* xp) const {
  const std::byte* r = CNODE(node);
  const uint32_t dim = NodeDim(r);
  const float* basis = Fl(r + L.basis);
  const float* bc = Fl(r + L.bc);
  if (dim == 0) return;
  // One GEMV over the contiguous basis rows (x is read once, not dim times).
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using SmallF = Eigen::Matrix<float, Eigen::Dynamic, 1, 0, kMaxDim, 1>;
  const SmallF v = Eigen::Map<const RowMat>(basis, dim, L.X) * ConstVecMap(x, L.X);
  for (uint32_t k = 0; k < dim; ++k) xp[k] = static_cast<double>(v[k]) - bc[k];
}

void IhdrRegressor::PrefetchRef(uint32_t ref) const {
  // The descent is a chain of dependent reads: a child is known only once its
  // parent's scores are. Requesting every line the search will read of the
  // child's record at once overlaps their DRAM latencies (the hardware
  // prefetcher ramps up line by line and stops at page boundaries); at 1e6
  // prototypes the records are not in cache.
  auto lines = [](const std::byte* a, size_t n) {
    for (size_t o = 0; o < n; o += 64) __builtin_prefetch(a + o);
  };
  if (IsLeaf(ref)) {
    const std::byte* lr = leaves_->record(Index(ref));
    lines(lr, 16 + 4ull * L.bl);
    return;
  }
  const std::byte* r = CNODE(Index(ref));
  if (L.read_end != 0) {
    lines(r, L.read_end);  // v4: the descent's read set is contiguous
    return;
  }
  lines(r, L.xmean);                                    // header, child refs, counts
  lines(r + L.basis, 4ull * L.d * L.X);                 // the projection
  lines(r + L.bc, L.cproj + 4ull * L.q * L.d - L.bc);   // Mᵀc̄, c'
  lines(r + L.linv, L.stride - L.linv);                 // the routing factors
}

void IhdrRegressor::PrefetchUpdates(const float* y) const {
  // Learn's descent updates, per node of path_, the y-means (to find the
  // label), the labelled pair's x-mean row and the live projected statistics:
  // at 1e6 prototypes each a DRAM miss, one node after the other. Requesting
  // them for all levels first overlaps those misses; the labels found here are
  // only a guess for the prefetch (the descent decides).
  auto lines = [](const std::byte* a, size_t n) {
    for (size_t o = 0; o < n; o += 64) __builtin_prefetch(a + o);
  };
  if (L.Y == 0) return;
  for (size_t i = 0; i + 1 < path_.size(); ++i) {
    const std::byte* r = CNODE(Index(entries_[path_[i]].ref));
    lines(r, 64);
    for (uint32_t c = 0; c < NodeNc(r); ++c) {
      lines(r + L.count + c * L.count_step, 8);
      lines(reinterpret_cast<const std::byte*>(L.Ym(r, c)), 4ull * L.Y);
    }
  }
  for (size_t i = 0; i + 1 < path_.size(); ++i) {
    const std::byte* r = CNODE(Index(entries_[path_[i]].ref));
    const uint32_t nc = NodeNc(r);
    uint32_t j = 0;
    float best = std::numeric_limits<float>::infinity();
    for (uint32_t c = 0; c < nc; ++c) {
      const float d2 = SquaredDistance(L.Ym(r, c), y, L.Y);
      if (d2 < best) best = d2, j = c;
    }
    lines(reinterpret_cast<const std::byte*>(L.Xm(r, j)), 4ull * L.X);
    lines(r + L.cproj_live + j * L.cpl_step, 4ull * L.d);
    lines(r + L.gamma_live + j * L.gml_step, 4ull * L.d * L.d);
  }
}

uint32_t IhdrRegressor::BestChild(uint32_t node, const double* xp, double* scores) const {
  Scores(node, xp, scores);
  const uint32_t nc = NodeNc(CNODE(node));
  uint32_t c = 0;
  for (uint32_t i = 1; i < nc; ++i)
    if (scores[i] < scores[c]) c = i;
  return c;
}

void IhdrRegressor::Scores(uint32_t node, const double* xp, double* scores) const {
  const std::byte* r = CNODE(node);
  const uint32_t nc = NodeNc(r), dim = NodeDim(r);
  if (dim == 0) {
    for (uint32_t i = 0; i < nc; ++i) scores[i] = 0;
    return;
  }
  const float* cproj = Fl(r + L.cproj);
  const double* linv = D64(r + L.linv);
  const double* logdet = D64(r + L.logdet);
  const size_t dd = size_t{L.d} * L.d;
  double diff[kMaxQ];
  for (uint32_t i = 0; i < nc; ++i) {
    for (uint32_t a = 0; a < dim; ++a) diff[a] = xp[a] - cproj[size_t{i} * L.d + a];
    const double* li = linv + i * dd;
    double s = 0;
    for (uint32_t a = 0; a < dim; ++a) {
      double t = 0;
      for (uint32_t b = 0; b <= a; ++b) t += li[a * L.d + b] * diff[b];
      s += t * t;
    }
    scores[i] = 0.5 * s + logdet[i];
  }
}

void IhdrRegressor::FitFactors(uint32_t node, int changed) {
  std::byte* r = NODE(node);
  const uint32_t nc = NodeNc(r), dim = NodeDim(r);
  double* linv = D64(r + L.linv);
  double* logdet = D64(r + L.logdet);
  double* wnorm = D64(r + L.wnorm);
  // The previous factors' norms and the drift accumulated since the snapshot
  // (a count change moves S_w and so every W_i; the beam's bound needs it).
  double old_ld[kMaxQ] = {}, drift_e[kMaxQ] = {}, drift_g[kMaxQ] = {};
  const bool track = L.d >= 3 && changed >= 0;
  if (track) {
    old_linv_.assign(linv, linv + size_t{nc} * L.d * L.d);
    for (uint32_t i = 0; i < nc; ++i) {
      const double* li = linv + size_t{i} * L.d * L.d;
      old_ld[i] = logdet[i];
      drift_e[i] = li[kDriftE];
      drift_g[i] = li[kDriftG];
    }
  }
  std::memset(linv, 0, 8ull * L.q * L.d * L.d);
  std::memset(logdet, 0, 8ull * L.q);
  std::memset(wnorm, 0, 8ull * L.q);
  if (dim == 0) return;
  const IhdrParams& p = config_.params;
  const double n = static_cast<double>(Get<uint64_t>(r + 24));  // n when the routing was fitted
  const double q = p.q;
  const double be = std::min((n - 1) * (q - 1), p.n_s);
  const double bm = std::min(std::max(2 * (n - q) / q, 0.0), p.n_s);
  const double bg = std::max(2 * (n - q) / (q * q), 0.0);
  const double b = std::max(be + bm + bg, 1e-12);
  const double we = be / b, wm = bm / b, wg = bg / b;
  // S_w is weighted by the current cluster counts: those of the refit
  // (sw_live = 0) or the live ones (sw_live = 1: UpdateInternal refits the
  // factors after every count change). Either way the factors are stored, so
  // a reopened tree routes exactly as before.
  // Plain loops on the stack (d ≤ 15): this runs after every count change on
  // a learning path, and Eigen's dynamic-size LLT costs ~1 µs per call here.
  const float* gamma = Fl(r + L.gamma);
  const uint32_t d = dim, ld = L.d;
  double sw[kMaxDim * kMaxDim] = {};
  if (wm > 0) {
    double total = 0;
    for (uint32_t i = 0; i < nc; ++i) {
      const double c = static_cast<double>(L.Count(r, i));
      total += c;
      const float* g = gamma + size_t{i} * ld * ld;
      for (uint32_t a = 0; a < d; ++a)
        for (uint32_t bb = 0; bb < d; ++bb) sw[a * d + bb] += c * g[a * ld + bb];
    }
    if (total > 0)
      for (uint32_t a = 0; a < d * d; ++a) sw[a] /= total;
  }
  const double diag = we * p.rho2 + 1e-9 * p.rho2;
  double w[kMaxDim * kMaxDim];
  for (uint32_t i = 0; i < nc; ++i) {
    double* li = linv + size_t{i} * ld * ld;
    const float* g = gamma + size_t{i} * ld * ld;
    for (uint32_t a = 0; a < d; ++a)
      for (uint32_t bb = 0; bb < d; ++bb)
        w[a * d + bb] = (a == bb ? diag : 0.0) + (wm > 0 ? wm * sw[a * d + bb] : 0.0) +
                        (wg > 0 ? wg * g[a * ld + bb] : 0.0);
    // Cholesky W = L Lᵀ in place (lower triangle).
    bool ok = true;
    for (uint32_t j = 0; j < d && ok; ++j) {
      double sjj = w[j * d + j];
      for (uint32_t k = 0; k < j; ++k) sjj -= w[j * d + k] * w[j * d + k];
      if (!(sjj > 0)) {
        ok = false;
        break;
      }
      const double ljj = std::sqrt(sjj);
      w[j * d + j] = ljj;
      for (uint32_t a = j + 1; a < d; ++a) {
        double sij = w[a * d + j];
        for (uint32_t k = 0; k < j; ++k) sij -= w[a * d + k] * w[j * d + k];
        w[a * d + j] = sij / ljj;
      }
    }
    if (!ok) {
      // Degenerate metric: the Euclidean score ½|d|²/ρ².
      for (uint32_t a = 0; a < d; ++a) li[a * ld + a] = 1.0 / std::sqrt(p.rho2);
      wnorm[i] = 1.0 / p.rho2;
      if (L.d >= 3) li[kDriftE] = li[kDriftG] = std::numeric_limits<double>::infinity();  // no bound
      continue;
    }
    // L⁻¹ (lower) by forward substitution, ln|W|/2 = Σ ln L_aa, ‖L⁻¹‖_F².
    double logsum = 0, frob = 0;
    for (uint32_t a = 0; a < d; ++a) {
      logsum += std::log(w[a * d + a]);
      li[a * ld + a] = 1.0 / w[a * d + a];
      for (uint32_t c = 0; c < a; ++c) {
        double t = 0;
        for (uint32_t k = c; k < a; ++k) t += w[a * d + k] * li[k * ld + c];
        li[a * ld + c] = -t / w[a * d + a];
      }
      for (uint32_t c = 0; c <= a; ++c) frob += li[a * ld + c] * li[a * ld + c];
    }
    logdet[i] = logsum;
    // ‖W⁻¹‖₂ = ‖L⁻¹‖₂² ≤ ‖L⁻¹‖_F²: a cheap, safe bound for the beam's margin.
    wnorm[i] = frob;
    if (track) {
      // ‖W⁻¹(new) − W⁻¹(old)‖₂ ≤ its Frobenius norm, with W⁻¹ = L⁻ᵀL⁻¹ from
      // both factors (only S_w's count weights changed, and only if w_m > 0);
      // summed over the count changes since the snapshot (triangle inequality).
      double e = 0;
      if (wm > 0) {
        const double* lo = old_linv_.data() + size_t{i} * ld * ld;
        for (uint32_t a = 0; a < d; ++a) {
          for (uint32_t c = 0; c <= a; ++c) {
            double t = 0;
            for (uint32_t k = a; k < d; ++k) t += li[k * ld + a] * li[k * ld + c] - lo[k * ld + a] * lo[k * ld + c];
            e += (a == c ? 1.0 : 2.0) * t * t;
          }
        }
        e = std::sqrt(e);
      }
      li[kDriftE] = drift_e[i] + e;
      li[kDriftG] = drift_g[i] + std::abs(logsum - old_ld[i]);
    }
  }
}

void IhdrRegressor::RefreshMdf(uint32_t node) {
  std::byte* r = NODE(node);
  const uint32_t nc = NodeNc(r);
  const uint32_t X = L.X;
  float* cbar = Fl(r + L.cbar);
  float* basis = Fl(r + L.basis);
  float* bc = Fl(r + L.bc);
  float* cproj = Fl(r + L.cproj);
  VecMap cb(cbar, X);
  cb.setZero();
  for (uint32_t i = 0; i < nc; ++i) cb += ConstVecMap(L.Xm(r, i), X);
  cb /= static_cast<float>(nc);
  // Modified Gram–Schmidt on the scatter vectors c_i − c̄; near-dependent
  // vectors (residual < 1e-4 of their norm) are dropped.
  const uint32_t old_dim = NodeDim(r);
  uint32_t dim = 0;
  for (uint32_t i = 0; i < nc && dim < L.d; ++i) {
    VecMap v(basis + size_t{dim} * X, X);
    v = ConstVecMap(L.Xm(r, i), X) - cb;
    const float n0 = v.norm();
    if (!(n0 > 0)) continue;
    for (uint32_t k = 0; k < dim; ++k) {
      ConstVecMap bk(basis + size_t{k} * X, X);
      v -= bk.dot(v) * bk;
    }
    const float n1 = v.norm();
    if (!(n1 > 1e-4f * n0)) continue;
    v /= n1;
    ++dim;
  }
  for (uint32_t k = dim; k < L.d; ++k) VecMap(basis + size_t{k} * X, X).setZero();
  for (uint32_t k = 0; k < L.d; ++k) bc[k] = k < dim ? Dot(basis + size_t{k} * X, cbar, X) : 0.0f;
  for (uint32_t i = 0; i < L.q; ++i) {
    for (uint32_t k = 0; k < L.d; ++k) {
      cproj[size_t{i} * L.d + k] =
          (i < nc && k < dim) ? Dot(basis + size_t{k} * X, L.Xm(r, i), X) - bc[k] : 0.0f;
    }
  }
  if (dim < old_dim) {
    // Dimensions that vanished: clear their covariance rows/columns.
    for (uint32_t i = 0; i < L.q; ++i) {
      float* g = L.Gml(r, i);
      for (uint32_t a = 0; a < L.d; ++a)
        for (uint32_t b = 0; b < L.d; ++b)
          if (a >= dim || b >= dim) g[a * L.d + b] = 0;
    }
  }
  Put<uint32_t>(r + 12, dim);
  // The routing snapshot takes the live covariances (kept in the previous
  // frame; the frames of a node change little between snapshots) and n.
  for (uint32_t i = 0; i < L.q; ++i) {
    std::memcpy(Fl(r + L.gamma) + size_t{i} * L.d * L.d, L.Gml(r, i), 4ull * L.d * L.d);
    std::memcpy(L.Cpl(r, i), Fl(r + L.cproj) + size_t{i} * L.d, 4ull * L.d);
  }
  Put<uint64_t>(r + 24, L.N(r));
  // Every refit is followed by a re-homing (at once or migrated) that places
  // each prototype below where this routing sends it.
  Put<uint32_t>(r + 20, (NodeFlags(r) & ~kFlagNoPrune) | (L.d >= 3 ? kFlagDrift : 0u));
  FitFactors(node);
  ++fits_;
}

// ---- Search ---------------------------------------------------------------

void IhdrRegressor::Search(const float* x, SearchResult& out) {
  out = SearchResult{};
  entries_.clear();
  xp_.clear();
  leaf_entries_.clear();
  frontier_.clear();
  entries_.push_back({root_, -1, 0, 0});
  xp_.resize(kMaxQ);
  frontier_.push_back(0);
  uint32_t primary = 0;
  // The shadow path: from the migrating node, the child its previous routing
  // picks, then greedy below. Prototypes placed before the migration started
  // and not yet re-homed sit at its end, so it is always kept (like the
  // primary path), whatever the beam's width.
  uint32_t shadow_e = kNoNode;
  const uint32_t k = config_.params.beam;
  const double dx = config_.params.delta_x;
  ++work_.searches;
  while (!frontier_.empty()) {
    ++work_.depth_sum;
    cand_.clear();
    uint32_t greedy = kNoNode;
    double greedy_score = 0;
    uint32_t greedy_parent = 0, greedy_slot = 0;
    uint32_t sh_parent = kNoNode, sh_slot = 0;
    double sh_score = 0;
    for (uint32_t e : frontier_) {
      const uint32_t ref = entries_[e].ref;
      if (IsLeaf(ref)) {
        leaf_entries_.push_back(e);
        if (e == primary) out.primary = static_cast<int32_t>(e);
        continue;
      }
      const uint32_t node = Index(ref);
      double* xp = xp_.data() + size_t{e} * kMaxQ;
      ++work_.nodes_scored;
      Project(node, x, xp);
      const std::byte* r = CNODE(node);
      const uint32_t nc = NodeNc(r);
      Scores(node, xp, scores_.data());
      uint32_t bi = 0;
      for (uint32_t i = 1; i < nc; ++i)
        if (scores_[i] < scores_[bi]) bi = i;
      // δx-feasibility: routing put every prototype below child i at a point z0
      // where s_i(z0) ≤ s_j(z0) for all j (scores of then). A prototype within
      // δx of x has moved at most τ = kDriftFraction·δx since (its x̄ drift is
      // re-checked beyond that), so z0 lies within ρ = δx + τ of xp (the basis
      // is orthonormal). The scores of now differ from those of then by at most
      // ½E_i|z − c'_i|² + G_i (factor drift since the snapshot), and on the ρ
      // ball s_i − s_b falls by at most (|∇s_i| + |∇s_b|)ρ + ½(‖W_i⁻¹‖ +
      // ‖W_b⁻¹‖)ρ², with |∇s_i(xp)| ≤ ‖W_i⁻¹‖ |xp − c'_i|. A child beyond the
      // sum of these cannot hold the answer and is not expanded.
      const uint32_t dim = NodeDim(r);
      const double rho = dx * (1.0 + kDriftFraction);
      // Bit i of the result: child i of record rec may hold a prototype within
      // δx (rec is the node or, while it migrates, its shadow: the previous
      // routing, where prototypes not yet re-homed still sit).
      auto feasible = [&](const std::byte* rec, const double* xq, const double* sq, uint32_t n_c, uint32_t rdim) {
        if (!(NodeFlags(rec) & kFlagDrift) || (NodeFlags(rec) & kFlagNoPrune)) return ~0u;
        const float* cp = Fl(rec + L.cproj);
        const double* wn = D64(rec + L.wnorm);
        const double* li = D64(rec + L.linv);
        const size_t dd = size_t{L.d} * L.d;
        uint32_t b = 0;
        for (uint32_t i = 1; i < n_c; ++i)
          if (sq[i] < sq[b]) b = i;
        double dist[kMaxQ], bound[kMaxQ];
        for (uint32_t i = 0; i < n_c; ++i) {
          double d2 = 0;
          for (uint32_t a = 0; a < rdim; ++a) {
            const double t = xq[a] - cp[size_t{i} * L.d + a];
            d2 += t * t;
          }
          dist[i] = std::sqrt(d2);
          const double far = dist[i] + rho;
          bound[i] = wn[i] * dist[i] * rho + 0.5 * wn[i] * rho * rho + 0.5 * li[i * dd + kDriftE] * far * far +
                     li[i * dd + kDriftG];
        }
        uint32_t ok = 1u << b;
        for (uint32_t i = 0; i < n_c; ++i) {
          if (i != b && sq[i] - sq[b] <= margin_scale_ * (bound[i] + bound[b])) ok |= 1u << i;
        }
        return ok;
      };
      uint32_t ok_mask = prune_ ? feasible(r, xp, scores_.data(), nc, dim) : ~0u;
      if (e == shadow_e) sh_parent = e, sh_slot = bi, sh_score = scores_[bi];
      if (node == active_) {
        const std::byte* sr = CNODE(shadow_);
        double xo[kMaxQ], so[kMaxQ];
        Project(shadow_, x, xo);
        Scores(shadow_, xo, so);
        const uint32_t onc = NodeNc(sr);
        if (prune_) ok_mask |= feasible(sr, xo, so, onc, NodeDim(sr));
        uint32_t ob = 0;
        for (uint32_t i = 1; i < onc; ++i)
          if (so[i] < so[ob]) ob = i;
        if ((e == primary || e == shadow_e) && ob != bi) sh_parent = e, sh_slot = ob, sh_score = scores_[ob];
      }
      for (uint32_t i = 0; i < nc; ++i) {
        if (i != bi && !((ok_mask >> i) & 1u)) continue;
        cand_.push_back({scores_[i], (e << 4) | i});
      }
      if (e == primary) {
        greedy = bi;
        greedy_score = scores_[bi];
        greedy_parent = e;
        greedy_slot = bi;
      }
    }
    next_.clear();
    if (greedy != kNoNode) {
      const uint32_t child = U32(CNODE(Index(entries_[greedy_parent].ref)) + L.child)[greedy_slot];
      PrefetchRef(child);
      entries_.push_back({child, static_cast<int32_t>(greedy_parent), greedy_slot, greedy_score});
      primary = static_cast<uint32_t>(entries_.size() - 1);
      next_.push_back(primary);
    }
    shadow_e = kNoNode;
    if (sh_parent != kNoNode && !(greedy != kNoNode && sh_parent == greedy_parent && sh_slot == greedy_slot)) {
      const uint32_t child = U32(CNODE(Index(entries_[sh_parent].ref)) + L.child)[sh_slot];
      entries_.push_back({child, static_cast<int32_t>(sh_parent), sh_slot, sh_score});
      shadow_e = static_cast<uint32_t>(entries_.size() - 1);
      next_.push_back(shadow_e);
    }
    // k − 1 others beside the primary path (k when it has ended), as before.
    const size_t others_max = greedy != kNoNode ? k - 1 : k;
    size_t others = 0;
    if (k > 1 && !cand_.empty()) {
      const size_t want = std::min<size_t>(cand_.size(), k);
      std::partial_sort(cand_.begin(), cand_.begin() + static_cast<std::ptrdiff_t>(want), cand_.end());
      for (size_t c = 0; c < cand_.size() && others < others_max; ++c) {
        const uint32_t pe = cand_[c].second >> 4, slot = cand_[c].second & 15;
        if (pe == greedy_parent && slot == greedy_slot && greedy != kNoNode) continue;
        if (shadow_e != kNoNode && pe == sh_parent && slot == sh_slot) continue;
        const uint32_t child = U32(CNODE(Index(entries_[pe].ref)) + L.child)[slot];
        entries_.push_back({child, static_cast<int32_t>(pe), slot, cand_[c].first});
        next_.push_back(static_cast<uint32_t>(entries_.size() - 1));
        ++others;
      }
    }
    if (xp_.size() < entries_.size() * kMaxQ) xp_.resize(entries_.size() * kMaxQ);
    std::swap(frontier_, next_);
  }
  // Scan the microclusters of every reached leaf, the primary leaf first.
  // A distance is abandoned as soon as its partial sum exceeds what it has to
  // beat (partial sums of squares never decrease, so nothing that matters is
  // lost): in the primary leaf, the leaf's best so far; elsewhere the beam's
  // best, and, once the primary leaf has an answer, δx² as well, because a
  // prototype outside the primary leaf is only ever the answer when it lies
  // within δx (Retrieve's rule). So best/best_d2 are the exact beam nearest
  // when that is within δx (or the primary leaf is empty), else ≥ δx².
  const uint32_t X = config_.shape.x_dim;
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const float dx2 = config_.params.delta_x * config_.params.delta_x;
  if (out.primary >= 0) {
    auto it = std::find(leaf_entries_.begin(), leaf_entries_.end(), static_cast<uint32_t>(out.primary));
    if (it != leaf_entries_.end()) std::rotate(leaf_entries_.begin(), it, it + 1);
  }
  for (uint32_t e : leaf_entries_) {
    const std::byte* lr = leaves_->record(Index(entries_[e].ref));
    const uint32_t m = LeafCount(lr);
    const uint32_t* ids = LeafIds(lr);
    const bool is_primary = static_cast<int32_t>(e) == out.primary;
    ++work_.leaves_scanned;
    work_.leaf_reads += m;
    // The row sketch skips rows certainly farther than `cut`: the bound, or
    // with none yet (the primary leaf), the distance of the row with the
    // smallest lower bound. A row farther than that row is not the leaf's
    // first nearest, and being skipped, it cannot change which row is.
    // The first block of 64 dims of a microcluster (most distances are
    // abandoned after it) is requested for all the rows the scan may read at
    // once, for the same reason as PrefetchRef. With the sketch, only the
    // rows it cannot skip: the sketches and the probe cost two round trips
    // first, but most rows of a 256-row leaf are skipped, and their first
    // blocks would be read from memory for nothing (session 21: −4 to −9 µs
    // at 1e6, nothing at 1e4).
    auto prefetch_row = [&](uint32_t j) {
      const std::byte* px = reinterpret_cast<const std::byte*>(store_->x(ids[j]));
      for (uint32_t o = 0; o < 256; o += 64) __builtin_prefetch(px + o);
    };
    float cut = kInf;
    uint32_t probe = m;  // the probed row, whose full distance is `cut`
    const bool sketched = SketchBounds(ids, m);
    if (sketched) {
      cut = out.best == kNoPrototype ? kInf : out.best_d2;
      if (!is_primary && out.primary_best != kNoPrototype) cut = std::min(cut, dx2);
      if (!(cut < kInf) && m > 1) {
        probe = static_cast<uint32_t>(std::min_element(sketch_lb_.begin(), sketch_lb_.begin() + m) -
                                      sketch_lb_.begin());
        cut = SquaredDistanceBounded(store_->x(ids[probe]), x, X, kInf);
      }
      // The bound only falls during the scan, so a row skipped now stays skipped.
      for (uint32_t j = 0; j < m; ++j)
        if (j != probe && !(sketch_lb_[j] > cut)) prefetch_row(j);
    } else {
      for (uint32_t j = 0; j < m; ++j) prefetch_row(j);
    }

    for (uint32_t j = 0; j < m; ++j) {
      float bound = out.best == kNoPrototype ? kInf : out.best_d2;
      if (!is_primary && out.primary_best != kNoPrototype) bound = std::min(bound, dx2);
      if (sketched && sketch_lb_[j] > std::min(bound, cut)) {
        ++work_.sketch_skips;
        continue;
      }
      // The probe's full distance decides as its bounded one would: a sum
      // abandoned above the bound is rejected, and so is the full one.
      const float d2 = j == probe ? cut : SquaredDistanceBounded(store_->x(ids[j]), x, X, bound);
      if (d2 > bound || (out.best != kNoPrototype && !(d2 < out.best_d2))) continue;
      out.best = ids[j];
      out.best_d2 = d2;
      out.best_entry = static_cast<int32_t>(e);
      if (is_primary) {
        out.primary_best = ids[j];
        out.primary_d2 = d2;
      }
    }
  }
}

void IhdrRegressor::CachedSearch(const float* x, SearchResult& out) {
  const uint32_t X = config_.shape.x_dim;
  // Rows not sketched yet (Learn sketches the rows it creates) get their
  // sketches; the query's sketch is renewed whenever it may not be x's.
  sketch_->CatchUp(*store_);
  if (cache_valid_ && std::memcmp(cache_x_.data(), x, 4ull * X) == 0) {
    if (sketch_->ready() && !sketch_->has_query()) sketch_->Query(x);
    out = cache_;
    return;
  }
  // Invalid until Search returns: a Search that throws (allocation) must not
  // leave the old x cached beside the new x's query sketch.
  cache_valid_ = false;
  sketch_->Query(x);
  Search(x, out);
  std::memcpy(cache_x_.data(), x, 4ull * X);
  cache_ = out;
  cache_valid_ = true;
}

Retrieval IhdrRegressor::Retrieve(std::span<const float> x) {
  SearchResult s;
  CachedSearch(x.data(), s);
  Retrieval r;
  uint32_t id = kNoPrototype;
  float d2 = 0;
  const float dx = config_.params.delta_x;
  if (s.best != kNoPrototype && s.best_d2 <= dx * dx) {
    id = s.best, d2 = s.best_d2;
  } else {
    if (s.primary_best != kNoPrototype) {
      id = s.primary_best, d2 = s.primary_d2;
    } else if (s.best != kNoPrototype) {
      id = s.best, d2 = s.best_d2;  // the primary leaf is empty
    }
    // The primary region: an input not seen before is answered from the
    // neighbourhood of its primary leaf, not from that leaf alone (a leaf
    // boundary cuts through the neighbours of a point near it). The margin
    // keeps the primary leaf's (discriminant) answer unless the region's is
    // clearly nearer: where noise dimensions dominate Euclidean distances
    // (issue 3 item 2), all candidates are about equally far.
    // The margin's reference is this discriminant answer, whichever leaf it
    // came from; with none (empty primary leaf and beam) the nearest found
    // answers. Backtracking keeps the same reference, tightened to the
    // region's answer only when the region replaced it.
    const float margin_bound = id == kNoPrototype ? std::numeric_limits<float>::infinity()
                                                  : static_cast<float>((1.0 - region_margin_) * d2);
    // The rows of the region and then of backtracking's leaves are gathered
    // first and scanned in two lists, in the same order and with the same
    // bounds as leaf by leaf: which leaves are read does not depend on the
    // distances, and a list requests all its leaves' rows at once instead of
    // one leaf's dependent reads after another's.
    const uint32_t discriminant = id;
    // A later step's bound: the margin's, tightened to the answer once an
    // earlier step replaced the discriminant one.
    auto next_bound = [&] { return id == discriminant ? margin_bound : std::min(margin_bound, d2); };
    scan_ids_.clear();
    int32_t top = s.primary;
    for (uint32_t l = 0; top >= 0 && l < region_levels_ && entries_[top].parent >= 0; ++l) top = entries_[top].parent;
    if (top != s.primary && region_budget_ > 0) {
      const uint32_t primary_leaf = entries_[s.primary].ref;
      uint32_t read = 0;
      ++work_.region_walks;
      region_stack_.clear();
      region_stack_.push_back(entries_[top].ref);
      // Depth first, children in slot order; a deterministic walk of the
      // tree's records, which it does not change.
      while (!region_stack_.empty() && read < region_budget_) {
        const uint32_t ref = region_stack_.back();
        region_stack_.pop_back();
        ++work_.region_nodes;
        if (!IsLeaf(ref)) {
          const std::byte* nr = CNODE(Index(ref));
          const uint32_t* ch = U32(nr + L.child);
          for (uint32_t c = NodeNc(nr); c-- > 0;) {
            if (IsLeaf(ch[c])) __builtin_prefetch(leaves_->record(Index(ch[c])));
            region_stack_.push_back(ch[c]);
          }
          continue;
        }
        if (ref == primary_leaf) continue;
        const std::byte* lr = leaves_->record(Index(ref));
        const uint32_t m = std::min(LeafCount(lr), region_budget_ - read);
        const uint32_t* ids = LeafIds(lr);
        read += m;
        work_.region_reads += m;
        scan_ids_.insert(scan_ids_.end(), ids, ids + m);
      }
    }
    const uint32_t in_region = static_cast<uint32_t>(scan_ids_.size());
    if (backtrack_leaves_ > 0 && s.primary >= 0) Backtrack(x.data(), s);
    float bound = margin_bound;
    ScanForNearer(scan_ids_.data(), in_region, x.data(), bound, id, d2);
    bound = next_bound();
    ScanForNearer(scan_ids_.data() + in_region, static_cast<uint32_t>(scan_ids_.size()) - in_region, x.data(), bound,
                  id, d2);
    if (temporal_) {
      // The temporal candidates, under the same margin rule.
      uint32_t tc[kTemporalChain + 1];
      const uint32_t nt = TemporalCandidates(tc);
      work_.temporal_reads += nt;
      bound = next_bound();
      ScanForNearer(tc, nt, x.data(), bound, id, d2);
    }
  }
  if (id == kNoPrototype) return r;
  r.prototype = id;
  r.distance = std::sqrt(d2);
  r.x_mean = XMean(id);
  r.y_mean = YMean(id);
  r.payload = store_->payload(id);
  return r;
}

uint32_t IhdrRegressor::TemporalCandidates(uint32_t* out) const {
  const uint64_t count = store_->size();
  uint32_t n = 0;
  auto add = [&](uint64_t c) {
    if (c >= count) return;
    const uint32_t id = static_cast<uint32_t>(c);
    if (std::find(out, out + n, id) == out + n) out[n++] = id;
  };
  if (count > 0) add(count - 1);
  for (uint32_t k = 0; k < kTemporalChain; ++k)
    if (chain_[k] != kNoPrototype) add(uint64_t{chain_[k]} + k + 1);
  return n;
}

void IhdrRegressor::Backtrack(const float* x, const SearchResult& s) {
  auto after = [](const std::pair<double, uint32_t>& a, const std::pair<double, uint32_t>& b) { return a > b; };
  bt_heap_.clear();
  double sc[kMaxQ], xq[kMaxQ];
  // The alternatives along the primary path, keyed by their SDNLL gap to the
  // child the path took (the projections are the search's own).
  for (int32_t e = s.primary; entries_[e].parent >= 0; e = entries_[e].parent) {
    const uint32_t pe = static_cast<uint32_t>(entries_[e].parent);
    const uint32_t node = Index(entries_[pe].ref);
    Scores(node, xp_.data() + size_t{pe} * kMaxQ, sc);
    const std::byte* nr = CNODE(node);
    const uint32_t* ch = U32(nr + L.child);
    const uint32_t taken = entries_[e].slot;
    for (uint32_t c = 0; c < NodeNc(nr); ++c)
      if (c != taken) bt_heap_.push_back({sc[c] - sc[taken], ch[c]});
  }
  std::make_heap(bt_heap_.begin(), bt_heap_.end(), after);
  ++work_.backtracks;
  // Empty leaves do not count against the budget, so the pops are capped as
  // well: the work of one call stays bounded (a descent to a leaf is at most
  // a path's length of pops).
  const uint64_t max_pops = uint64_t{backtrack_leaves_} * kMaxBacktrackPopsPerLeaf;
  uint32_t scanned = 0;
  uint64_t pops = 0;
  while (!bt_heap_.empty() && scanned < backtrack_leaves_ && pops++ < max_pops) {
    std::pop_heap(bt_heap_.begin(), bt_heap_.end(), after);
    const auto [pri, ref] = bt_heap_.back();
    bt_heap_.pop_back();
    if (!IsLeaf(ref)) {
      const uint32_t node = Index(ref);
      ++work_.bt_nodes;
      Project(node, x, xq);
      Scores(node, xq, sc);
      const std::byte* nr = CNODE(node);
      const uint32_t* ch = U32(nr + L.child);
      const uint32_t nc = NodeNc(nr);
      uint32_t bi = 0;
      for (uint32_t c = 1; c < nc; ++c)
        if (sc[c] < sc[bi]) bi = c;
      for (uint32_t c = 0; c < nc; ++c) {
        bt_heap_.push_back({pri + (sc[c] - sc[bi]), ch[c]});
        std::push_heap(bt_heap_.begin(), bt_heap_.end(), after);
      }
      continue;
    }
    // The primary leaf is never queued: only the children off the primary
    // path and their subtrees are.
    const std::byte* lr = leaves_->record(Index(ref));
    const uint32_t m = LeafCount(lr);
    if (m == 0) continue;
    ++scanned;
    ++work_.bt_leaves;
    work_.bt_reads += m;
    scan_ids_.insert(scan_ids_.end(), LeafIds(lr), LeafIds(lr) + m);
  }
}

bool IhdrRegressor::SketchBounds(const uint32_t* ids, uint32_t m) {
  if (!sketch_->has_query()) return false;
  if (sketch_lb_.size() < m) sketch_lb_.resize(m);
  for (uint32_t j = 0; j < m; ++j) sketch_->Prefetch(ids[j]);
  for (uint32_t j = 0; j < m; ++j) sketch_lb_[j] = sketch_->LowerBoundOf(ids[j]);
  return true;
}

void IhdrRegressor::ScanForNearer(const uint32_t* ids, uint32_t m, const float* x, float& bound, uint32_t& id,
                                  float& d2) {
  const uint32_t X = config_.shape.x_dim;
  // With no answer yet every row is read (the first one answers).
  const bool sketched = id != kNoPrototype && m > 1 && SketchBounds(ids, m);
  // The row with the smallest lower bound is measured first: a row farther
  // than it is not the first nearest below the bound, and being skipped, it
  // cannot change which row is (the scan keeps its order), so `cut` skips
  // more than the bound alone.
  float cut = bound;
  uint32_t probe = m;  // the probed row, and its distance bounded by the initial bound
  float probe_d2 = 0;
  if (sketched) {
    const uint32_t jp =
        static_cast<uint32_t>(std::min_element(sketch_lb_.begin(), sketch_lb_.begin() + m) - sketch_lb_.begin());
    if (sketch_lb_[jp] <= bound) {
      probe = jp;
      probe_d2 = SquaredDistanceBounded(store_->x(ids[jp]), x, X, bound);
      cut = std::min(cut, probe_d2);
    }
  }
  // The first block of every row at once (most distances are abandoned after
  // it), for the same reason as PrefetchRef; the bound only falls during the
  // scan, so a row the sketch skips now stays skipped.
  for (uint32_t j = 0; j < m; ++j) {
    if (sketched && sketch_lb_[j] > cut) continue;
    const std::byte* px = reinterpret_cast<const std::byte*>(store_->x(ids[j]));
    for (uint32_t o = 0; o < 256; o += 64) __builtin_prefetch(px + o);
  }
  for (uint32_t j = 0; j < m; ++j) {
    if (sketched && sketch_lb_[j] > std::min(bound, cut)) {
      ++work_.sketch_skips;
      continue;
    }
    // The probe's value decides as a fresh one would: the bound only fell
    // since, and a sum abandoned above a bound stays above a lower one.
    const float dj = j == probe ? probe_d2 : SquaredDistanceBounded(store_->x(ids[j]), x, X, bound);
    // With no answer yet, the first prototype answers even at an infinite
    // distance (finite inputs whose squared distance overflows), as Search's
    // scan does.
    if (!(dj < bound) && id != kNoPrototype) continue;
    bound = dj;
    id = ids[j], d2 = dj;
  }
}

// ---- Learning -------------------------------------------------------------

StatusOr<int> IhdrRegressor::AddPair(uint32_t node, const float* x, const float* y) {
  // REQUIRES: CanAddPair(node). A large subtree migrates from the routing
  // before the new pair (taken into the shadow now).
  const bool migrate = !SubtreeAtMost(node, kSyncRehome);
  if (migrate) SAIL_RETURN_IF_ERROR(TakeShadow(node));
  SAIL_ASSIGN_OR_RETURN(uint32_t leaf, NewLeaf(NodeDepth(CNODE(node)) + 1));
  std::byte* r = NODE(node);
  const uint32_t i = NodeNc(r);
  const uint64_t n0 = L.N(r);
  std::memcpy(L.Xm(r, i), x, 4ull * L.X);
  if (L.Y > 0) std::memcpy(L.Ym(r, i), y, 4ull * L.Y);
  L.SetCount(r, i, 1);
  U32(r + L.child)[i] = kLeafBit | leaf;
  std::memset(L.Gml(r, i), 0, 4ull * L.d * L.d);
  Put<uint32_t>(r + 8, i + 1);
  L.SetN(r, n0 + 1);
  RefreshMdf(node);
  if (migrate) {
    BeginMigration(node);
  } else {
    SAIL_RETURN_IF_ERROR(Rehome(node));
  }
  return static_cast<int>(i);
}

StatusOr<int> IhdrRegressor::UpdateInternal(uint32_t node, const float* x, const float* y,
                                            const double* xp, bool allow_new) {
  std::byte* r = NODE(node);
  const uint32_t nc = NodeNc(r);
  const uint32_t dim = NodeDim(r);
  // Virtual label: the nearest y-cluster (the nearest projected x-cluster when
  // there is no output space).
  uint32_t j = 0;
  float best = std::numeric_limits<float>::infinity();
  for (uint32_t i = 0; i < nc; ++i) {
    float d2;
    if (L.Y > 0) {
      d2 = SquaredDistance(L.Ym(r, i), y, L.Y);
    } else {
      d2 = 0;
      for (uint32_t a = 0; a < dim; ++a) {
        const double t = xp[a] - Fl(r + L.cproj)[size_t{i} * L.d + a];
        d2 += static_cast<float>(t * t);
      }
    }
    if (d2 < best) best = d2, j = i;
  }
  const float dy = config_.params.delta_y;
  const uint64_t cap = config_.params.refit_cap;
  const uint64_t n0 = L.N(r);
  const bool plastic = cap == 0 || n0 < cap;  // routing may still change
  if (allow_new && plastic && nc < L.q && L.Y > 0 && best > dy * dy && CanAddPair(node)) return AddPair(node, x, y);
  const uint64_t cnt = L.Count(r, j) + 1;
  L.SetCount(r, j, cnt);
  const AmnesicWeights w = AmnesicWeightsFor(cnt, config_.params.node_amnesic);
  const float wo = static_cast<float>(w.w_old), wn = static_cast<float>(w.w_new);
  VecMap xm(L.Xm(r, j), L.X);
  xm = wo * xm + wn * ConstVecMap(x, L.X);
  if (L.Y > 0) {
    VecMap ym(L.Ym(r, j), L.Y);
    ym = wo * ym + wn * ConstVecMap(y, L.Y);
  }
  // Projected mean and covariance, exact in the current MDF frame.
  float* cp = L.Cpl(r, j);
  float* g = L.Gml(r, j);
  double diff[kMaxQ];
  for (uint32_t a = 0; a < dim; ++a) {
    cp[a] = static_cast<float>(w.w_old * cp[a] + w.w_new * xp[a]);
    diff[a] = xp[a] - cp[a];
  }
  for (uint32_t a = 0; a < dim; ++a)
    for (uint32_t b = 0; b < dim; ++b)
      g[a * L.d + b] = static_cast<float>(w.w_old * g[a * L.d + b] + w.w_new * diff[a] * diff[b]);
  const uint64_t n = n0 + 1;
  L.SetN(r, n);  // v4: no write (n is the header's offset plus the counts)
  // With sw_live = 1, S_w is weighted by the live cluster counts (as S5 and
  // version 1 did), so the factors follow every count change; a re-fit below
  // refits them anyway.
  // Beyond refit_cap the routing is frozen, factors included (v3): their drift
  // would otherwise grow without bound and, with it, the beam's margin.
  // With sw_live = 0 the factors change only at refits (S_w weighted by the
  // counts of then), so there is no drift to bound.
  const bool frozen = cap != 0 && n > cap;
  if (config_.params.sw_live != 0 && !frozen && (n & (n - 1)) != 0) FitFactors(node, static_cast<int>(j));
  // The routing (MDF basis, projected means, covariances, n) is re-fitted only
  // when n reaches a power of two, and every prototype below is then re-homed,
  // so between snapshots routing is fixed and retrieval finds what was stored.
  if ((n & (n - 1)) == 0 && (cap == 0 || n <= cap)) SAIL_RETURN_IF_ERROR(Refit(node));
  return -1;
}

Status IhdrRegressor::InsertExisting(uint32_t id, uint32_t ref, uint32_t parent_node, uint32_t slot) {
  double xp[kMaxQ];
  double sc[kMaxQ];
  const float* x = store_->x(id);
  for (;;) {
    if (IsLeaf(ref)) {
      const uint32_t leaf = Index(ref);
      std::byte* lr = leaves_->mutable_record(leaf);
      const uint32_t m = LeafCount(lr);
      if (m < L.bl) {
        LeafIds(lr)[m] = id;
        Put<uint32_t>(lr + 8, m + 1);
        Put<uint64_t>(lr, LeafN(lr) + store_->count(id));
        SetLeafOf(id, leaf);
        return Status::Ok();
      }
      SAIL_ASSIGN_OR_RETURN(ref, Spawn(leaf, parent_node, slot));
    }
    const uint32_t node = Index(ref);
    Project(node, x, xp);
    const uint32_t c = BestChild(node, xp, sc);
    parent_node = node;
    slot = c;
    ref = U32(CNODE(node) + L.child)[c];
  }
}

Status IhdrRegressor::Rehome(uint32_t node) {
  // Prototypes below each child, in a fixed (depth-first) order.
  std::vector<std::pair<uint32_t, uint32_t>> below;  // (prototype, child slot)
  std::vector<uint32_t> stack;
  const uint32_t nc = NodeNc(CNODE(node));
  for (uint32_t c = 0; c < nc; ++c) {
    stack.assign(1, U32(CNODE(node) + L.child)[c]);
    while (!stack.empty()) {
      const uint32_t ref = stack.back();
      stack.pop_back();
      if (IsLeaf(ref)) {
        const std::byte* lr = leaves_->record(Index(ref));
        for (uint32_t j = 0; j < LeafCount(lr); ++j) below.push_back({LeafIds(lr)[j], c});
      } else {
        const std::byte* r = CNODE(Index(ref));
        for (uint32_t k = NodeNc(r); k-- > 0;) stack.push_back(U32(r + L.child)[k]);
      }
    }
  }
  double xp[kMaxQ];
  double sc[kMaxQ];
  work_.rehome_reads += below.size();
  for (const auto& [id, c] : below) {
    Project(node, store_->x(id), xp);
    Scores(node, xp, sc);
    uint32_t b = 0;
    for (uint32_t i = 1; i < nc; ++i)
      if (sc[i] < sc[b]) b = i;
    if (b == c) continue;
    // Remove id from its leaf (order of the others kept), then insert it below child b.
    const uint32_t leaf = LeafOf(id);
    std::byte* lr = leaves_->mutable_record(leaf);
    const uint32_t m = LeafCount(lr);
    uint32_t* ids = LeafIds(lr);
    uint32_t at = 0;
    while (at < m && ids[at] != id) ++at;
    if (at == m) return Status::Internal("rehome: prototype not in its leaf");
    for (uint32_t j = at; j + 1 < m; ++j) ids[j] = ids[j + 1];
    ids[m - 1] = 0;
    Put<uint32_t>(lr + 8, m - 1);
    const uint64_t pc = store_->count(id);
    Put<uint64_t>(lr, LeafN(lr) > pc ? LeafN(lr) - pc : 0);
    if (active_ != kNoNode) {
      // A migration is in progress and node may lie below it: a prototype moved
      // here could land behind the migration's cursor still placed by the
      // migrating node's previous routing, so it is placed afresh from the root.
      SAIL_RETURN_IF_ERROR(InsertExisting(id, root_, kNoNode, 0));
    } else {
      SAIL_RETURN_IF_ERROR(InsertExisting(id, U32(CNODE(node) + L.child)[b], node, b));
    }
    rehomed_ = true;
  }
  ++sync_rehomes_;
  return Status::Ok();
}

Status IhdrRegressor::Replace(uint32_t id) {
  const float* x = store_->x(id);
  double xp[kMaxQ];
  double sc[kMaxQ];
  uint32_t ref = root_;
  ++work_.rehome_reads;
  while (!IsLeaf(ref)) {
    const uint32_t node = Index(ref);
    Project(node, x, xp);
    ref = U32(CNODE(node) + L.child)[BestChild(node, xp, sc)];
  }
  const uint32_t leaf = LeafOf(id);
  if (Index(ref) == leaf) return Status::Ok();  // routing still sends it where it is
  std::byte* lr = leaves_->mutable_record(leaf);
  const uint32_t m = LeafCount(lr);
  uint32_t* ids = LeafIds(lr);
  uint32_t at = 0;
  while (at < m && ids[at] != id) ++at;
  if (at == m) return Status::Internal("replace: prototype not in its leaf");
  for (uint32_t j = at; j + 1 < m; ++j) ids[j] = ids[j + 1];
  ids[m - 1] = 0;
  Put<uint32_t>(lr + 8, m - 1);
  const uint64_t pc = store_->count(id);
  Put<uint64_t>(lr, LeafN(lr) > pc ? LeafN(lr) - pc : 0);
  return InsertExisting(id, root_, kNoNode, 0);
}

bool IhdrRegressor::SubtreeAtMost(uint32_t node, uint64_t limit) const {
  uint64_t total = 0;
  std::vector<uint32_t> stack;
  const std::byte* r = CNODE(node);
  for (uint32_t c = 0; c < NodeNc(r); ++c) stack.push_back(U32(r + L.child)[c]);
  while (!stack.empty()) {
    const uint32_t ref = stack.back();
    stack.pop_back();
    ++work_.subtree_walks;
    if (IsLeaf(ref)) {
      total += LeafCount(leaves_->record(Index(ref)));
      if (total > limit) return false;
    } else {
      const std::byte* cr = CNODE(Index(ref));
      for (uint32_t c = 0; c < NodeNc(cr); ++c) stack.push_back(U32(cr + L.child)[c]);
    }
  }
  return true;
}

bool IhdrRegressor::Queued(uint32_t node) const {
  return std::find(queue_.begin(), queue_.end(), node) != queue_.end();
}

bool IhdrRegressor::CanAddPair(uint32_t node) {
  if (node == active_ || Queued(node)) return false;
  return active_ == kNoNode || SubtreeAtMost(node, kSyncRehome);
}

Status IhdrRegressor::Refit(uint32_t node) {
  if (node == active_) {
    // Refit again once this migration is done (with the state of then).
    if (!Queued(node) && queue_.size() < kMaxQueue) queue_.push_back(node);
    return Status::Ok();
  }
  if (Queued(node)) return Status::Ok();
  if (SubtreeAtMost(node, kSyncRehome) || (active_ != kNoNode && queue_.size() >= kMaxQueue)) {
    // Small (or, rarely, the queue is full): at once.
    RefreshMdf(node);
    return Rehome(node);
  }
  if (active_ != kNoNode) {
    queue_.push_back(node);
    return Status::Ok();
  }
  SAIL_RETURN_IF_ERROR(TakeShadow(node));
  RefreshMdf(node);
  BeginMigration(node);
  return Status::Ok();
}

Status IhdrRegressor::TakeShadow(uint32_t node) {
  if (shadow_ == kNoNode) {
    SAIL_ASSIGN_OR_RETURN(uint64_t i, internal_->Append());
    shadow_ = static_cast<uint32_t>(i);
  }
  std::memcpy(NODE(shadow_), CNODE(node), L.stride);
  Put<uint32_t>(NODE(shadow_) + 20, NodeFlags(CNODE(node)) | kFlagShadow);
  return Status::Ok();
}

void IhdrRegressor::BeginMigration(uint32_t node) {
  // REQUIRES: TakeShadow(node) before node's routing changed, RefreshMdf after.
  active_ = node;
  cursor_.assign(1, 0);
  ++migrations_;
}

Status IhdrRegressor::StartNextMigration() {
  while (active_ == kNoNode && !queue_.empty()) {
    const uint32_t node = queue_.front();
    queue_.erase(queue_.begin());
    if (SubtreeAtMost(node, kSyncRehome)) {
      RefreshMdf(node);
      SAIL_RETURN_IF_ERROR(Rehome(node));
      continue;
    }
    SAIL_RETURN_IF_ERROR(TakeShadow(node));
    RefreshMdf(node);
    BeginMigration(node);
  }
  return Status::Ok();
}

Status IhdrRegressor::MigrateStep(uint32_t budget) {
  uint32_t done = 0;
  double xp[kMaxQ];
  double sc[kMaxQ];
  std::vector<uint32_t>& ids = next_;  // scratch (the search is over)
  while (active_ != kNoNode && done < budget) {
    // Resolve the cursor to a leaf: follow its slots from active_; a slot past
    // a node's children pops (and advances the parent's); an internal node at
    // the end of the path descends into its first child.
    uint32_t ref = active_;
    size_t i = 0;
    bool exhausted = false;
    for (;;) {
      if (IsLeaf(ref)) {
        cursor_.resize(i);
        break;
      }
      const std::byte* r = CNODE(Index(ref));
      if (i == cursor_.size()) {
        if (cursor_.size() >= kMaxCursor) return Status::Internal("migration: tree deeper than the cursor");
        cursor_.push_back(0);
      }
      if (cursor_[i] >= NodeNc(r)) {
        cursor_.resize(i);
        if (i == 0) {
          exhausted = true;
          break;
        }
        ++cursor_[i - 1];
        ref = active_;
        i = 0;
        continue;
      }
      ref = U32(r + L.child)[cursor_[i]];
      ++i;
    }
    if (exhausted) {
      active_ = kNoNode;
      cursor_.clear();
      SAIL_RETURN_IF_ERROR(StartNextMigration());
      continue;
    }
    const uint32_t c = cursor_[0];
    const uint32_t node = active_;
    const std::byte* lr = leaves_->record(Index(ref));
    ids.assign(LeafIds(lr), LeafIds(lr) + LeafCount(lr));
    const uint32_t nc = NodeNc(CNODE(node));
    for (uint32_t id : ids) {
      ++done;
      ++work_.rehome_reads;
      Project(node, store_->x(id), xp);
      Scores(node, xp, sc);
      uint32_t b = 0;
      for (uint32_t k = 1; k < nc; ++k)
        if (sc[k] < sc[b]) b = k;
      if (b == c) continue;
      const uint32_t leaf = LeafOf(id);
      std::byte* mr = leaves_->mutable_record(leaf);
      const uint32_t m = LeafCount(mr);
      uint32_t* lids = LeafIds(mr);
      uint32_t at = 0;
      while (at < m && lids[at] != id) ++at;
      if (at == m) return Status::Internal("migration: prototype not in its leaf");
      for (uint32_t j = at; j + 1 < m; ++j) lids[j] = lids[j + 1];
      lids[m - 1] = 0;
      Put<uint32_t>(mr + 8, m - 1);
      const uint64_t pc = store_->count(id);
      Put<uint64_t>(mr, LeafN(mr) > pc ? LeafN(mr) - pc : 0);
      SAIL_RETURN_IF_ERROR(InsertExisting(id, U32(CNODE(node) + L.child)[b], node, b));
    }
    ++cursor_.back();
  }
  return Status::Ok();
}

void IhdrRegressor::SetChild(uint32_t parent_node, uint32_t slot, uint32_t ref) {
  if (parent_node == kNoNode) {
    root_ = ref;
    SaveMeta();
  } else {
    U32(NODE(parent_node) + L.child)[slot] = ref;
  }
}

namespace {

// Deterministic k-means on m vectors (pointers) of dimension dim into at most k
// groups: farthest-first initialisation from vector 0, then Lloyd iterations.
// Returns the number of groups; assign[i] in [0, groups).
uint32_t KMeans(const std::vector<const float*>& v, uint32_t dim, uint32_t k,
                std::vector<uint32_t>& assign, std::vector<float>& centres) {
  const uint32_t m = static_cast<uint32_t>(v.size());
  std::vector<uint32_t> seeds{0};
  std::vector<float> mind(m, std::numeric_limits<float>::infinity());
  while (seeds.size() < k) {
    const float* s = v[seeds.back()];
    uint32_t far = 0;
    float fd = -1;
    for (uint32_t i = 0; i < m; ++i) {
      mind[i] = std::min(mind[i], SquaredDistance(v[i], s, dim));
      if (mind[i] > fd) fd = mind[i], far = i;
    }
    if (!(fd > 0)) break;
    seeds.push_back(far);
  }
  const uint32_t g = static_cast<uint32_t>(seeds.size());
  centres.assign(size_t{g} * dim, 0.0f);
  for (uint32_t c = 0; c < g; ++c) std::memcpy(centres.data() + size_t{c} * dim, v[seeds[c]], 4ull * dim);
  assign.assign(m, 0);
  std::vector<uint32_t> sizes(g);
  for (int it = 0; it < 8; ++it) {
    bool changed = false;
    for (uint32_t i = 0; i < m; ++i) {
      uint32_t bc = 0;
      float bd = std::numeric_limits<float>::infinity();
      for (uint32_t c = 0; c < g; ++c) {
        const float d = SquaredDistance(v[i], centres.data() + size_t{c} * dim, dim);
        if (d < bd) bd = d, bc = c;
      }
      if (it == 0 || assign[i] != bc) changed = true;
      assign[i] = bc;
    }
    if (!changed) break;
    std::fill(centres.begin(), centres.end(), 0.0f);
    std::fill(sizes.begin(), sizes.end(), 0);
    for (uint32_t i = 0; i < m; ++i) {
      VecMap(centres.data() + size_t{assign[i]} * dim, dim) += ConstVecMap(v[i], dim);
      ++sizes[assign[i]];
    }
    for (uint32_t c = 0; c < g; ++c) {
      if (sizes[c] > 0) VecMap(centres.data() + size_t{c} * dim, dim) /= static_cast<float>(sizes[c]);
    }
  }
  // Compact away empty groups, keeping first-appearance order.
  std::vector<uint32_t> remap(g, kNoNode);
  uint32_t ng = 0;
  for (uint32_t i = 0; i < m; ++i) {
    if (remap[assign[i]] == kNoNode) remap[assign[i]] = ng++;
    assign[i] = remap[assign[i]];
  }
  return ng;
}

}  // namespace

StatusOr<uint32_t> IhdrRegressor::Spawn(uint32_t leaf, uint32_t parent_node, uint32_t slot) {
  ++work_.spawns;
  const std::byte* lr = leaves_->record(leaf);
  const uint32_t m = LeafCount(lr);
  const uint64_t leaf_n = LeafN(lr);
  const uint32_t depth = LeafDepth(lr);
  const std::vector<uint32_t> ids(LeafIds(lr), LeafIds(lr) + m);
  std::vector<const float*> xs(m), ys(m);
  for (uint32_t i = 0; i < m; ++i) xs[i] = store_->x(ids[i]), ys[i] = store_->y(ids[i]);
  std::vector<uint32_t> assign;
  std::vector<float> centres;
  uint32_t g = L.Y > 0 ? KMeans(ys, L.Y, L.q, assign, centres) : 0;
  if (g < 2) g = KMeans(xs, L.X, L.q, assign, centres);
  if (g < 2) return Status::Internal("spawn: leaf holds no two distinct prototypes");

  SAIL_ASSIGN_OR_RETURN(uint64_t ni, internal_->Append());
  const uint32_t node = static_cast<uint32_t>(ni);
  // Fills the node's pairs from an assignment; returns the number of pairs.
  auto fill = [&](const std::vector<uint32_t>& as, uint32_t groups) {
    std::byte* r = NODE(node);
    std::memset(r, 0, L.stride);
    Put<uint32_t>(r + 8, groups);
    Put<uint32_t>(r + 16, depth);
    std::vector<double> wsum(groups, 0.0);
    for (uint32_t i = 0; i < m; ++i) wsum[as[i]] += static_cast<double>(store_->count(ids[i]));
    for (uint32_t i = 0; i < m; ++i) {
      const uint32_t c = as[i];
      const float w = static_cast<float>(static_cast<double>(store_->count(ids[i])) / wsum[c]);
      VecMap(L.Xm(r, c), L.X) += w * ConstVecMap(xs[i], L.X);
      if (L.Y > 0) VecMap(L.Ym(r, c), L.Y) += w * ConstVecMap(ys[i], L.Y);
      L.SetCount(r, c, L.Count(r, c) + store_->count(ids[i]));
    }
    L.SetN(r, std::max<uint64_t>(leaf_n, m));
    RefreshMdf(node);
    // Γ_i: count-weighted scatter of the members' projected means.
    r = NODE(node);
    const uint32_t dim = NodeDim(r);
    double xp[kMaxQ];
    for (uint32_t i = 0; i < m; ++i) {
      const uint32_t c = as[i];
      Project(node, xs[i], xp);
      const float* cp = Fl(r + L.cproj) + size_t{c} * L.d;
      float* gm = Fl(r + L.gamma) + size_t{c} * L.d * L.d;
      const double w = static_cast<double>(store_->count(ids[i])) / wsum[c];
      for (uint32_t a = 0; a < dim; ++a)
        for (uint32_t b = 0; b < dim; ++b)
          gm[a * L.d + b] += static_cast<float>(w * (xp[a] - cp[a]) * (xp[b] - cp[b]));
    }
    for (uint32_t c = 0; c < L.q; ++c) {
      std::memcpy(L.Gml(r, c), Fl(r + L.gamma) + size_t{c} * L.d * L.d, 4ull * L.d * L.d);
    }
    FitFactors(node);
  };
  fill(assign, g);
  // Refine: move each prototype to the child the node's own SDNLL picks, so a
  // retrieval of x̄ descends to where x̄ is stored.
  std::vector<uint32_t> next(m);
  double xp[kMaxQ];
  double sc[kMaxQ];
  for (int it = 0; it < kSpawnRefine; ++it) {
    for (uint32_t i = 0; i < m; ++i) {
      Project(node, xs[i], xp);
      Scores(node, xp, sc);
      uint32_t b = 0;
      for (uint32_t c = 1; c < g; ++c)
        if (sc[c] < sc[b]) b = c;
      next[i] = b;
    }
    if (next == assign) break;
    std::vector<uint32_t> remap(g, kNoNode);
    uint32_t ng = 0;
    for (uint32_t i = 0; i < m; ++i) {
      if (remap[next[i]] == kNoNode) remap[next[i]] = ng++;
    }
    if (ng < 2) break;  // keep the label partition
    for (uint32_t i = 0; i < m; ++i) next[i] = remap[next[i]];
    assign = next;
    g = ng;
    fill(assign, g);
  }
  // Place every prototype where the final routing sends it (children may stay
  // empty); keep the label partition only if routing would put all in one.
  {
    std::vector<uint32_t> seen(g, 0);
    uint32_t distinct = 0;
    for (uint32_t i = 0; i < m; ++i) {
      Project(node, xs[i], xp);
      Scores(node, xp, sc);
      uint32_t b = 0;
      for (uint32_t c = 1; c < g; ++c)
        if (sc[c] < sc[b]) b = c;
      next[i] = b;
      if (seen[b]++ == 0) ++distinct;
    }
    if (distinct >= 2) assign = next;
  }
  // Kept the label partition: some prototypes are not where this routing
  // sends them, so the δx pruning bound does not hold here until a refit.
  const bool misplaced = assign != next;
  // Children: child 0 reuses the spawning leaf's record, the others are new.
  std::vector<uint32_t> child(g);
  child[0] = leaf;
  for (uint32_t c = 1; c < g; ++c) {
    SAIL_ASSIGN_OR_RETURN(child[c], NewLeaf(depth + 1));
  }
  {
    std::byte* r0 = leaves_->mutable_record(leaf);
    std::memset(r0, 0, L.leaf_stride);
    Put<uint32_t>(r0 + 12, depth + 1);
  }
  for (uint32_t i = 0; i < m; ++i) {
    std::byte* cr = leaves_->mutable_record(child[assign[i]]);
    const uint32_t cnt = LeafCount(cr);
    LeafIds(cr)[cnt] = ids[i];
    Put<uint32_t>(cr + 8, cnt + 1);
    Put<uint64_t>(cr, LeafN(cr) + store_->count(ids[i]));
    SetLeafOf(ids[i], child[assign[i]]);
  }
  std::byte* r = NODE(node);
  for (uint32_t c = 0; c < g; ++c) U32(r + L.child)[c] = kLeafBit | child[c];
  if (misplaced) Put<uint32_t>(r + 20, NodeFlags(r) | kFlagNoPrune);
  SetChild(parent_node, slot, node);
  return node;
}

Status IhdrRegressor::PrepareLearn() {
  SAIL_RETURN_IF_ERROR(store_->arena().ReserveAhead(1));
  if (owners_) SAIL_RETURN_IF_ERROR(owners_->ReserveAhead(1));
  SAIL_RETURN_IF_ERROR(internal_->ReserveAhead(kLearnHeadroomNodes));
  return leaves_->ReserveAhead(kLearnHeadroomLeaves);
}

uint64_t IhdrRegressor::unreserved_growths() const noexcept {
  return store_->arena().append_growths() + internal_->append_growths() + leaves_->append_growths() +
         (owners_ ? owners_->append_growths() : 0);
}

StatusOr<LearnResult> IhdrRegressor::Learn(std::span<const float> x, std::span<const float> y) {
  // Storage first: a full disk fails the Learn here, before anything changes.
  SAIL_RETURN_IF_ERROR(PrepareLearn());
  SearchResult s;
  // The agent retrieves x and then learns x: the search (and the scratch it
  // leaves in entries_/xp_) is reused when nothing changed in between.
  CachedSearch(x.data(), s);
  cache_valid_ = false;  // every Learn changes the tree
  if (chain_on_) {
    // The temporal chain: the sample's match is the nearest of the search's
    // and the temporal candidates', measured before the tree changes. It
    // depends on the tree and x only, never on Retrieve or its settings, so a
    // Retrieve before this Learn changes no state. The search's part is the
    // nearest within δx if there is one (sound pruning finds every such
    // prototype), else the primary leaf's nearest: the beam's nearest beyond
    // δx depends on set_beam_pruning, which is not stored.
    const float dx2 = config_.params.delta_x * config_.params.delta_x;
    uint32_t m = kNoPrototype;
    float md = std::numeric_limits<float>::infinity();
    if (s.best != kNoPrototype && s.best_d2 <= dx2) {
      m = s.best, md = s.best_d2;
    } else if (s.primary_best != kNoPrototype) {
      m = s.primary_best, md = s.primary_d2;
    }
    uint32_t tc[kTemporalChain + 1];
    const uint32_t nt = TemporalCandidates(tc);
    for (uint32_t j = 0; j < nt; ++j) {
      if (tc[j] == m) continue;
      ++work_.chain_reads;
      const float dj = SquaredDistanceBounded(store_->x(tc[j]), x.data(), config_.shape.x_dim, md);
      if (dj < md || m == kNoPrototype) md = dj, m = tc[j];
    }
    std::memmove(chain_ + 1, chain_, sizeof chain_ - sizeof chain_[0]);
    chain_[0] = m;
  }
  const float dx = config_.params.delta_x;
  LearnResult out;
  ++samples_;
  ++work_.learns;
  SaveMeta();
  // The path (root first) to an entry, as entry indices.
  auto path_to = [&](int32_t e) {
    path_.clear();
    for (int32_t i = e; i >= 0; i = entries_[i].parent) path_.push_back(static_cast<uint32_t>(i));
    std::reverse(path_.begin(), path_.end());
  };
  rehomed_ = false;
  if (s.best != kNoPrototype && s.best_d2 <= dx * dx) {
    // Seen before (within δx): update the prototype and the clusters on its path.
    path_to(s.best_entry);
    for (size_t i = 0; i + 1 < path_.size(); ++i) {
      const Entry& e = entries_[path_[i]];
      SAIL_RETURN_IF_ERROR(UpdateInternal(Index(e.ref), x.data(), y.data(),
                                          xp_.data() + size_t{path_[i]} * kMaxQ, false).status());
    }
    store_->Update(s.best, x, y, config_.params.leaf_amnesic);
    sketch_->Resketch(s.best, store_->x(s.best));
    const uint32_t leaf = LeafOf(s.best);
    std::byte* lr = leaves_->mutable_record(leaf);
    Put<uint64_t>(lr, LeafN(lr) + 1);
    out.prototype = s.best;
    out.distance = std::sqrt(s.best_d2);
    const uint32_t m = LeafCount(lr);
    const double nspp = m == 0 ? 0 : 2.0 * (static_cast<double>(LeafN(lr)) - m) / (double(m) * m);
    if (!rehomed_ && m >= L.q && nspp > config_.params.spawn_nspp) {
      const Entry& le = entries_[s.best_entry];
      const uint32_t parent = le.parent < 0 ? kNoNode : Index(entries_[le.parent].ref);
      auto sp = Spawn(leaf, parent, le.slot);
      if (!sp.ok() && sp.status().code() != StatusCode::kInternal) return sp.status();
    }
    // x̄ moved by w_new·|x − x̄|. Beyond kDriftFraction·δx in all since its
    // placement was checked, check it again (the beam's bound relies on it).
    const AmnesicWeights w = AmnesicWeightsFor(store_->count(s.best), config_.params.leaf_amnesic);
    const float moved = store_->drift(s.best) + static_cast<float>(w.w_new) * out.distance;
    if (moved > static_cast<float>(kDriftFraction) * dx) {
      SAIL_RETURN_IF_ERROR(Replace(s.best));
      store_->set_drift(s.best, 0.0f);
    } else if (moved > 0) {
      store_->set_drift(s.best, moved);
    }
    SAIL_RETURN_IF_ERROR(MigrateStep(kMigrateBudget));
    SaveMeta();
    return out;
  }
  // New prototype: descend from the root as HDR trains: at each internal node
  // update the pair of the sample's virtual label (or add a pair with a fresh
  // leaf), then go to the child the node's updated SDNLL picks, so that the
  // retrieval of x right after this call follows the same path.
  out.created = true;
  ++work_.creates;
  out.distance = s.best == kNoPrototype ? 0.0f : std::sqrt(s.best_d2);
  uint32_t ref = root_;
  uint32_t parent = kNoNode, slot = 0;
  double xp[kMaxQ];
  double sc[kMaxQ];
  uint32_t leaf = 0;
  // Until some routing changes during this call, the descent is the search's
  // greedy (primary) path, whose projections the search already made.
  path_to(s.primary);
  PrefetchUpdates(y.data());
  size_t step = 0;
  bool same_route = true;
  for (;;) {
    if (IsLeaf(ref)) {
      leaf = Index(ref);
      if (LeafCount(leaves_->record(leaf)) < L.bl) break;
      SAIL_ASSIGN_OR_RETURN(uint32_t spawned, Spawn(leaf, parent, slot));
      ref = spawned;
      same_route = false;
    }
    const uint32_t node = Index(ref);
    if (same_route && step < path_.size() && entries_[path_[step]].ref == ref) {
      std::memcpy(xp, xp_.data() + size_t{path_[step]} * kMaxQ, sizeof xp);
    } else {
      same_route = false;
      Project(node, x.data(), xp);
    }
    ++step;
    const uint64_t fits = fits_;
    SAIL_RETURN_IF_ERROR(UpdateInternal(node, x.data(), y.data(), xp, true).status());
    // Route by the node's (possibly re-fitted) SDNLL, exactly as Retrieve will;
    // a new pair usually, but not always, wins for the sample that made it.
    if (fits_ != fits) {
      same_route = false;
      Project(node, x.data(), xp);
    }
    const uint32_t c = BestChild(node, xp, sc);
    parent = node;
    slot = c;
    ref = U32(CNODE(node) + L.child)[c];
  }
  // Version 4 keeps the leaf in owners.arena (the record's leaf word stays 0).
  SAIL_ASSIGN_OR_RETURN(out.prototype, store_->Create(x, y, owners_ ? 0u : leaf));
  // The new row is x, whose sketch the search made.
  sketch_->AppendQueryAsRow(*store_, out.prototype);
  SAIL_RETURN_IF_ERROR(EnsureOwner(out.prototype));
  SetLeafOf(out.prototype, leaf);
  std::byte* lr = leaves_->mutable_record(leaf);
  const uint32_t m = LeafCount(lr);
  LeafIds(lr)[m] = out.prototype;
  Put<uint32_t>(lr + 8, m + 1);
  Put<uint64_t>(lr, LeafN(lr) + 1);
  SAIL_RETURN_IF_ERROR(MigrateStep(kMigrateBudget));
  SaveMeta();
  return out;
}

// ---- State ----------------------------------------------------------------

void IhdrRegressor::HashState(Hasher& h) const {
  HashConfig(config_, h);
  h.UpdateU64(root_);
  h.UpdateU64(samples_);
  h.UpdateU64(active_);
  h.UpdateU64(shadow_);
  h.UpdateU64(cursor_.size());
  for (uint8_t c : cursor_) h.UpdateU64(c);
  h.UpdateU64(queue_.size());
  for (uint32_t q : queue_) h.UpdateU64(q);
  if (chain_on_)
    for (uint32_t m : chain_) h.UpdateU64(m);
  // The arenas hash their chunk checksums, kept current for the chunks
  // written since the last hash: the cost follows what changed, not the
  // memory size (docs/storage.md §9c "The state hash").
  internal_->HashContent(h);
  leaves_->HashContent(h);
  if (owners_) owners_->HashContent(h);
  store_->HashState(h);
}

TreeStats IhdrRegressor::Stats() const {
  TreeStats s;
  s.prototypes = store_->size();
  s.nodes = internal_->size() + leaves_->size() - (shadow_ != kNoNode ? 1 : 0);
  uint32_t max_depth = 0;
  for (uint64_t i = 0; i < leaves_->size(); ++i) max_depth = std::max(max_depth, LeafDepth(leaves_->record(i)));
  s.depth = max_depth + 1;
  s.nodes_per_depth.assign(s.depth, 0);
  s.prototypes_per_depth.assign(s.depth, 0);
  for (uint64_t i = 0; i < internal_->size(); ++i) {
    if (i == shadow_) continue;
    const uint32_t d = NodeDepth(internal_->record(i));
    if (d < s.depth) ++s.nodes_per_depth[d];
  }
  for (uint64_t i = 0; i < leaves_->size(); ++i) {
    const std::byte* r = leaves_->record(i);
    ++s.nodes_per_depth[LeafDepth(r)];
    s.prototypes_per_depth[LeafDepth(r)] += LeafCount(r);
  }
  s.memory_bytes = store_->arena().mapped_bytes() + internal_->mapped_bytes() + leaves_->mapped_bytes() +
                   (owners_ ? owners_->mapped_bytes() : 0);
  return s;
}

std::vector<IhdrRegressor::SpineLevel> IhdrRegressor::Spine() const {
  // Subtree sizes bottom-up: internal records are appended after their
  // parents (a spawn appends the new node), so a reverse sweep over the
  // internal arena sees every child node before its parent.
  std::vector<uint64_t> below(internal_->size(), 0);
  auto size_of = [&](uint32_t ref) -> uint64_t {
    return IsLeaf(ref) ? LeafCount(leaves_->record(Index(ref))) : below[Index(ref)];
  };
  for (uint64_t i = internal_->size(); i-- > 0;) {
    if (i == shadow_) continue;
    const std::byte* r = internal_->record(i);
    uint64_t t = 0;
    for (uint32_t c = 0; c < NodeNc(r); ++c) t += size_of(U32(r + L.child)[c]);
    below[i] = t;
  }
  std::vector<SpineLevel> out;
  uint32_t ref = root_;
  while (!IsLeaf(ref)) {
    const std::byte* r = CNODE(Index(ref));
    uint32_t best = U32(r + L.child)[0];
    for (uint32_t c = 1; c < NodeNc(r); ++c)
      if (size_of(U32(r + L.child)[c]) > size_of(best)) best = U32(r + L.child)[c];
    const uint64_t n = below[Index(ref)];
    out.push_back({n, n == 0 ? 0.0 : static_cast<double>(size_of(best)) / static_cast<double>(n)});
    ref = best;
  }
  return out;
}

Status IhdrRegressor::Flush() {
  SaveMeta();
  SAIL_RETURN_IF_ERROR(leaves_->Flush());
  if (owners_) SAIL_RETURN_IF_ERROR(owners_->Flush());
  SAIL_RETURN_IF_ERROR(internal_->Flush());
  return store_->arena().Flush();
}

Status IhdrRegressor::CheckInvariants() const {
  const uint64_t np = store_->size();
  std::vector<uint8_t> seen(np, 0);
  std::vector<uint8_t> leaf_seen(leaves_->size(), 0), node_seen(internal_->size(), 0);
  std::vector<uint32_t> stack{root_};
  while (!stack.empty()) {
    const uint32_t ref = stack.back();
    stack.pop_back();
    if (IsLeaf(ref)) {
      const uint32_t li = Index(ref);
      if (li >= leaves_->size() || leaf_seen[li]) return Status::Corruption("bad or repeated leaf reference");
      leaf_seen[li] = 1;
      const std::byte* r = leaves_->record(li);
      const uint32_t m = LeafCount(r);
      if (m > L.bl) return Status::Corruption("leaf over capacity");
      for (uint32_t j = 0; j < m; ++j) {
        const uint32_t id = LeafIds(r)[j];
        if (id >= np || seen[id]) return Status::Corruption("bad or repeated prototype id in a leaf");
        if (LeafOf(id) != li) return Status::Corruption("prototype leaf back-pointer mismatch");
        seen[id] = 1;
      }
    } else {
      if (ref >= internal_->size() || node_seen[ref]) return Status::Corruption("bad or repeated node reference");
      node_seen[ref] = 1;
      const std::byte* r = internal_->record(ref);
      const uint32_t nc = NodeNc(r);
      if (nc < 1 || nc > L.q || NodeDim(r) > L.d) return Status::Corruption("bad internal node header");
      for (uint32_t c = 0; c < nc; ++c) stack.push_back(U32(r + L.child)[c]);
    }
  }
  for (uint64_t i = 0; i < np; ++i) {
    if (!seen[i]) return Status::Corruption("prototype " + std::to_string(i) + " is in no leaf");
  }
  if (shadow_ != kNoNode && node_seen[shadow_]) return Status::Corruption("the shadow record is in the tree");
  if (active_ != kNoNode && (active_ >= internal_->size() || !node_seen[active_])) {
    return Status::Corruption("the migrating node is not in the tree");
  }
  for (uint32_t q : queue_) {
    if (q >= internal_->size() || !node_seen[q]) return Status::Corruption("a queued node is not in the tree");
  }
  return Status::Ok();
}

#undef L
#undef NODE
#undef CNODE

}  // namespace sail::engine::ihdr
