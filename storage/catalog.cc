#include "storage/catalog.h"

#include <sqlite3.h>

#include <cstring>
#include <utility>

namespace sail::storage {

namespace {

constexpr const char* kSchemaSql = R"sql(
CREATE TABLE IF NOT EXISTS segments(
  id INTEGER PRIMARY KEY,
  bytes INTEGER NOT NULL,
  created_ms INTEGER NOT NULL);
CREATE TABLE IF NOT EXISTS snapshots(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  label TEXT NOT NULL,
  kind TEXT NOT NULL,
  parent INTEGER,
  tick INTEGER NOT NULL,
  created_ms INTEGER NOT NULL,
  bytes INTEGER NOT NULL,
  written_bytes INTEGER NOT NULL,
  state_hash INTEGER NOT NULL,
  journal_seq INTEGER NOT NULL,
  segment INTEGER NOT NULL REFERENCES segments(id),
  manifest_offset INTEGER NOT NULL,
  manifest_length INTEGER NOT NULL,
  manifest_checksum INTEGER NOT NULL,
  page_count INTEGER NOT NULL,
  keys BLOB NOT NULL,
  app_meta BLOB NOT NULL);
CREATE TABLE IF NOT EXISTS head(
  one INTEGER PRIMARY KEY CHECK (one = 1),
  snapshot_id INTEGER NOT NULL REFERENCES snapshots(id),
  journal_seq INTEGER NOT NULL);
)sql";

constexpr const char* kCols =
    "id,label,kind,parent,tick,created_ms,bytes,written_bytes,state_hash,journal_seq,segment,"
    "manifest_offset,manifest_length,manifest_checksum,page_count";

// SQLite integers are signed 64-bit; unsigned values are stored bit-cast.
int64_t S(uint64_t v) { return static_cast<int64_t>(v); }
uint64_t U(int64_t v) { return static_cast<uint64_t>(v); }

class Reset {
 public:
  explicit Reset(sqlite3_stmt* s) : s_(s) {}
  ~Reset() {
    sqlite3_reset(s_);
    sqlite3_clear_bindings(s_);
  }

 private:
  sqlite3_stmt* s_;
};

// sqlite3_column_text is null for a NULL value (a damaged row) or when out
// of memory; constructing a std::string from null is undefined.
std::string Text(sqlite3_stmt* st, int col) {
  const unsigned char* p = sqlite3_column_text(st, col);
  return p == nullptr ? std::string() : std::string(reinterpret_cast<const char*>(p),
                                                    static_cast<size_t>(sqlite3_column_bytes(st, col)));
}

SnapshotRow ReadRow(sqlite3_stmt* st, bool with_blobs) {
  SnapshotRow r;
  r.id = U(sqlite3_column_int64(st, 0));
  r.label = Text(st, 1);
  r.kind = Text(st, 2);
  if (sqlite3_column_type(st, 3) != SQLITE_NULL) r.parent = U(sqlite3_column_int64(st, 3));
  r.tick = sqlite3_column_int64(st, 4);
  r.created_ms = sqlite3_column_int64(st, 5);
  r.bytes = U(sqlite3_column_int64(st, 6));
  r.written_bytes = U(sqlite3_column_int64(st, 7));
  r.state_hash = U(sqlite3_column_int64(st, 8));
  r.journal_seq = U(sqlite3_column_int64(st, 9));
  r.segment = static_cast<uint32_t>(sqlite3_column_int64(st, 10));
  r.manifest_offset = U(sqlite3_column_int64(st, 11));
  r.manifest_length = U(sqlite3_column_int64(st, 12));
  r.manifest_checksum = U(sqlite3_column_int64(st, 13));
  r.page_count = static_cast<uint32_t>(sqlite3_column_int64(st, 14));
  if (with_blobs) {
    auto blob = [&](int col) {
      const void* p = sqlite3_column_blob(st, col);
      int n = sqlite3_column_bytes(st, col);
      return p == nullptr ? std::string() : std::string(static_cast<const char*>(p), static_cast<size_t>(n));
    };
    r.keys = blob(15);
    r.app_meta = blob(16);
  }
  return r;
}

}  // namespace

