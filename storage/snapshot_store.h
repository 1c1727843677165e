// sail::storage::SnapshotStore: page-granular copy-on-write snapshots of a set
// of memory files (PagedFile), with an SQLite catalog, rollback, verification,
// retention and garbage collection. Design and formats: docs/storage.md.
//
// Layout under the store directory DIR:
//   DIR/catalog.db (+ -wal, -shm)   the Catalog (snapshot rows, head, segments)
//   DIR/segments/NNNNNNNNNN.seg     immutable segment files, one per snapshot:
//       [4 KiB header][changed pages, 4 KiB-aligned][changed index blocks][manifest]
// A snapshot = a manifest (per file: name, page size, size, list of index
// blocks) + index blocks (per page: checksum, segment, slot) that point at page
// copies in this or older segments. A snapshot writes only the pages that
// changed since its parent (the head), the index blocks containing them and a
// small manifest: O(changed pages), not O(memory size). All-zero pages are not
// stored. Unchanged index blocks are shared with the parent.
//
// Commit order of Create (the crash promise rests on it):
//   1. write the segment to segments/N.seg.tmp   2. fdatasync it
//   3. rename to segments/N.seg                  4. fsync segments/
//   5. catalog transaction (segment row, snapshot row, head), synchronous=FULL
// A crash before 5 leaves an orphan file that Open() deletes; after 5 the
// snapshot is durable and complete.
//
// Durable state of the whole system = head snapshot + journal after
// head.journal_seq. The live files are a cache of it: after a crash they are
// restored from the head (Restore with basis 0 compares every page), never
// trusted as they are.
//
// Thread-safety: every method may be called from any thread; calls are
// serialised by an internal mutex. PagedFiles are read only inside
// Create/Capture, on the caller's thread (the files' owner). Commit does its
// file I/O without holding the mutex, so the owner can keep ticking (and use
// read-only calls) while a captured snapshot is written on another thread.
// Failure: every method returns a Status;
// a failed Create/Rollback/Retain leaves every committed snapshot and the head
// intact, and a retry after the fault clears succeeds.
#ifndef SAIL_STORAGE_SNAPSHOT_STORE_H_
#define SAIL_STORAGE_SNAPSHOT_STORE_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "storage/catalog.h"
#include "storage/paged_file.h"
#include "util/env.h"
#include "util/status.h"

