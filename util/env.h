// sail::Env: the one file layer that everything persistent goes through
// (storage/journal, storage/snapshot_store, the IHDR arenas' files), in the style
// of leveldb's Env. No exceptions: every operation returns a Status or StatusOr.
// OS errors are mapped in one place (Status::FromErrno): ENOSPC/EDQUOT ->
// kNoSpace, ENOENT -> kNotFound, anything else -> kIOError, each with
// "<operation> <path>: <strerror>".
//
// Three implementations:
//  - Env::Default(): a PosixEnv (open/pread/pwrite/fdatasync/fsync/rename/flock/mmap).
//  - EnvWrapper: forwards every call to a target Env; subclass it to intercept.
//  - FaultInjectionEnv (below): an EnvWrapper with switches for ENOSPC/EIO on
//    write/sync/rename..., "fail the Nth write", torn writes, and a simulated
//    power loss that drops every byte not protected by a sync
//    (leveldb fault_injection_test, SQLite test6.c).
//
// Thread-safety: Env objects are thread-safe (PosixEnv is stateless;
// FaultInjectionEnv guards its state with a mutex). File objects are NOT
// thread-safe: one thread uses a file object at a time.
//
// Durability vocabulary used by the whole storage layer:
//  - WritableFile::Sync() = fdatasync(2): the file's bytes (and size) are durable.
//  - Env::SyncDir(dir)   = fsync(2) of the directory: names created, renamed
//    or removed in it are durable. A new or renamed file is durable only after
//    both its data sync and its directory sync.
#ifndef SAIL_UTIL_ENV_H_
#define SAIL_UTIL_ENV_H_

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "util/status.h"

namespace sail {

// A file read from start to end.
class SequentialFile {
 public:
  virtual ~SequentialFile() = default;
  // Reads up to n bytes into scratch[0..n). On success *got is the number of
  // bytes read (0 = end of file). A short read is not an error.
  virtual Status Read(size_t n, char* scratch, size_t* got) = 0;
  // Skips n bytes (may move past the end; later reads then return 0 bytes).
  virtual Status Skip(uint64_t n) = 0;
};

// A file read at arbitrary offsets (pread). Safe for concurrent reads.
class RandomAccessFile {
 public:
  virtual ~RandomAccessFile() = default;
  // Reads up to n bytes at offset into scratch; *got < n only at end of file.
  virtual Status Read(uint64_t offset, size_t n, char* scratch, size_t* got) const = 0;
  // Reads exactly n bytes or fails with kCorruption ("short read") / kIOError.
  Status ReadExact(uint64_t offset, size_t n, char* scratch) const;
};

// A file opened for writing. Append() writes at the current end (the offset
// the object tracks, starting at the file's size when opened); Write() is a
// pwrite at any offset and does not move the append position unless it
// extends past it. Writes go straight to the kernel (no user-space buffer), so
// Flush() is a no-op kept for the leveldb-shaped API; only Sync() makes data
// durable.
class WritableFile {
 public:
  virtual ~WritableFile() = default;
  virtual Status Append(std::string_view data) = 0;
  virtual Status Write(uint64_t offset, std::string_view data) = 0;
  virtual Status Flush() = 0;
  // fdatasync: data and size are durable when this returns OK. After a failed
  // Sync the state of unsynced data is unknown (Linux may have dropped the
  // dirty pages): callers must treat it as lost.
  virtual Status Sync() = 0;
  // ftruncate to size; the append position becomes size.
  virtual Status Truncate(uint64_t size) = 0;
  // Current append position (== file size if only this object writes it).
  virtual uint64_t Size() const = 0;
  // Closes the descriptor; further calls fail. The destructor closes too.
  virtual Status Close() = 0;
  virtual const std::string& path() const = 0;
};

// A MAP_SHARED mapping of [offset, offset+size) of a file. Stores into a
// writable mapping reach the file through the page cache; only Sync()
// (msync MS_SYNC) makes them durable, and the OS may write them back at any
// earlier moment. I/O errors on mapped memory arrive as SIGBUS, which is why
// the storage layer never trusts mapped files after a crash (docs/storage.md).
// The destructor unmaps.
class MappedRegion {
 public:
  virtual ~MappedRegion() = default;
  virtual char* data() const = 0;
  virtual uint64_t size() const = 0;
  virtual bool writable() const = 0;
  // msync(MS_SYNC) of [offset, offset+length) of the region (page-aligned
  // outward). REQUIRES: offset + length <= size().
  virtual Status Sync(uint64_t offset, uint64_t length) = 0;
};

// An exclusive advisory lock (flock LOCK_EX|LOCK_NB) on a file, released when
// the object is destroyed. Used to refuse two daemons on one --memory DIR.
class FileLock {
 public:
  virtual ~FileLock() = default;
  virtual const std::string& path() const = 0;
};

class Env {
 public:
  virtual ~Env() = default;

