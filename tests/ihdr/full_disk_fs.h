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
class FullDiskFs final : public FileSystemWrapper {
 public:
  FullDiskFs() : FileSystemWrapper(DefaultFileSystem()) {}
  // Atomic: a test arms the disk while another thread (the daemon's tick
  // loop) writes.
  std::atomic<bool> armed{false};
  bool extend_first = false;
  std::atomic<int> failures{0};

  Status Ftruncate(int fd, uint64_t size) override {
    if (!armed) return FileSystemWrapper::Ftruncate(fd, size);
    ++failures;
    if (extend_first) {
      auto now = Size(fd);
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
    return FileSystemWrapper::Map(fd, offset, size);
  }
  StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) override {
    // A file-backed growth has already failed in Ftruncate; this is the
    // anonymous one.
    if (armed && new_size > old_size) {
      ++failures;
      return Status::FromErrno(ENOMEM, "mremap (injected)");
    }
    return FileSystemWrapper::Remap(addr, old_size, new_size);
  }
};

}  // namespace sail::engine::ihdr::testing

#endif  // SAIL_TESTS_IHDR_FULL_DISK_FS_H_