namespace sail::storage {

class SegmentWriter;    // snapshot_store.cc
class PendingSnapshot;  // below

inline constexpr uint32_t kSegmentVersion = 1;
inline constexpr uint32_t kManifestVersion = 1;
inline constexpr uint32_t kIndexBlockVersion = 1;

struct SnapshotStoreOptions {
  // Pages per index block (a block is 16 + 16 * this bytes). Smaller blocks
  // write less index per scattered dirty page; larger ones make manifests shorter.
  uint32_t pages_per_block = 64;
  // Segment writer buffer.
  size_t write_buffer_bytes = 1u << 20;
};

// What the caller states about the state being captured.
struct SnapshotMeta {
  std::string label;
  std::string kind = "manual";
  int64_t tick = 0;
  uint64_t state_hash = 0;
  uint64_t journal_seq = 0;  // last journal record contained in the state
  std::string keys;          // daemon::IdempotencyKeys::Encode()
  std::string app_meta;      // opaque (e.g. per-tree nodes/prototypes per depth for `snapshot show`)
};

struct CreateStats {
  uint64_t files = 0;
  uint64_t pages_total = 0;    // pages across all files
  uint64_t pages_examined = 0; // dirty-listed (or new) pages read and checksummed
  uint64_t pages_written = 0;  // page copies written to the segment
  uint64_t zero_pages = 0;     // examined pages that were all zero (not stored)
  uint64_t blocks_written = 0;
  uint64_t segment_bytes = 0;  // total bytes written (== the segment's size)
};

struct RestoreStats {
  uint64_t pages_compared = 0;
  uint64_t pages_written = 0;
  uint64_t files_removed = 0;
};

struct VerifyReport {
  uint64_t snapshots_checked = 0;
  uint64_t pages_checked = 0;   // distinct stored pages read and checksummed
  uint64_t bytes_checked = 0;
  std::vector<std::pair<uint64_t, bool>> intact;  // (snapshot id, intact?) ascending
  std::vector<std::string> problems;              // human-readable, first 100
};

struct GcStats {
  uint64_t snapshots_deleted = 0;
  uint64_t segments_deleted = 0;
  uint64_t bytes_freed = 0;
  uint64_t segments_live = 0;
  uint64_t bytes_live = 0;        // sum of retained segment sizes
  uint64_t live_page_bytes = 0;   // distinct stored pages retained snapshots reference
};

struct CompactStats {
  uint64_t segments_compacted = 0;  // victims (deleted by the GC that follows)
  uint64_t pages_copied = 0;
  uint64_t blocks_rewritten = 0;
  uint64_t manifests_rewritten = 0;
  uint64_t bytes_written = 0;       // size of the new segment (0 = nothing to do)
  uint64_t bytes_reclaimed = 0;     // victim bytes minus bytes written
};

// One file of a snapshot, as `snapshot show` lists it.
struct SnapshotFileInfo {
  std::string name;
  uint32_t page_size = 0;
  uint64_t size = 0;
  uint64_t pages = 0;
  uint64_t zero_pages = 0;
};

class SnapshotStore {
 public:
  // Opens or creates the store in dir (creating dir, dir/segments, the
  // catalog), deletes segment files the catalog does not know (crash
  // leftovers). Takes no lock: the daemon holds DIR/LOCK (Env::LockFile).
  static StatusOr<std::unique_ptr<SnapshotStore>> Open(Env* env, const std::string& dir,
                                                       SnapshotStoreOptions options = {});
  ~SnapshotStore();
  SnapshotStore(const SnapshotStore&) = delete;
  SnapshotStore& operator=(const SnapshotStore&) = delete;

  // Captures the current content of files (the whole set: a file of the head
  // snapshot not in `files` is not part of the new one) as a new snapshot
  // whose parent is the head; if set_head, it becomes the head with
  // head.journal_seq = meta.journal_seq. On success with set_head, calls
  // ClearDirty() on every file (without set_head the dirty sets stay relative
  // to the unchanged head). REQUIRES: distinct valid names; each file's dirty
  // set honours the PagedFile contract relative to the head.
  StatusOr<SnapshotRow> Create(std::span<PagedFile* const> files, const SnapshotMeta& meta, bool set_head = true,
                               CreateStats* stats = nullptr);

  // Two-phase Create, so that a snapshot does not stop the tick loop for the
  // fsyncs. Capture (owner thread, between ticks) copies the changed pages
  // into memory, builds the whole segment there (CPU only, no I/O besides
  // reading the head index), and (if set_head) clears the files' dirty sets:
  // from now on they are relative to the capture. Commit (any thread) writes, syncs,
  // renames and commits it exactly like Create. One capture may be pending at
  // a time (Create/Capture/Rollback fail with kFailedPrecondition meanwhile).
  // If Commit fails, or the PendingSnapshot is destroyed uncommitted, its
  // pages are carried into the next snapshot, so nothing is missed. Memory:
  // the segment's bytes (changed pages; the whole memory for a file absent
  // from the head, e.g. the first snapshot).
  StatusOr<std::unique_ptr<PendingSnapshot>> Capture(std::span<PagedFile* const> files, const SnapshotMeta& meta,
                                                     bool set_head = true, CreateStats* stats = nullptr);
  StatusOr<SnapshotRow> Commit(std::unique_ptr<PendingSnapshot> pending);
  // Makes the buffer the next Capture builds its segment in hold `bytes`,
  // with every page of it touched, so that a Capture of up to that size takes
  // no page faults on the owner's thread (tens of µs per 4 KiB page on some
  // VMs: ~0.6 s for the 64 MB of a first capture at 1 GB, docs/storage.md
  // §8c). Any thread: allocates and touches without the mutex, which it takes
  // only to swap the buffer in (a bigger buffer already there wins). Memory:
  // `bytes` more resident, as after a Capture of that size anyway.
  void PrepareCaptureBuffer(size_t bytes);