  // The process-wide PosixEnv. Never deleted.
  static Env* Default();

  virtual StatusOr<std::unique_ptr<SequentialFile>> NewSequentialFile(const std::string& path) = 0;
  virtual StatusOr<std::unique_ptr<RandomAccessFile>> NewRandomAccessFile(const std::string& path) = 0;
  // Creates or truncates path; append position 0.
  virtual StatusOr<std::unique_ptr<WritableFile>> NewWritableFile(const std::string& path) = 0;
  // Opens path for writing without truncating, creating it if absent; the
  // append position is the current size.
  virtual StatusOr<std::unique_ptr<WritableFile>> NewAppendableFile(const std::string& path) = 0;

  virtual bool FileExists(const std::string& path) = 0;
  // Names (not paths) of the entries of dir, without "." and "..", sorted.
  virtual StatusOr<std::vector<std::string>> GetChildren(const std::string& dir) = 0;
  virtual Status RemoveFile(const std::string& path) = 0;
  // mkdir; OK if it already exists as a directory.
  virtual Status CreateDirIfMissing(const std::string& dir) = 0;
  virtual Status RemoveDir(const std::string& dir) = 0;
  virtual StatusOr<uint64_t> GetFileSize(const std::string& path) = 0;
  // rename(2): atomic replacement of dst. Durable only after SyncDir of both
  // parents (same parent in all our uses).
  virtual Status RenameFile(const std::string& src, const std::string& dst) = 0;
  // truncate(2) a file by path (grows with zeros or shrinks).
  virtual Status TruncateFile(const std::string& path, uint64_t size) = 0;
  // fsync of a directory.
  virtual Status SyncDir(const std::string& dir) = 0;

  // Creates path if needed and takes an exclusive flock on it. Fails with
  // kFailedPrecondition if another open file description holds it (another
  // process, or another LockFile in this process).
  virtual StatusOr<std::unique_ptr<FileLock>> LockFile(const std::string& path) = 0;

  // Maps [offset, offset+length) of an existing file; writable = PROT_WRITE.
  // REQUIRES: offset is a multiple of the system page size; length > 0; the
  // file is at least offset+length bytes (else kOutOfRange: touching pages past
  // the end would SIGBUS).
  virtual StatusOr<std::unique_ptr<MappedRegion>> MapFile(const std::string& path, uint64_t offset,
                                                          uint64_t length, bool writable) = 0;

  // Milliseconds since the Unix epoch (catalog `created`).
  virtual int64_t NowUnixMillis() = 0;

  // Helpers built on the virtual API (so wrappers see every underlying call).
  // Reads a whole file.
  Status ReadFileToString(const std::string& path, std::string* out);
  // Atomically replaces path with data: write path.tmp, Sync, rename, SyncDir.
  Status WriteFileAtomically(const std::string& path, std::string_view data);
};

// Forwards every call to target(). REQUIRES: target outlives the wrapper.
class EnvWrapper : public Env {
 public:
  explicit EnvWrapper(Env* target) : target_(target) {}
  Env* target() const { return target_; }

