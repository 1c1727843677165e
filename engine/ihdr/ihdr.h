// IhdrRegressor: the incremental hierarchical discriminant regressor (Weng &
// Hwang, TNN 2007) as reconstructed in ../shared/design/algorithm.md §1 and
// documented in docs/ihdr.md.
//
// Tree. Internal nodes hold up to q x-cluster/y-cluster pairs. A sample's
// virtual label is its nearest y-cluster (Euclidean in output space, on y
// directly); the paired x-cluster is amnesic-updated with x. The centres of the
// x-clusters span the node's MDF subspace (Gram–Schmidt, ≤ q−1 dims); inputs are
// projected onto it and the orthogonal directions are disregarded. A child is
// chosen by the size-dependent negative log-likelihood (SDNLL) with metric
//   W_i = w_e ρ² I + w_m S_w + w_g Γ_i   (Euclidean → Mahalanobis → Gaussian as
// the node's sample count n grows; b_e = min((n−1)(q−1), n_s),
// b_m = min(max(2(n−q)/q, 0), n_s), b_g = max(2(n−q)/q², 0)).
// Leaves hold up to leaf_capacity microclusters (prototype ids).
//
// Retrieval: k-best (beam) descent by SDNLL; the greedy (best-child) path is
// always kept and ends in the "primary" leaf. The answer is the Euclidean-
// nearest prototype over all beam leaves if it lies within delta_x (the input
// was seen), else the nearest prototype in the primary leaf (the discriminant
// answer; the nearest over the beam if that leaf is empty), replaced by the
// nearest of the primary region (the subtree one level above the primary
// leaf, ≤ 384 prototypes read by default) when that is clearly nearer (squared
// distance < 0.9 × the answer's; set_primary_region), and then by the nearest
// of up to 2 further leaves (by default) taken by priority backtracking on the
// SDNLL gaps along the primary path, by the same rule (set_backtrack).
// Learning: the same search; within delta_x → amnesic update of that
// prototype's x̄ and ȳ (leaf_amnesic) and of the x/y-clusters on its path
// (node_amnesic); else a new prototype in the primary leaf (or in the new leaf
// of a new cluster pair, when y is farther than delta_y from every y-cluster of
// a node on the path that has < q pairs). A full leaf that must take a new
// prototype spawns first; a leaf also spawns when NSPP = 2(n − n_mc)/n_mc²
// exceeds spawn_nspp. Spawning: virtual labels by k-means on the microclusters'
// ȳ (x̄ if y is degenerate) into ≤ q groups, then the groups are refined by the
// new node's own SDNLL so that each prototype sits where retrieval looks for it.
// Prototype ids never change; spawning only moves ids between leaves.
//
// Routing refits (v3, docs/ihdr.md step 5): a node refits at n = 2^k (≤
// refit_cap) or when it adds a pair; its subtree is then re-homed at once if
// small (≤ 192 prototypes), else migrated incrementally (whole leaves, until
// ≥ 160 prototypes per Learn call, so up to 160 + leaf_capacity − 1; one
// migration at a time, the rest queued) while the search also
// follows the node's previous routing (the shadow record). The migration
// state is persisted, so the work of any one call is bounded and reopening
// mid-migration continues exactly. The δx pruning of the beam is sound under
// x̄ drift (re-checked beyond δx/2) and, with sw_live = 1, factor drift.
//
// Storage: prototypes.arena (PrototypeStore), internal.arena, leaves.arena
// (fixed-stride records, docs/ihdr.md), and in format version 4 owners.arena
// (each prototype's leaf). Version 4's internal-node record keeps what a Learn
// updates for one cluster slot in one page. No heap allocation per call once the
// scratch buffers have grown to the tree's depth.
// Thread-safety: none (see engine/regressor.h). Deterministic: same samples in
// the same order give bit-identical files and HashState.
#ifndef SAIL_ENGINE_IHDR_IHDR_H_
#define SAIL_ENGINE_IHDR_IHDR_H_

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "engine/ihdr/arena.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/prototype_store.h"
#include "engine/ihdr/row_sketch.h"
#include "engine/regressor.h"

