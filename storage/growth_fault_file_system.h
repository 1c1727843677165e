// sail::storage::GrowthFaultFileSystem: TESTS ONLY (saild --test-faults, op
// "grow"). Forwards everything to another ihdr::FileSystem, except that while
// an error is set, every call that grows a file (Ftruncate: the arenas grow
// by ftruncate + fallocate) fails with it, as a full disk under DIR/live
// would. The journal and the snapshot store are not behind it (they go
// through util/env.h's FaultInjectionEnv).
//
// Thread-safety: SetGrowthError from any thread; the rest as the base.
#ifndef SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_
#define SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_

#include <atomic>
#include <string>

#include "engine/ihdr/file.h"

namespace sail::storage {

class GrowthFaultFileSystem final : public engine::ihdr::FileSystem {
 public:
  // REQUIRES: base outlives this object.
  explicit GrowthFaultFileSystem(engine::ihdr::FileSystem* base) : base_(base) {}

  // errno for every growth from now on (ENOSPC, EIO); 0 clears.
  void SetGrowthError(int err) noexcept { err_.store(err); }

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
    if (const int e = err_.load(); e != 0) return Status::FromErrno(e, "fallocate (test fault)");
    return base_->Ftruncate(fd, size);
  }
  StatusOr<void*> Map(int fd, uint64_t offset, size_t size) override { return base_->Map(fd, offset, size); }
  StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) override {
    return base_->Remap(addr, old_size, new_size);
  }
  Status Unmap(void* addr, size_t size) override { return base_->Unmap(addr, size); }
  Status SyncMapped(void* addr, size_t size) override { return base_->SyncMapped(addr, size); }
  Status Rename(const std::string& from, const std::string& to) override { return base_->Rename(from, to); }
  Status CreateDir(const std::string& path) override { return base_->CreateDir(path); }
  bool Exists(const std::string& path) override { return base_->Exists(path); }
  Status SyncDir(const std::string& path) override { return base_->SyncDir(path); }

 private:
  engine::ihdr::FileSystem* base_;
  std::atomic<int> err_{0};
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_
