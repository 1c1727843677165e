// sail::storage::GrowthFaultFileSystem: TESTS ONLY (saild --test-faults, op
// "grow"). Forwards everything to another ihdr::FileSystem, except that while
// an error is set, every call that may need new blocks (an Ftruncate to a
// non-zero size not below the current one: the arenas grow, and allocate
// their files, by ftruncate + fallocate) fails with it, as a full disk under
// DIR/live would; cutting a file (a side file rewritten from 0) still works. The journal and the snapshot store are not behind it (they go
// through util/env.h's FaultInjectionEnv).
//
// Thread-safety: SetGrowthError from any thread; the rest as the base.
#ifndef SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_
#define SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_

#include <atomic>
#include <string>

#include "engine/ihdr/file.h"

namespace sail::storage {

class GrowthFaultFileSystem final : public engine::ihdr::FileSystemWrapper {
 public:
  // REQUIRES: base outlives this object.
  explicit GrowthFaultFileSystem(engine::ihdr::FileSystem* base) : FileSystemWrapper(base) {}

  // errno for every growth from now on (ENOSPC, EIO); 0 clears.
  void SetGrowthError(int err) noexcept { err_.store(err); }

  Status Ftruncate(int fd, uint64_t size) override {
    if (const int e = err_.load(); e != 0 && size > 0) {
      auto now = Size(fd);
      if (!now.ok() || size >= *now) return Status::FromErrno(e, "fallocate (test fault)");
    }
    return FileSystemWrapper::Ftruncate(fd, size);
  }

 private:
  std::atomic<int> err_{0};
};

}  // namespace sail::storage

#endif  // SAIL_STORAGE_GROWTH_FAULT_FILE_SYSTEM_H_