  StatusOr<std::unique_ptr<SequentialFile>> NewSequentialFile(const std::string& p) override {
    return target_->NewSequentialFile(p);
  }
  StatusOr<std::unique_ptr<RandomAccessFile>> NewRandomAccessFile(const std::string& p) override {
    return target_->NewRandomAccessFile(p);
  }
  StatusOr<std::unique_ptr<WritableFile>> NewWritableFile(const std::string& p) override {
    return target_->NewWritableFile(p);
  }
  StatusOr<std::unique_ptr<WritableFile>> NewAppendableFile(const std::string& p) override {
    return target_->NewAppendableFile(p);
  }
  bool FileExists(const std::string& p) override { return target_->FileExists(p); }
  StatusOr<std::vector<std::string>> GetChildren(const std::string& d) override { return target_->GetChildren(d); }
  Status RemoveFile(const std::string& p) override { return target_->RemoveFile(p); }
  Status CreateDirIfMissing(const std::string& d) override { return target_->CreateDirIfMissing(d); }
  Status RemoveDir(const std::string& d) override { return target_->RemoveDir(d); }
  StatusOr<uint64_t> GetFileSize(const std::string& p) override { return target_->GetFileSize(p); }
  Status RenameFile(const std::string& s, const std::string& d) override { return target_->RenameFile(s, d); }
  Status TruncateFile(const std::string& p, uint64_t n) override { return target_->TruncateFile(p, n); }
  Status SyncDir(const std::string& d) override { return target_->SyncDir(d); }
  StatusOr<std::unique_ptr<FileLock>> LockFile(const std::string& p) override { return target_->LockFile(p); }
  StatusOr<std::unique_ptr<MappedRegion>> MapFile(const std::string& p, uint64_t off, uint64_t len,
                                                  bool writable) override {
    return target_->MapFile(p, off, len, writable);
  }
  int64_t NowUnixMillis() override { return target_->NowUnixMillis(); }

 private:
  Env* target_;
};

// The operations a FaultInjectionEnv can fail. The numbers are only used in
// test names and messages.
enum class FaultOp : int {
  kWrite = 0,     // WritableFile::Append / Write
  kSync = 1,      // WritableFile::Sync
  kSyncDir = 2,   // Env::SyncDir
  kRename = 3,    // Env::RenameFile
  kCreate = 4,    // NewWritableFile / NewAppendableFile
  kTruncate = 5,  // WritableFile::Truncate / Env::TruncateFile
  kRemove = 6,    // Env::RemoveFile
  kMapSync = 7,   // MappedRegion::Sync
  kRead = 8,      // SequentialFile / RandomAccessFile reads
};
inline constexpr int kFaultOpCount = 9;
std::string_view FaultOpName(FaultOp op) noexcept;

// An EnvWrapper for tests of any layer: injects errors and simulates crashes.
//
// Errors: SetError(op, errno) makes every op of that kind fail with errno
// (ENOSPC -> kNoSpace, EIO -> kIOError...) until cleared; FailNth(op, n, errno)
// makes only the n-th op of that kind counted from now fail; TearNthWrite(n,
// keep) makes the n-th write write only its first `keep` bytes and then fail
// with EIO (a torn write: the prefix reaches the file). A failed write or
// sync changes nothing else: the caller sees the Status.
//
// Crash simulation: the env remembers, for every file written through it,
// the bytes not yet protected by a Sync (with their previous contents), and
// every file creation, removal-free rename not yet protected by a SyncDir of
// its directory. DropUnsyncedData() then undoes all of it on the real files:
// restores overwritten bytes, truncates to the synced size, deletes files
// created since their directory's last sync and undoes unsynced renames. This
// models a power loss in which the kernel wrote back nothing unsynced (the
// strictest case). A process crash (kill -9) loses nothing written; just
// reopen without calling it. REQUIRES: all file objects that wrote through
// the env are destroyed (or no longer used) before DropUnsyncedData().
// Writes through writable MappedRegions are not tracked (the storage layer
// never relies on them being durable).
class FaultInjectionEnv : public EnvWrapper {
 public:
  explicit FaultInjectionEnv(Env* target);
  ~FaultInjectionEnv() override;

