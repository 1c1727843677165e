// sail::storage::Catalog: the SQLite catalog of snapshots (DIR/catalog.db).
// The catalog commit is the linearisation point of a snapshot: a snapshot
// exists iff its row is committed, and the head pointer (which snapshot the
// live state derives from, and from which journal position to replay) changes
// only in a catalog transaction.
//
// SQLite settings: journal_mode=WAL, synchronous=FULL (every commit is
// durable when it returns, also across power loss), foreign_keys=ON,
// busy_timeout 5 s. Schema versioned with PRAGMA user_version (kCatalogSchema);
// a newer schema is refused with kUnsupported. A transaction left open by a
// crashed process is rolled back by SQLite on the next open (WAL frames of an
// uncommitted transaction are ignored).
//
// SQLite does its own file I/O (not through sail::Env); its crash safety is
// SQLite's (tested by kill -9 in tests/storage/catalog_test.cc).
// Thread-safety: one thread at a time (the connection is not shared).
#ifndef SAIL_STORAGE_CATALOG_H_
#define SAIL_STORAGE_CATALOG_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "util/status.h"

struct sqlite3;
struct sqlite3_stmt;

namespace sail::storage {

inline constexpr int kCatalogSchema = 1;

struct SnapshotRow {
  uint64_t id = 0;                 // assigned by the catalog, never reused
  std::string label;               // user label ("" allowed)
  std::string kind;                // "manual", "epoch", "timer", "pre-rollback", "recovery"...
  std::optional<uint64_t> parent;  // the head snapshot when this one was taken
  int64_t tick = 0;                // agent tick of the captured state
  int64_t created_ms = 0;          // Unix ms
  uint64_t bytes = 0;              // logical size of the captured files
  uint64_t written_bytes = 0;      // bytes this snapshot added to the store (its segment)
  uint64_t state_hash = 0;         // the agent's state_hash of the captured state
  uint64_t journal_seq = 0;        // last journal record contained in the state
  uint32_t segment = 0;            // segment holding the manifest
  uint64_t manifest_offset = 0;
  uint64_t manifest_length = 0;
  uint64_t manifest_checksum = 0;  // Checksum64 of the manifest bytes
  uint32_t page_count = 0;         // pages across all files (informational)
  std::string keys;                // daemon::IdempotencyKeys::Encode() at capture
  std::string app_meta;            // opaque to storage (the daemon's own metadata)
};

// The live state = snapshot `snapshot_id` + journal records with seq > journal_seq.
struct Head {
  uint64_t snapshot_id = 0;
  uint64_t journal_seq = 0;
  bool operator==(const Head&) const = default;
};

struct SegmentRow {
  uint32_t id = 0;
  uint64_t bytes = 0;
  int64_t created_ms = 0;
};

class Catalog {
 public:
  // Opens or creates the catalog at path. kUnsupported for a newer schema,
  // kCorruption if SQLite reports the file is not a database / malformed.
  static StatusOr<std::unique_ptr<Catalog>> Open(const std::string& path);
  ~Catalog();
  Catalog(const Catalog&) = delete;
  Catalog& operator=(const Catalog&) = delete;

  // One durable transaction: inserts segment (if segment_bytes is set, a new
  // segment row) and the snapshot (row.id is ignored; the new id is returned),
  // and, if set_head, makes it the head with journal_seq = row.journal_seq.
  StatusOr<uint64_t> CommitSnapshot(const SnapshotRow& row, std::optional<uint64_t> segment_bytes, bool set_head);
  // All snapshots by ascending id (with_blobs = false leaves keys/app_meta empty).
  StatusOr<std::vector<SnapshotRow>> ListSnapshots(bool with_blobs = false);
  StatusOr<SnapshotRow> GetSnapshot(uint64_t id);  // kNotFound
  StatusOr<std::optional<Head>> GetHead();
  // REQUIRES: the snapshot exists (kNotFound otherwise).
  Status SetHead(const Head& head);
  // Deletes snapshot rows in one transaction. Refuses (kFailedPrecondition) to
  // delete the head.
  Status DeleteSnapshots(std::span<const uint64_t> ids);
  StatusOr<std::vector<SegmentRow>> ListSegments();
  Status DeleteSegments(std::span<const uint32_t> ids);
  // The largest segment id ever recorded (0 = none).
  StatusOr<uint32_t> MaxSegmentId();
  // Redirects snapshot manifests (used by segment compaction); one transaction
  // with the optional new segment row.
  Status UpdateManifests(std::span<const SnapshotRow> rows, std::optional<SegmentRow> new_segment);

  // Test hook: called inside CommitSnapshot's transaction after the inserts,
  // just before COMMIT (a test child process kills itself there).
  void TEST_SetBeforeCommitHook(std::function<void()> hook) { before_commit_ = std::move(hook); }

 private:
  explicit Catalog(sqlite3* db) : db_(db) {}
  Status Exec(const char* sql);
  Status Prepare();
  Status Error(const char* what) const;
  Status Begin();
  Status Commit();
  void Rollback();

  enum Stmt {
    kInsertSnapshot, kInsertSegment, kSetHead, kGetHead, kGetSnapshot, kListSnapshots,
    kDeleteSnapshot, kListSegments, kDeleteSegment, kMaxSegment, kUpdateManifest, kStmtCount
  };
  sqlite3* db_;
  sqlite3_stmt* stmts_[kStmtCount] = {};
  std::function<void()> before_commit_;
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_CATALOG_H_