namespace sail::engine::ihdr {

class IhdrRegressor final : public Regressor {
 public:
  // Creates the tree files (empty root leaf) in dir, or anonymous when dir is
  // empty, in format_version's node layout (4, or 3 for compatibility tests;
  // anything else is kInvalidArgument). REQUIRES: ValidateConfig(config).ok(),
  // config.kind == "ihdr".
  static StatusOr<std::unique_ptr<IhdrRegressor>> Create(FileSystem* fs, const std::string& dir,
                                                         const ModelConfig& config,
                                                         std::unique_ptr<PrototypeStore> store,
                                                         uint32_t format_version = kModelFormatVersion);
  // Opens and verifies the tree files of dir (kCorruption on any mismatch).
  // Versions 2 and 3 keep their node layout (version 3's); version 1 is
  // kUnsupported.
  static StatusOr<std::unique_ptr<IhdrRegressor>> Open(FileSystem* fs, const std::string& dir,
                                                       const ModelConfig& config,
                                                       std::unique_ptr<PrototypeStore> store);
  ~IhdrRegressor() override;

  const RegressorShape& shape() const noexcept override { return config_.shape; }
  std::string_view kind() const noexcept override { return "ihdr"; }
  Retrieval Retrieve(std::span<const float> x) override;
  StatusOr<LearnResult> Learn(std::span<const float> x, std::span<const float> y) override;
  // Room in every arena for one Learn: a prototype, its owner entry,
  // kLearnHeadroomNodes node records and kLearnHeadroomLeaves leaf records
  // (ihdr.cc; about 4x the most one Learn was measured to append).
  Status PrepareLearn() override;
  // Appends that had to grow an arena during a Learn, i.e. Learns that
  // restructured more than the headroom; such a Learn can still fail midway
  // on a full disk. 0 on every stream measured (docs/ihdr.md "Storage
  // failures"). Not state.
  uint64_t unreserved_growths() const noexcept;
  std::span<std::byte> Payload(uint32_t prototype) override { return store_->payload(prototype); }
  std::span<const float> XMean(uint32_t prototype) const override {
    return {store_->x(prototype), config_.shape.x_dim};
  }
  std::span<const float> YMean(uint32_t prototype) const override {
    return {store_->y(prototype), config_.shape.y_dim};
  }
  uint64_t prototype_count() const noexcept override { return store_->size(); }
  void HashState(Hasher& h) const override;
  TreeStats Stats() const override;
  Status Flush() override;

