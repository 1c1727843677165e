#include "engine/ihdr/file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>

namespace sail::engine::ihdr {
namespace {

class PosixFileSystem final : public FileSystem {
 public:
  StatusOr<int> Open(const std::string& path, bool create) override {
    const int flags = O_RDWR | O_CLOEXEC | (create ? O_CREAT : 0);
    const int fd = ::open(path.c_str(), flags, 0644);
    if (fd < 0) return Status::FromErrno(errno, "open " + path);
    return fd;
  }
  Status Close(int fd) override {
    if (::close(fd) != 0) return Status::FromErrno(errno, "close");
    return Status::Ok();
  }
  StatusOr<uint64_t> Size(int fd) override {
    struct stat st {};
    if (::fstat(fd, &st) != 0) return Status::FromErrno(errno, "fstat");
    return static_cast<uint64_t>(st.st_size);
  }
  Status PRead(int fd, uint64_t offset, void* data, size_t size) override {
    auto* p = static_cast<char*>(data);
    while (size > 0) {
      const ssize_t r = ::pread(fd, p, size, static_cast<off_t>(offset));
      if (r < 0) {
        if (errno == EINTR) continue;
        return Status::FromErrno(errno, "pread");
      }
      if (r == 0) return Status::Corruption("file shorter than its header says");
      p += r;
      size -= static_cast<size_t>(r);
      offset += static_cast<uint64_t>(r);
    }
    return Status::Ok();
  }
  Status PWrite(int fd, uint64_t offset, const void* data, size_t size) override {
    const auto* p = static_cast<const char*>(data);
    while (size > 0) {
      const ssize_t r = ::pwrite(fd, p, size, static_cast<off_t>(offset));
      if (r < 0) {
        if (errno == EINTR) continue;
        return Status::FromErrno(errno, "pwrite");
      }
      p += r;
      size -= static_cast<size_t>(r);
      offset += static_cast<uint64_t>(r);
    }
    return Status::Ok();
  }
  Status Fsync(int fd) override {
    if (::fsync(fd) != 0) return Status::FromErrno(errno, "fsync");
    return Status::Ok();
  }
  Status Ftruncate(int fd, uint64_t size) override {
    // posix_fallocate reserves blocks so that a full disk is reported here
    // (kNoSpace) rather than as SIGBUS on a later write through the mapping.
    if (::ftruncate(fd, static_cast<off_t>(size)) != 0) return Status::FromErrno(errno, "ftruncate");
    const int r = ::posix_fallocate(fd, 0, static_cast<off_t>(size));
    if (r != 0 && r != EOPNOTSUPP && r != EINVAL) return Status::FromErrno(r, "fallocate");
    return Status::Ok();
  }
  StatusOr<void*> Map(int fd, uint64_t offset, size_t size) override {
    void* p = fd < 0 ? ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0)
                     : ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, static_cast<off_t>(offset));
    if (p == MAP_FAILED) return Status::FromErrno(errno, "mmap");
    return p;
  }
  StatusOr<void*> Remap(void* addr, size_t old_size, size_t new_size) override {
    void* p = ::mremap(addr, old_size, new_size, MREMAP_MAYMOVE);
    if (p == MAP_FAILED) return Status::FromErrno(errno, "mremap");
    return p;
  }
  Status Unmap(void* addr, size_t size) override {
    if (::munmap(addr, size) != 0) return Status::FromErrno(errno, "munmap");
    return Status::Ok();
  }
  Status SyncMapped(void* addr, size_t size) override {
    const auto page = static_cast<uintptr_t>(::sysconf(_SC_PAGESIZE));
    const auto a = reinterpret_cast<uintptr_t>(addr);
    const uintptr_t start = a & ~(page - 1);
    if (::msync(reinterpret_cast<void*>(start), size + (a - start), MS_SYNC) != 0) {
      return Status::FromErrno(errno, "msync");
    }
    return Status::Ok();
  }
  Status Rename(const std::string& from, const std::string& to) override {
    if (::rename(from.c_str(), to.c_str()) != 0) return Status::FromErrno(errno, "rename " + from);
    return Status::Ok();
  }
  Status CreateDir(const std::string& path) override {
    if (::mkdir(path.c_str(), 0755) != 0 && errno != EEXIST) return Status::FromErrno(errno, "mkdir " + path);
    return Status::Ok();
  }
  bool Exists(const std::string& path) override { return ::access(path.c_str(), F_OK) == 0; }
  Status SyncDir(const std::string& path) override {
    const int fd = ::open(path.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (fd < 0) return Status::FromErrno(errno, "open dir " + path);
    const int r = ::fsync(fd);
    const int err = errno;
    ::close(fd);
    if (r != 0) return Status::FromErrno(err, "fsync dir " + path);
    return Status::Ok();
  }
};

}  // namespace

FileSystem* DefaultFileSystem() {
  static PosixFileSystem* fs = new PosixFileSystem();
  return fs;
}

StatusOr<std::vector<std::byte>> ReadWholeFile(FileSystem* fs, const std::string& path) {
  SAIL_ASSIGN_OR_RETURN(int fd, fs->Open(path, false));
  auto size = fs->Size(fd);
  if (!size.ok()) {
    (void)fs->Close(fd);
    return size.status();
  }
  std::vector<std::byte> data(*size);
  Status s = fs->PRead(fd, 0, data.data(), data.size());
  Status c = fs->Close(fd);
  if (!s.ok()) return s;
  if (!c.ok()) return c;
  return data;
}

Status WriteFileAtomically(FileSystem* fs, const std::string& path, const void* data, size_t size) {
  const std::string tmp = path + ".tmp";
  SAIL_ASSIGN_OR_RETURN(int fd, fs->Open(tmp, true));
  Status s = fs->Ftruncate(fd, 0);
  if (s.ok()) s = fs->PWrite(fd, 0, data, size);
  if (s.ok()) s = fs->Fsync(fd);
  Status c = fs->Close(fd);
  SAIL_RETURN_IF_ERROR(s);
  SAIL_RETURN_IF_ERROR(c);
  SAIL_RETURN_IF_ERROR(fs->Rename(tmp, path));
  const size_t slash = path.find_last_of('/');
  return fs->SyncDir(slash == std::string::npos ? std::string(".") : path.substr(0, slash == 0 ? 1 : slash));
}

}  // namespace sail::engine::ihdr