  StatusOr<std::vector<SnapshotRow>> List();  // ascending id, without blobs
  StatusOr<SnapshotRow> Get(uint64_t id);     // with blobs; kNotFound
  StatusOr<std::optional<Head>> GetHead();
  Status SetHead(const Head& head);
  StatusOr<std::vector<SnapshotFileInfo>> Files(uint64_t id);
  // The full content of one file of a snapshot (tests, tooling; checksummed).
  StatusOr<std::string> ReadFileContent(uint64_t id, const std::string& name);

  // Makes the regular files in live_dir exactly the files of snapshot id
  // (creating, resizing and rewriting pages; removing files not in it;
  // subdirectories are left alone).
  // basis: a snapshot the live files are known to equal (only pages that
  // differ between the two are written), or 0 = unknown: every live page is
  // read and compared with the snapshot's checksum (crash recovery). Every
  // page copied from a segment is checksummed first; kCorruption names the
  // snapshot, file and page. Does not change the head. The owner of the files
  // must reopen them afterwards.
  Status Restore(uint64_t id, const std::string& live_dir, uint64_t basis, RestoreStats* stats = nullptr);

  // Rollback: (1) snapshots the current files (kind "pre-rollback"; it becomes
  // the head), (2) restores snapshot id into live_dir from that basis, (3)
  // makes id the head with journal_seq = current.journal_seq. Returns the
  // pre-rollback snapshot: rolling back to it undoes the rollback. A crash at
  // any point leaves the head at the old state or at id, both consistent
  // after recovery. If (2) or (3) fails, the live files are restored back to
  // the pre-rollback snapshot (the head then) before the error is returned.
  // REQUIRES: files live in live_dir; the caller reopens them.
  StatusOr<SnapshotRow> Rollback(uint64_t id, std::span<PagedFile* const> files, const std::string& live_dir,
                                 const SnapshotMeta& current, RestoreStats* stats = nullptr);

  // Reads every manifest, index block and stored page of snapshot id (0 =
  // all snapshots; a page shared by several is read once) and checks its
  // checksum. OK iff everything is intact; otherwise kCorruption (or the I/O
  // error) and *report says which snapshots are intact.
  Status Verify(uint64_t id, VerifyReport* report);

  // Keeps the newest `keep` snapshots and the head, deletes the other rows,
  // then collects garbage. REQUIRES: keep >= 1.
  Status Retain(size_t keep, GcStats* stats = nullptr);
  // Deletes segments no retained snapshot references (catalog first, then the
  // files, then fsync of segments/). Refuses to delete anything if a retained
  // snapshot's index cannot be read.
  Status CollectGarbage(GcStats* stats = nullptr);
  // Bounds space amplification: segments whose bytes are less than
  // max_live_fraction referenced by retained snapshots (pages superseded in
  // every retained snapshot are dead weight) have their live pages copied
  // into one new segment; index blocks pointing at them and the manifests of
  // the affected snapshots are rewritten there, then the catalog redirects the
  // manifests in one transaction and CollectGarbage deletes the victims.
  // Same commit order as Create; a crash at any point leaves either the old or
  // the new references, both complete. Cost: O(live bytes of the victims).
  // REQUIRES: 0 < max_live_fraction <= 1.
  Status Compact(double max_live_fraction, CompactStats* stats = nullptr);

  // Tests: called by Verify in each window where it does not hold the
  // store's mutex, with the pages checked so far. Set before use.
  void SetVerifyHookForTest(std::function<void(uint64_t pages_checked)> fn) { verify_hook_ = std::move(fn); }

  const std::string& dir() const { return dir_; }
  Catalog* catalog() { return catalog_.get(); }