  const IhdrParams& params() const noexcept { return config_.params; }
  // Re-homing counters since open (synchronous re-homings, migrations
  // started) and the current migration queue length; for benchmarks.
  uint64_t sync_rehomes() const noexcept { return sync_rehomes_; }
  uint64_t migrations() const noexcept { return migrations_; }
  size_t migration_queue() const noexcept { return queue_.size() + (active_ != 0xffffffffu ? 1 : 0); }
  // Work done since open, counted for benchmarks (bench/agent/stress_probe):
  // not state, not hashed, not persisted.
  struct WorkCounters {
    uint64_t searches = 0;        // Search calls (a cached search is not one)
    uint64_t depth_sum = 0;       // sum over searches of the primary leaf's depth (root leaf = 1)
    uint64_t nodes_scored = 0;    // internal nodes projected and scored by searches
    uint64_t leaves_scanned = 0;  // leaves whose prototypes a search read
    uint64_t leaf_reads = 0;      // prototypes read there (distances begun)
    uint64_t region_walks = 0;    // Retrieves that walked the primary region
    uint64_t region_nodes = 0;    // records visited there (internal + leaves)
    uint64_t region_reads = 0;    // prototypes read there
    uint64_t backtracks = 0;      // Retrieves that backtracked
    uint64_t bt_nodes = 0;        // internal nodes projected and scored there
    uint64_t bt_leaves = 0;       // non-empty leaves scanned there
    uint64_t bt_reads = 0;        // prototypes read there
    uint64_t sketch_skips = 0;    // of the reads counted above, rows the row sketch skipped unread
    uint64_t temporal_reads = 0;  // temporal candidates Retrieve considered (the sketch may skip them)
    uint64_t chain_reads = 0;     // temporal candidates Learn measured for its match
    uint64_t learns = 0, creates = 0, spawns = 0;
    uint64_t rehome_reads = 0;    // prototypes projected by Rehome, MigrateStep and Replace
    uint64_t subtree_walks = 0;   // records visited by SubtreeAtMost
  };
  const WorkCounters& work() const noexcept { return work_; }
  // The spine: from the root, each level's step into the child whose subtree
  // holds the most prototypes, down to a leaf. For each internal node on it:
  // its subtree's prototypes and the share of them in that largest child (1.0:
  // the node routes every prototype below it to one child, a pass-through
  // level). O(tree size); for benchmarks.
  struct SpineLevel {
    uint64_t prototypes = 0;
    double largest_share = 0;
  };
  std::vector<SpineLevel> Spine() const;
  // The δx-feasible beam pruning (docs/ihdr.md, Retrieval). On by default; off
  // expands every child into the beam (k-best by score only). margin_scale
  // scales the pruning margin: 1 is the sound bound; < 1 is unsound (the
  // soundness test uses 0 to show that it detects misses). Not persisted: a
  // seam for tests and benchmarks.
  void set_beam_pruning(bool on, double margin_scale = 1.0) noexcept {
    prune_ = on;
    margin_scale_ = margin_scale;
    cache_valid_ = false;
  }
  // The primary region of Retrieve's discriminant answer (docs/ihdr.md,
  // Retrieval, "Answer"): the leaves of the subtree `levels` levels above the
  // primary leaf, scanned in depth-first order until `budget` prototypes have
  // been read; a prototype there is the answer only when its squared distance
  // is below (1 − margin) × that of the discriminant answer (the primary
  // leaf's nearest, or the beam's nearest when the primary leaf is empty).
  // levels = 0 or budget = 0: no region (with set_backtrack(0) as well, the
  // primary leaf alone: version 3's answer). The margin is clamped to [0, 1]
  // (NaN reads as 1): a negative one would let a farther prototype answer.
  // Not persisted (it changes no state, only what Retrieve answers); the
  // defaults are kRegionLevels, kRegionBudget and kRegionMargin (ihdr.cc). A
  // seam for experiments, and the agent sets its own (engine/agent/core.cc).
  void set_primary_region(uint32_t levels, uint32_t budget, double margin) noexcept {
    region_levels_ = levels;
    region_budget_ = budget;
    region_margin_ = std::isnan(margin) ? 1.0 : std::clamp(margin, 0.0, 1.0);
  }
  uint32_t region_levels() const noexcept { return region_levels_; }
  uint32_t region_budget() const noexcept { return region_budget_; }
  double region_margin() const noexcept { return region_margin_; }
  // Priority backtracking of Retrieve's discriminant answer (docs/ihdr.md,
  // Retrieval step 7 and "What changed in session 13"): after the primary region, up to `leaves` further
  // leaves are scanned, taken from a priority queue of the children not chosen
  // along the primary path, keyed by the sum of their SDNLL gaps to the chosen
  // child (FLANN-style). `leaves` counts the non-empty leaves scanned (the
  // pops, empty leaves and internal nodes included, are capped at
  // kMaxBacktrackPopsPerLeaf × leaves). The same margin rule as the region
  // decides whether a prototype found there replaces the answer: below (1 −
  // margin) × the discriminant answer's squared distance, or below the
  // region's answer when the region replaced it. 0: off. The default is
  // kBacktrackLeaves (ihdr.cc, 2). Not persisted (it changes no state, only
  // what Retrieve answers); the agent sets its own (trees.backtrack).
  void set_backtrack(uint32_t leaves) noexcept { backtrack_leaves_ = leaves; }
  // The row sketch (engine/ihdr/row_sketch.h, docs/ihdr.md "Row sketches"):
  // an in-memory lower-bound index that lets the leaf scans skip rows that
  // cannot be nearer than their bound. It changes no answer and no state
  // (bit for bit; RowSketchTest), only how many rows are read. On by default
  // (off for x_dim < RowSketch::kMinDim); off rebuilds nothing. Not persisted:
  // a seam for tests and benchmarks. Switching it on sketches every row.
  void set_row_sketch(bool on);
  // Whether the sketch prunes now, and the variance share its basis captures
  // (RowSketch::captured; 0 before it has a basis). For benchmarks.
  bool row_sketch_ready() const noexcept { return sketch_->ready(); }
  double row_sketch_captured() const noexcept { return sketch_->captured(); }
  // Heap bytes the sketch holds (not in Stats().memory_bytes, which counts the
  // arenas only and is recorded in snapshots).
  uint64_t row_sketch_bytes() const noexcept { return sketch_->bytes(); }
  uint32_t backtrack() const noexcept { return backtrack_leaves_; }
  // The temporal chain (docs/ihdr.md "Session 19"). Every Learn records the
  // sample's match: the nearest of the search's part (the nearest within δx,
  // else the primary leaf's nearest) and the temporal candidates, which are the newest prototype and, for each of the last
  // kTemporalChain matches, the prototype created k + 1 prototypes after the
  // match of k samples ago (what followed it when it was learned). That chain
  // is state: hashed, and persisted in the tree metadata of format version 5.
  // A tree of version 3 or 4 keeps no chain (its temporal candidate is the
  // newest prototype alone), so it reopens and hashes as before. With
  // set_temporal(true) (the default) Retrieve also reads the temporal
  // candidates and, under the margin rule of the region, answers with one
  // that is nearer: a stream that repeats what it has seen before is answered
  // from the continuation of its earlier pass. It uses the order of the
  // stream, which a nearest-neighbour search does not. Not persisted (it
  // changes no state, only what Retrieve answers); the agent sets its own.
  void set_temporal(bool on) noexcept { temporal_ = on; }
  bool temporal() const noexcept { return temporal_; }
  // Part of format version 5: the tree metadata holds exactly this many
  // entries, so another length needs another tree metadata version.
  static constexpr uint32_t kTemporalChain = 8;
  // Checks structural invariants (every prototype in exactly one leaf, leaf
  // back-pointers, child refs in range). For tests; O(size).
  Status CheckInvariants() const;

