// A small file-system abstraction for the IHDR arenas: every syscall the model
// files need (open, pread/pwrite, fsync, ftruncate, mmap/mremap, rename, mkdir)
// goes through a FileSystem, so a later storage issue can inject faults (a
// FileSystem that fails the n-th fsync, returns ENOSPC from ftruncate, ...).
//
// Thread-safety: PosixFileSystem is stateless and safe from any thread; a File
// handle is owned by one user.
// Failure: every call returns a Status mapped from errno (Status::FromErrno).
#ifndef SAIL_ENGINE_IHDR_FILE_H_
#define SAIL_ENGINE_IHDR_FILE_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "util/status.h"

namespace sail::engine::ihdr {

class FileSystem {
 public:
  virtual ~FileSystem() = default;

  // Opens (O_RDWR) an existing file, or creates it when `create` (O_CREAT|O_EXCL
  // is not used: an existing file is opened as is). Returns a descriptor.
  virtual StatusOr<int> Open(const std::string& path, bool create) = 0;
  virtual Status Close(int fd) = 0;
  virtual StatusOr<uint64_t> Size(int fd) = 0;
  // Reads exactly data.size() bytes at offset; a short read is kCorruption.
  virtual Status PRead(int fd, uint64_t offset, void* data, size_t size) = 0;
  virtual Status PWrite(int fd, uint64_t offset, const void* data, size_t size) = 0;
  virtual Status Fsync(int fd) = 0;
  virtual Status Ftruncate(int fd, uint64_t size) = 0;
  // Maps `size` bytes of fd at `offset` (MAP_SHARED, read+write), or anonymous
  // private memory when fd < 0.
  virtual StatusOr<void*> Map(int fd, uint64_t offset, size_t size) = 0;
  // Grows or shrinks a mapping; the address may move (MREMAP_MAYMOVE).
  virtual StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) = 0;
  virtual Status Unmap(void* addr, size_t size) = 0;
  // msync(MS_SYNC) of a mapped range (page-aligned start is computed here).
  virtual Status SyncMapped(void* addr, size_t size) = 0;
  virtual Status Rename(const std::string& from, const std::string& to) = 0;
  virtual Status CreateDir(const std::string& path) = 0;  // OK if it exists
  virtual bool Exists(const std::string& path) = 0;
  // fsync of a directory (makes a rename durable).
  virtual Status SyncDir(const std::string& path) = 0;
};

// Forwards every call to a target (as leveldb's EnvWrapper does): a FileSystem
// that changes a few calls (the live trees' no-op syncs, fault injection in
// tests) derives from it and overrides only those. REQUIRES: the target
// outlives the wrapper. Thread-safety: that of the target.
class FileSystemWrapper : public FileSystem {
 public:
  explicit FileSystemWrapper(FileSystem* target) : target_(target) {}

  StatusOr<int> Open(const std::string& path, bool create) override { return target_->Open(path, create); }
  Status Close(int fd) override { return target_->Close(fd); }
  StatusOr<uint64_t> Size(int fd) override { return target_->Size(fd); }
  Status PRead(int fd, uint64_t offset, void* data, size_t size) override {
    return target_->PRead(fd, offset, data, size);
  }
  Status PWrite(int fd, uint64_t offset, const void* data, size_t size) override {
    return target_->PWrite(fd, offset, data, size);
  }
  Status Fsync(int fd) override { return target_->Fsync(fd); }
  Status Ftruncate(int fd, uint64_t size) override { return target_->Ftruncate(fd, size); }
  StatusOr<void*> Map(int fd, uint64_t offset, size_t size) override { return target_->Map(fd, offset, size); }
  StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) override {
    return target_->Remap(addr, old_size, new_size);
  }
  Status Unmap(void* addr, size_t size) override { return target_->Unmap(addr, size); }
  Status SyncMapped(void* addr, size_t size) override { return target_->SyncMapped(addr, size); }
  Status Rename(const std::string& from, const std::string& to) override { return target_->Rename(from, to); }
  Status CreateDir(const std::string& path) override { return target_->CreateDir(path); }
  bool Exists(const std::string& path) override { return target_->Exists(path); }
  Status SyncDir(const std::string& path) override { return target_->SyncDir(path); }

 private:
  FileSystem* target_;
};

// The process-wide POSIX implementation (never deleted).
FileSystem* DefaultFileSystem();

// Reads a whole small file (for tests and side files).
StatusOr<std::vector<std::byte>> ReadWholeFile(FileSystem* fs, const std::string& path);
// Writes `data` to path atomically: path.tmp, fsync, rename, fsync(dir).
Status WriteFileAtomically(FileSystem* fs, const std::string& path, const void* data, size_t size);

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_FILE_H_
