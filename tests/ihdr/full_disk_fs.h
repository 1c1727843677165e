// A FileSystem for fault tests: POSIX, except that while armed every call
// that grows a file or a mapping fails (a full disk). Shared by the IHDR and
// agent storage-failure tests.
#ifndef SAIL_TESTS_IHDR_FULL_DISK_FS_H_
#define SAIL_TESTS_IHDR_FULL_DISK_FS_H_

#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <string>

#include "engine/ihdr/file.h"

namespace sail::engine::ihdr::testing {

// POSIX, except that while armed every call that grows a file or a mapping
// fails with ENOSPC. With extend_first, a failing Ftruncate first lengthens
// the file, as a real ftruncate does before the block allocation runs out:
// the file is then long but sparse.
class FullDiskFs final : public FileSystem {
 public:
  // Atomic: a test arms the disk while another thread (the daemon's tick
  // loop) writes.
  std::atomic<bool> armed{false};
  bool extend_first = false;
  std::atomic<int> failures{0};

  StatusOr<int> Open(const std::string& path, bool create) override { return base_->Open(path, create); }
  Status Close(int fd) override { return base_->Close(fd); }
  StatusOr<uint64_t> Size(int fd) override { return base_->Size(fd); }
  Status PRead(int fd, uint64_t offset, void* data, size_t size) override {
    return base_->PRead(fd, offset, data, size);
  }
  Status PWrite(int fd, uint64_t offset, const void* data, size_t size) override {
    return base_->PWrite(fd, offset, data, size);
  }
  Status Fsync(int fd) override { return base_->Fsync(fd); }
  Status Ftruncate(int fd, uint64_t size) override {
    if (!armed) return base_->Ftruncate(fd, size);
    ++failures;
    if (extend_first) {
      auto now = base_->Size(fd);
      if (now.ok() && *now < size && ::ftruncate(fd, static_cast<off_t>(size)) != 0) {
        return Status::FromErrno(errno, "ftruncate");
      }
    }
    return Status::FromErrno(ENOSPC, "fallocate (injected)");
  }
  StatusOr<void*> Map(int fd, uint64_t offset, size_t size) override {
    if (armed && fd < 0) {
      ++failures;
      return Status::FromErrno(ENOMEM, "mmap (injected)");
    }
    return base_->Map(fd, offset, size);
  }
  StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) override {
    // A file-backed growth has already failed in Ftruncate; this is the
    // anonymous one.
    if (armed && new_size > old_size) {
      ++failures;
      return Status::FromErrno(ENOMEM, "mremap (injected)");
    }
    return base_->Remap(addr, old_size, new_size);
  }
  Status Unmap(void* addr, size_t size) override { return base_->Unmap(addr, size); }
  Status SyncMapped(void* addr, size_t size) override { return base_->SyncMapped(addr, size); }
  Status Rename(const std::string& from, const std::string& to) override { return base_->Rename(from, to); }
  Status CreateDir(const std::string& path) override { return base_->CreateDir(path); }
  bool Exists(const std::string& path) override { return base_->Exists(path); }
  Status SyncDir(const std::string& path) override { return base_->SyncDir(path); }

 private:
  FileSystem* base_ = DefaultFileSystem();
};

}  // namespace sail::engine::ihdr::testing

#endif  // SAIL_TESTS_IHDR_FULL_DISK_FS_H_