 private:
  struct Layout;
  struct Entry {
    uint32_t ref;     // node reference (kLeafBit set: leaf index)
    int32_t parent;   // index of the parent entry, −1 for the root
    uint32_t slot;    // cluster slot in the parent
    double score;     // SDNLL at the parent
  };
  struct SearchResult {
    int32_t primary = -1;         // entry of the primary leaf
    uint32_t best = kNoPrototype; // nearest over the beam leaves
    float best_d2 = 0;
    int32_t best_entry = -1;
    uint32_t primary_best = kNoPrototype;  // nearest within the primary leaf
    float primary_d2 = 0;
  };

  IhdrRegressor(const ModelConfig& config, std::unique_ptr<PrototypeStore> store,
                std::unique_ptr<Arena> internal, std::unique_ptr<Arena> leaves, std::unique_ptr<Arena> owners);
  // The leaf that holds prototype id: owners.arena in version 4 (a re-homed
  // prototype then costs 4 bytes of a dense page, not a page of its record),
  // the prototype record's leaf word in version 3.
  uint32_t LeafOf(uint32_t id) const noexcept;
  // REQUIRES: id < prototype_count(), and the owners record of id exists
  // (EnsureOwner after creating id).
  void SetLeafOf(uint32_t id, uint32_t leaf) noexcept;
  Status EnsureOwner(uint32_t id);
  void InitScratch();
  void Search(const float* x, SearchResult& out);
  // Search, or the last search's result when x equals its input and the tree
  // has not changed since (every Learn clears the cache).
  void CachedSearch(const float* x, SearchResult& out);
  // Retrieve's priority backtracking (set_backtrack), after the region:
  // appends the rows of the leaves it picks to scan_ids_, which Retrieve then
  // scans after the region's (the pick depends on SDNLL gaps only, not on
  // distances). REQUIRES: s is the last Search's result (entries_ and xp_ are
  // its), s.primary >= 0.
  void Backtrack(const float* x, const SearchResult& s);
  // Scans the rows of prototypes ids[0..m) for one strictly nearer than
  // bound (squared); each one found becomes the answer (id, d2) and the new
  // bound. Shared by the region, backtracking and the temporal candidates.
  // Rows that the row sketch proves farther than the bound are skipped unread
  // (the same answer). REQUIRES: the sketch's query is x's (CachedSearch).
  void ScanForNearer(const uint32_t* ids, uint32_t m, const float* x, float& bound, uint32_t& id, float& d2);
  // Lower bounds of rows ids[0..m) into sketch_lb_ (prefetching their
  // sketches first); false when the sketch has no query (nothing is skipped).
  bool SketchBounds(const uint32_t* ids, uint32_t m);
  // Prefetches what Search reads of a node or leaf record (ref as in Entry).
  void PrefetchRef(uint32_t ref) const;
  // Prefetches what Learn's descent along path_ will update (a hint only).
  void PrefetchUpdates(const float* y) const;
  // Fits the routing factors (L_i⁻¹ and ln|W_i|/2) of node's snapshot.
  // changed ≥ 0: refit after one more sample in that cluster (the factor-drift
  // bounds accumulate); −1: a new snapshot (they restart at 0).
  void FitFactors(uint32_t node, int changed = -1);
  // SDNLL of every cluster of internal node `node` for the projection xp.
  void Scores(uint32_t node, const double* xp, double* scores) const;
  // The slot of the cluster with the smallest SDNLL (the learning route);
  // scores is scratch of q doubles.
  uint32_t BestChild(uint32_t node, const double* xp, double* scores) const;
  void Project(uint32_t node, const float* x, double* xp) const;
  void RefreshMdf(uint32_t node);
  // Updates the pair of x's virtual label; returns the new pair's slot when a
  // pair was created (allow_new), else −1.
  StatusOr<int> UpdateInternal(uint32_t node, const float* x, const float* y, const double* xp, bool allow_new);
  StatusOr<uint32_t> NewLeaf(uint32_t depth);
  StatusOr<int> AddPair(uint32_t node, const float* x, const float* y);
  // Turns leaf into an internal node; returns its internal index. parent_node
  // is kNoNode for the root.
  StatusOr<uint32_t> Spawn(uint32_t leaf, uint32_t parent_node, uint32_t slot);
  void SetChild(uint32_t parent_node, uint32_t slot, uint32_t ref);
  // Re-homing: after node's routing changed (a new pair, or its sample count
  // reached a power of two), every prototype below it that the node now routes
  // to another child is moved there. Amortised O(1) projections per sample and
  // level (docs/ihdr.md "Recall"). Synchronous: only for small subtrees (or
  // when the migration queue is full); large ones migrate incrementally.
  Status Rehome(uint32_t node);
  // A routing refit of node is due (n reached a power of two): refits and
  // re-homes at once when its subtree is small, else starts or queues an
  // incremental migration (docs/ihdr.md "Incremental re-homing").
  Status Refit(uint32_t node);
  // True when node may add a cluster pair now (its refit can be done at once
  // or started as the migration).
  bool CanAddPair(uint32_t node);
  // Checks that routing (greedy, from the root) still sends prototype id to
  // its leaf, and moves it there when not: a fresh placement at every level.
  Status Replace(uint32_t id);
  // True when the subtree below node holds at most `limit` prototypes.
  bool SubtreeAtMost(uint32_t node, uint64_t limit) const;
  bool Queued(uint32_t node) const;
  // Copies node's routing into the shadow record (allocating it once).
  Status TakeShadow(uint32_t node);
  // Makes node the active migration (its shadow taken, its routing refitted).
  void BeginMigration(uint32_t node);
  // Re-homes up to about `budget` prototypes of the active migration, leaf by
  // leaf in depth-first order; finishing it starts the next queued one.
  Status MigrateStep(uint32_t budget);
  Status StartNextMigration();
  // Inserts existing prototype id below ref (greedy SDNLL descent, spawning a
  // full leaf on the way).
  Status InsertExisting(uint32_t id, uint32_t ref, uint32_t parent_node, uint32_t slot);
  void SaveMeta();