  void SetError(FaultOp op, int err);                 // err 0 clears
  void FailNth(FaultOp op, uint64_t n, int err);      // n >= 1, counted from this call
  void TearNthWrite(uint64_t n, size_t keep_bytes);   // n >= 1, counted from this call
  void ClearFaults();                                 // clears all of the above
  // How many ops of this kind were attempted since construction / ResetCounts.
  uint64_t Count(FaultOp op) const;
  void ResetCounts();

  // Simulated power loss (see above). Returns the first error met while
  // undoing; tracking state is cleared either way.
  Status DropUnsyncedData();
  // Forgets unsynced-data tracking (as if everything had been synced).
  void ForgetUnsynced();

  StatusOr<std::unique_ptr<SequentialFile>> NewSequentialFile(const std::string& p) override;
  StatusOr<std::unique_ptr<RandomAccessFile>> NewRandomAccessFile(const std::string& p) override;
  StatusOr<std::unique_ptr<WritableFile>> NewWritableFile(const std::string& p) override;
  StatusOr<std::unique_ptr<WritableFile>> NewAppendableFile(const std::string& p) override;
  Status RemoveFile(const std::string& p) override;
  Status RenameFile(const std::string& s, const std::string& d) override;
  Status TruncateFile(const std::string& p, uint64_t n) override;
  Status SyncDir(const std::string& d) override;
  StatusOr<std::unique_ptr<MappedRegion>> MapFile(const std::string& p, uint64_t off, uint64_t len,
                                                  bool writable) override;

  // Internal hooks used by the wrapped file objects (public so the file
  // classes in env.cc need no friendship). Each returns the injected error for
  // this attempt, or OK; `torn_keep` gets the prefix length for a torn write
  // (SIZE_MAX = none).
  Status MaybeFail(FaultOp op, const std::string& path, size_t* torn_keep = nullptr);
  // Records that [offset, offset+len) of path is about to be overwritten (the
  // env saves the old bytes below the synced size; undone newest first).
  void NoteWrite(const std::string& path, uint64_t offset, uint64_t len);
  void NoteTruncate(const std::string& path, uint64_t new_size);
  void NoteSynced(const std::string& path);

 private:
  struct FileState {
    bool existed_at_sync = true;   // false: created since its dir's last SyncDir
    uint64_t synced_size = 0;      // size at the last Sync (or when tracking began)
    // Old contents (offset, bytes) of ranges below synced_size overwritten
    // since the last sync, in write order; undone newest first.
    std::vector<std::pair<uint64_t, std::string>> undo;
  };
  struct PendingRename {
    std::string src, dst;
    std::string backup;   // path of a saved copy of the replaced dst ("" = none)
  };
  struct NthFault {
    uint64_t at = 0;  // absolute count value at which to fail (0 = off)
    int err = 0;
  };
  FileState& StateFor(const std::string& path);  // REQUIRES: mu_ held
  // Saves the bytes of [begin, min(end, synced size)) of path for
  // DropUnsyncedData to put back. REQUIRES: mu_ held.
  void SaveForUndo(const std::string& path, uint64_t begin, uint64_t end);
  static std::string DirOf(const std::string& path);

  mutable std::mutex mu_;
  int error_[kFaultOpCount] = {};
  NthFault nth_[kFaultOpCount];
  uint64_t count_[kFaultOpCount] = {};
  uint64_t tear_at_ = 0;
  size_t tear_keep_ = 0;
  std::map<std::string, FileState> files_;
  std::vector<PendingRename> renames_;
  uint64_t backup_seq_ = 0;
};

}  // namespace sail

#endif  // SAIL_UTIL_ENV_H_