  // --- internal types (public for the .cc's helpers and tests) ---
  struct PageEntry {
    uint64_t checksum = 0;
    uint32_t segment = 0;  // 0 = all-zero page (nothing stored)
    uint32_t slot = 0;     // offset = 4096 + slot * 4096 in the segment
    bool operator==(const PageEntry&) const = default;
  };
  struct BlockRef {
    uint32_t segment = 0;
    uint32_t entries = 0;
    uint64_t offset = 0;
    uint32_t length = 0;
    uint64_t checksum = 0;
  };
  struct FileIndex {
    std::string name;
    uint32_t page_size = 0;
    uint64_t size = 0;
    uint32_t pages_per_block = 0;
    std::vector<BlockRef> blocks;
    std::vector<PageEntry> pages;
  };
  struct Index {
    std::vector<FileIndex> files;  // sorted by name
    const FileIndex* Find(const std::string& name) const;
  };
  // A segment being built by Create/Capture.
  struct Built {
    uint32_t segment = 0;
    std::string tmp_path, final_path;
    SnapshotRow row;
    Index index;
    bool set_head = true;
    std::map<std::string, std::vector<uint64_t>> examined;  // pages read per file (carry-over)
    CreateStats stats;
  };

 private:
  SnapshotStore(Env* env, std::string dir, SnapshotStoreOptions options)
      : env_(env), dir_(std::move(dir)), options_(options) {}
  std::string SegmentPath(uint32_t id) const;
  StatusOr<const RandomAccessFile*> Segment(uint32_t id);
  StatusOr<std::shared_ptr<const Index>> LoadIndex(const SnapshotRow& row);
  StatusOr<std::shared_ptr<const Index>> LoadIndex(uint64_t id);
  Status ReadStoredPage(const PageEntry& e, uint32_t page_size, char* out);
  uint64_t ZeroChecksum(uint32_t page_size);
  Status Build(std::span<PagedFile* const> files, const SnapshotMeta& meta, bool set_head, SegmentWriter& w,
               Built* out);
  void StartBuilt(Built* b);
  Status Publish(Built* b);
  void Discard(const Built& b);
  void DiscardSegment(uint32_t id, const std::string& tmp_path, const std::string& final_path);
  void Abandon(PendingSnapshot* p);
  friend class PendingSnapshot;

  Env* env_;
  std::string dir_;
  SnapshotStoreOptions options_;
  std::unique_ptr<Catalog> catalog_;
  uint32_t next_segment_ = 1;
  std::map<uint32_t, std::unique_ptr<RandomAccessFile>> segments_;       // open readers
  std::map<uint64_t, std::shared_ptr<const Index>> index_cache_;         // small, by snapshot id
  std::map<uint32_t, uint64_t> zero_checksums_;                          // by page size
  // Locks mu_, counting the caller in waiting_ while it waits (a running
  // Verify lets waiters in at its next window).
  std::unique_lock<std::recursive_mutex> Lock() {
    ++waiting_;
    std::unique_lock<std::recursive_mutex> l(mu_);
    --waiting_;
    return l;
  }
  static constexpr uint64_t kVerifyStride = 256;  // pages read between Verify's lock windows
  std::recursive_mutex mu_;  // guards everything above and below
  std::atomic<int> waiting_{0};
  int verifiers_ = 0;                  // Verify calls running (they hold segment files open across windows)
  std::set<uint32_t> deferred_unlinks_;  // segments deleted from the catalog while a verify ran
  std::function<void(uint64_t)> verify_hook_;
  bool pending_ = false;     // a Capture awaits its Commit
  std::map<std::string, std::vector<uint64_t>> carry_;  // pages of failed captures, by file
  std::string spare_;        // the last capture's buffer, reused (already faulted in)
};

// A captured snapshot awaiting SnapshotStore::Commit. Destroying it
// uncommitted abandons it (its pages go into the next snapshot).
// REQUIRES: the store outlives it.
class PendingSnapshot {
 public:
  ~PendingSnapshot();
  PendingSnapshot(const PendingSnapshot&) = delete;
  PendingSnapshot& operator=(const PendingSnapshot&) = delete;
  uint64_t bytes() const { return bytes_.size(); }  // memory held
  const CreateStats& stats() const { return built_.stats; }

 private:
  friend class SnapshotStore;
  explicit PendingSnapshot(SnapshotStore* store) : store_(store) {}
  SnapshotStore* store_;
  bool done_ = false;
  SnapshotStore::Built built_;
  std::string bytes_;
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_SNAPSHOT_STORE_H_