  ModelConfig config_;
  std::unique_ptr<PrototypeStore> store_;
  std::unique_ptr<Arena> internal_;
  std::unique_ptr<Arena> leaves_;
  std::unique_ptr<Arena> owners_;  // version 4 only (null for version 3)
  std::unique_ptr<Layout> layout_;
  uint32_t root_ = 0;
  uint64_t samples_ = 0;

  // Scratch (grown, never shrunk; no allocation per call in steady state).
  std::vector<Entry> entries_;
  std::vector<double> xp_;  // kMaxQ doubles per entry
  std::vector<uint32_t> frontier_, next_, leaf_entries_;
  std::vector<std::pair<double, uint32_t>> cand_;
  std::vector<double> scores_;
  std::vector<double> old_linv_;  // FitFactors: the previous factors
  std::vector<uint32_t> path_;
  bool rehomed_ = false;  // set when a Rehome moved anything during this call
  std::vector<float> cache_x_;  // the last searched input (x_dim floats)
  SearchResult cache_;
  bool cache_valid_ = false;
  bool prune_ = true;
  double margin_scale_ = 1.0;
  uint32_t region_levels_, region_budget_;
  double region_margin_;
  std::vector<uint32_t> region_stack_;  // Retrieve's region walk (node refs)
  uint32_t backtrack_leaves_;
  std::vector<std::pair<double, uint32_t>> bt_heap_;  // (priority, node ref), min-heap
  std::unique_ptr<RowSketch> sketch_;  // derived from the rows; not state
  std::vector<float> sketch_lb_;       // SketchBounds' output (scratch)
  std::vector<uint32_t> scan_ids_;     // Retrieve: the region's, then backtracking's rows, in scan order
  // The temporal candidates for the current chain (≤ kTemporalChain + 1,
  // distinct, existing ids): the newest prototype, then chain_[k] + k + 1.
  uint32_t TemporalCandidates(uint32_t* out) const;
  // The matches of the last kTemporalChain samples learned, newest first
  // (kNoPrototype: none). State (hashed; tree metadata version 4).
  uint32_t chain_[kTemporalChain] = {kNoPrototype, kNoPrototype, kNoPrototype, kNoPrototype,
                                     kNoPrototype, kNoPrototype, kNoPrototype, kNoPrototype};
  bool temporal_ = true;
  bool chain_on_ = false;  // format version ≥ 5
  // Incremental re-homing (persisted in the tree metadata, docs/ihdr.md).
  uint32_t active_ = 0xffffffffu;   // node whose re-homing is in progress, or none
  uint32_t shadow_ = 0xffffffffu;   // internal record holding active_'s previous routing
  std::vector<uint8_t> cursor_;     // child slots from active_ to the next leaf to re-home
  std::vector<uint32_t> queue_;     // nodes whose refit is due, FIFO
  std::vector<std::byte> meta_buf_;
  uint64_t sync_rehomes_ = 0, migrations_ = 0;  // counters for the benchmark; not state
  uint64_t fits_ = 0;  // routing snapshots fitted so far (RefreshMdf calls); not state
  // mutable: SubtreeAtMost (const) counts too. Not state.
  mutable WorkCounters work_;
};

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_IHDR_H_