Status Catalog::Error(const char* what) const {
  const int code = sqlite3_errcode(db_);
  std::string m = std::string("catalog: ") + what + ": " + sqlite3_errmsg(db_);
  switch (code & 0xff) {
    case SQLITE_FULL: return Status::NoSpace(std::move(m));
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB: return Status::Corruption(std::move(m));
    case SQLITE_BUSY:
    case SQLITE_LOCKED: return Status::FailedPrecondition(std::move(m));
    case SQLITE_CONSTRAINT: return Status::FailedPrecondition(std::move(m));
    default: return Status::IOError(std::move(m));
  }
}

StatusOr<std::unique_ptr<Catalog>> Catalog::Open(const std::string& path) {
  sqlite3* db = nullptr;
  int rc = sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                           nullptr);
  if (rc != SQLITE_OK) {
    std::string m = "catalog: open " + path + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    sqlite3_close(db);
    return Status::IOError(std::move(m));
  }
  std::unique_ptr<Catalog> c(new Catalog(db));
  sqlite3_busy_timeout(db, 5000);
  sqlite3_extended_result_codes(db, 1);
  SAIL_RETURN_IF_ERROR(c->Exec("PRAGMA journal_mode=WAL"));
  SAIL_RETURN_IF_ERROR(c->Exec("PRAGMA synchronous=FULL"));
  SAIL_RETURN_IF_ERROR(c->Exec("PRAGMA foreign_keys=ON"));
  // Check the schema version before touching tables.
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr) != SQLITE_OK) {
    return c->Error("read schema version");
  }
  int version = 0;
  if (sqlite3_step(st) == SQLITE_ROW) version = sqlite3_column_int(st, 0);
  sqlite3_finalize(st);
  if (version > kCatalogSchema) {
    return Status::Unsupported("catalog " + path + ": schema version " + std::to_string(version) +
                               " is newer than this build's " + std::to_string(kCatalogSchema));
  }
  if (version < kCatalogSchema) {
    SAIL_RETURN_IF_ERROR(c->Begin());
    Status s = c->Exec(kSchemaSql);
    if (s.ok()) s = c->Exec(("PRAGMA user_version=" + std::to_string(kCatalogSchema)).c_str());
    if (s.ok()) s = c->Commit();
    if (!s.ok()) {
      c->Rollback();
      return s;
    }
  }
  SAIL_RETURN_IF_ERROR(c->Prepare());
  return c;
}

Catalog::~Catalog() {
  for (sqlite3_stmt* s : stmts_) sqlite3_finalize(s);
  sqlite3_close(db_);
}

Status Catalog::Exec(const char* sql) {
  char* err = nullptr;
  if (sqlite3_exec(db_, sql, nullptr, nullptr, &err) != SQLITE_OK) {
    sqlite3_free(err);
    return Error(sql);
  }
  return Status::Ok();
}

Status Catalog::Begin() { return Exec("BEGIN IMMEDIATE"); }
Status Catalog::Commit() { return Exec("COMMIT"); }
void Catalog::Rollback() {
  if (!sqlite3_get_autocommit(db_)) (void)Exec("ROLLBACK");
}

Status Catalog::Prepare() {
  const std::string cols = kCols;
  const std::string sql[kStmtCount] = {
      "INSERT INTO snapshots(label,kind,parent,tick,created_ms,bytes,written_bytes,state_hash,journal_seq,segment,"
      "manifest_offset,manifest_length,manifest_checksum,page_count,keys,app_meta) "
      "VALUES(?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
      "INSERT INTO segments(id,bytes,created_ms) VALUES(?,?,?)",
      "INSERT OR REPLACE INTO head(one,snapshot_id,journal_seq) VALUES(1,?,?)",
      "SELECT snapshot_id,journal_seq FROM head WHERE one=1",
      "SELECT " + cols + ",keys,app_meta FROM snapshots WHERE id=?",
      "SELECT " + cols + ",keys,app_meta FROM snapshots ORDER BY id",
      "DELETE FROM snapshots WHERE id=?",
      "SELECT id,bytes,created_ms FROM segments ORDER BY id",
      "DELETE FROM segments WHERE id=?",
      "SELECT COALESCE(MAX(id),0) FROM segments",
      "UPDATE snapshots SET segment=?,manifest_offset=?,manifest_length=?,manifest_checksum=? WHERE id=?",
  };
  for (int i = 0; i < kStmtCount; ++i) {
    if (sqlite3_prepare_v3(db_, sql[i].c_str(), -1, SQLITE_PREPARE_PERSISTENT, &stmts_[i], nullptr) != SQLITE_OK) {
      return Error("prepare");
    }
  }
  return Status::Ok();
}

StatusOr<uint64_t> Catalog::CommitSnapshot(const SnapshotRow& row, std::optional<uint64_t> segment_bytes,
                                           bool set_head) {
  SAIL_RETURN_IF_ERROR(Begin());
  auto fail = [this](const char* what) {
    Status s = Error(what);
    Rollback();
    return s;
  };
  if (segment_bytes.has_value()) {
    sqlite3_stmt* st = stmts_[kInsertSegment];
    Reset r(st);
    sqlite3_bind_int64(st, 1, row.segment);
    sqlite3_bind_int64(st, 2, S(*segment_bytes));
    sqlite3_bind_int64(st, 3, row.created_ms);
    if (sqlite3_step(st) != SQLITE_DONE) return fail("insert segment");
  }
  uint64_t id = 0;
  {
    sqlite3_stmt* st = stmts_[kInsertSnapshot];
    Reset r(st);
    sqlite3_bind_text(st, 1, row.label.data(), static_cast<int>(row.label.size()), SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 2, row.kind.data(), static_cast<int>(row.kind.size()), SQLITE_TRANSIENT);
    if (row.parent) {
      sqlite3_bind_int64(st, 3, S(*row.parent));
    } else {
      sqlite3_bind_null(st, 3);
    }
    sqlite3_bind_int64(st, 4, row.tick);
    sqlite3_bind_int64(st, 5, row.created_ms);
    sqlite3_bind_int64(st, 6, S(row.bytes));
    sqlite3_bind_int64(st, 7, S(row.written_bytes));
    sqlite3_bind_int64(st, 8, S(row.state_hash));
    sqlite3_bind_int64(st, 9, S(row.journal_seq));
    sqlite3_bind_int64(st, 10, row.segment);
    sqlite3_bind_int64(st, 11, S(row.manifest_offset));
    sqlite3_bind_int64(st, 12, S(row.manifest_length));
    sqlite3_bind_int64(st, 13, S(row.manifest_checksum));
    sqlite3_bind_int64(st, 14, row.page_count);
    sqlite3_bind_blob(st, 15, row.keys.data(), static_cast<int>(row.keys.size()), SQLITE_TRANSIENT);
    sqlite3_bind_blob(st, 16, row.app_meta.data(), static_cast<int>(row.app_meta.size()), SQLITE_TRANSIENT);
    if (sqlite3_step(st) != SQLITE_DONE) return fail("insert snapshot");
    id = U(sqlite3_last_insert_rowid(db_));
  }
  if (set_head) {
    sqlite3_stmt* st = stmts_[kSetHead];
    Reset r(st);
    sqlite3_bind_int64(st, 1, S(id));
    sqlite3_bind_int64(st, 2, S(row.journal_seq));
    if (sqlite3_step(st) != SQLITE_DONE) return fail("set head");
  }
  if (before_commit_) before_commit_();
  Status s = Commit();
  if (!s.ok()) {
    Rollback();
    return s;
  }
  return id;
}

StatusOr<std::vector<SnapshotRow>> Catalog::ListSnapshots(bool with_blobs) {
  sqlite3_stmt* st = stmts_[kListSnapshots];
  Reset r(st);
  std::vector<SnapshotRow> out;
  int rc;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) out.push_back(ReadRow(st, with_blobs));
  if (rc != SQLITE_DONE) return Error("list snapshots");
  return out;
}

StatusOr<SnapshotRow> Catalog::GetSnapshot(uint64_t id) {
  sqlite3_stmt* st = stmts_[kGetSnapshot];
  Reset r(st);
  sqlite3_bind_int64(st, 1, S(id));
  int rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) return ReadRow(st, true);
  if (rc == SQLITE_DONE) return Status::NotFound("snapshot " + std::to_string(id) + " does not exist");
  return Error("get snapshot");
}

StatusOr<std::optional<Head>> Catalog::GetHead() {
  sqlite3_stmt* st = stmts_[kGetHead];
  Reset r(st);
  int rc = sqlite3_step(st);
  if (rc == SQLITE_ROW) {
    return std::optional<Head>(Head{U(sqlite3_column_int64(st, 0)), U(sqlite3_column_int64(st, 1))});
  }
  if (rc == SQLITE_DONE) return std::optional<Head>();
  return Error("get head");
}

Status Catalog::SetHead(const Head& head) {
  {
    auto snap = GetSnapshot(head.snapshot_id);
    if (!snap.ok()) return snap.status();
  }
  sqlite3_stmt* st = stmts_[kSetHead];
  Reset r(st);
  sqlite3_bind_int64(st, 1, S(head.snapshot_id));
  sqlite3_bind_int64(st, 2, S(head.journal_seq));
  if (sqlite3_step(st) != SQLITE_DONE) return Error("set head");
  return Status::Ok();
}

Status Catalog::DeleteSnapshots(std::span<const uint64_t> ids) {
  SAIL_ASSIGN_OR_RETURN(std::optional<Head> head, GetHead());
  for (uint64_t id : ids) {
    if (head && head->snapshot_id == id) {
      return Status::FailedPrecondition("snapshot " + std::to_string(id) + " is the head and cannot be deleted");
    }
  }
  SAIL_RETURN_IF_ERROR(Begin());
  for (uint64_t id : ids) {
    sqlite3_stmt* st = stmts_[kDeleteSnapshot];
    Reset r(st);
    sqlite3_bind_int64(st, 1, S(id));
    if (sqlite3_step(st) != SQLITE_DONE) {
      Status s = Error("delete snapshot");
      Rollback();
      return s;
    }
  }
  Status s = Commit();
  if (!s.ok()) Rollback();
  return s;
}

StatusOr<std::vector<SegmentRow>> Catalog::ListSegments() {
  sqlite3_stmt* st = stmts_[kListSegments];
  Reset r(st);
  std::vector<SegmentRow> out;
  int rc;
  while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
    out.push_back(SegmentRow{static_cast<uint32_t>(sqlite3_column_int64(st, 0)), U(sqlite3_column_int64(st, 1)),
                             sqlite3_column_int64(st, 2)});
  }
  if (rc != SQLITE_DONE) return Error("list segments");
  return out;
}

Status Catalog::DeleteSegments(std::span<const uint32_t> ids) {
  SAIL_RETURN_IF_ERROR(Begin());
  for (uint32_t id : ids) {
    sqlite3_stmt* st = stmts_[kDeleteSegment];
    Reset r(st);
    sqlite3_bind_int64(st, 1, id);
    if (sqlite3_step(st) != SQLITE_DONE) {
      Status s = Error("delete segment");
      Rollback();
      return s;
    }
  }
  Status s = Commit();
  if (!s.ok()) Rollback();
  return s;
}

StatusOr<uint32_t> Catalog::MaxSegmentId() {
  sqlite3_stmt* st = stmts_[kMaxSegment];
  Reset r(st);
  if (sqlite3_step(st) != SQLITE_ROW) return Error("max segment");
  return static_cast<uint32_t>(sqlite3_column_int64(st, 0));
}

Status Catalog::UpdateManifests(std::span<const SnapshotRow> rows, std::optional<SegmentRow> new_segment) {
  SAIL_RETURN_IF_ERROR(Begin());
  auto fail = [this](const char* what) {
    Status s = Error(what);
    Rollback();
    return s;
  };
  if (new_segment) {
    sqlite3_stmt* st = stmts_[kInsertSegment];
    Reset r(st);
    sqlite3_bind_int64(st, 1, new_segment->id);
    sqlite3_bind_int64(st, 2, S(new_segment->bytes));
    sqlite3_bind_int64(st, 3, new_segment->created_ms);
    if (sqlite3_step(st) != SQLITE_DONE) return fail("insert segment");
  }
  for (const SnapshotRow& row : rows) {
    sqlite3_stmt* st = stmts_[kUpdateManifest];
    Reset r(st);
    sqlite3_bind_int64(st, 1, row.segment);
    sqlite3_bind_int64(st, 2, S(row.manifest_offset));
    sqlite3_bind_int64(st, 3, S(row.manifest_length));
    sqlite3_bind_int64(st, 4, S(row.manifest_checksum));
    sqlite3_bind_int64(st, 5, S(row.id));
    if (sqlite3_step(st) != SQLITE_DONE) return fail("update manifest");
  }
  Status s = Commit();
  if (!s.ok()) Rollback();
  return s;
}

}  // namespace sail::storage
