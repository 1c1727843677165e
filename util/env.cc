#include "util/env.h"

#include <dirent.h>
#include <fcntl.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdint>
#include <utility>

namespace sail {

namespace {

Status PosixError(std::string_view op, const std::string& path, int err) {
  std::string ctx(op);
  ctx += ' ';
  ctx += path;
  return Status::FromErrno(err, ctx);
}

class PosixSequentialFile final : public SequentialFile {
 public:
  PosixSequentialFile(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  ~PosixSequentialFile() override { ::close(fd_); }

  Status Read(size_t n, char* scratch, size_t* got) override {
    *got = 0;
    while (*got < n) {
      ssize_t r = ::read(fd_, scratch + *got, n - *got);
      if (r < 0) {
        if (errno == EINTR) continue;
        return PosixError("read", path_, errno);
      }
      if (r == 0) break;
      *got += static_cast<size_t>(r);
    }
    return Status::Ok();
  }
  Status Skip(uint64_t n) override {
    if (::lseek(fd_, static_cast<off_t>(n), SEEK_CUR) < 0) return PosixError("lseek", path_, errno);
    return Status::Ok();
  }

 private:
  std::string path_;
  int fd_;
};

class PosixRandomAccessFile final : public RandomAccessFile {
 public:
  PosixRandomAccessFile(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  ~PosixRandomAccessFile() override { ::close(fd_); }

  Status Read(uint64_t offset, size_t n, char* scratch, size_t* got) const override {
    *got = 0;
    while (*got < n) {
      ssize_t r = ::pread(fd_, scratch + *got, n - *got, static_cast<off_t>(offset + *got));
      if (r < 0) {
        if (errno == EINTR) continue;
        return PosixError("pread", path_, errno);
      }
      if (r == 0) break;
      *got += static_cast<size_t>(r);
    }
    return Status::Ok();
  }

 private:
  std::string path_;
  int fd_;
};

class PosixWritableFile final : public WritableFile {
 public:
  PosixWritableFile(std::string path, int fd, uint64_t pos) : path_(std::move(path)), fd_(fd), pos_(pos) {}
  ~PosixWritableFile() override {
    if (fd_ >= 0) ::close(fd_);
  }

  Status Append(std::string_view data) override {
    SAIL_RETURN_IF_ERROR(Write(pos_, data));
    return Status::Ok();
  }
  Status Write(uint64_t offset, std::string_view data) override {
    if (fd_ < 0) return Status::FailedPrecondition("write " + path_ + ": file is closed");
    size_t done = 0;
    while (done < data.size()) {
      ssize_t r = ::pwrite(fd_, data.data() + done, data.size() - done, static_cast<off_t>(offset + done));
      if (r < 0) {
        if (errno == EINTR) continue;
        return PosixError("pwrite", path_, errno);
      }
      done += static_cast<size_t>(r);
    }
    pos_ = std::max(pos_, offset + data.size());
    return Status::Ok();
  }
  Status Flush() override { return Status::Ok(); }
  Status Sync() override {
    if (fd_ < 0) return Status::FailedPrecondition("fdatasync " + path_ + ": file is closed");
    if (::fdatasync(fd_) != 0) return PosixError("fdatasync", path_, errno);
    return Status::Ok();
  }
  Status Truncate(uint64_t size) override {
    if (fd_ < 0) return Status::FailedPrecondition("ftruncate " + path_ + ": file is closed");
    if (::ftruncate(fd_, static_cast<off_t>(size)) != 0) return PosixError("ftruncate", path_, errno);
    pos_ = size;
    return Status::Ok();
  }
  uint64_t Size() const override { return pos_; }
  Status Close() override {
    if (fd_ < 0) return Status::Ok();
    int r = ::close(fd_);
    fd_ = -1;
    if (r != 0) return PosixError("close", path_, errno);
    return Status::Ok();
  }
  const std::string& path() const override { return path_; }

 private:
  std::string path_;
  int fd_;
  uint64_t pos_;
};

class PosixMappedRegion final : public MappedRegion {
 public:
  PosixMappedRegion(std::string path, char* base, uint64_t size, bool writable)
      : path_(std::move(path)), base_(base), size_(size), writable_(writable) {}
  ~PosixMappedRegion() override { ::munmap(base_, size_); }

  char* data() const override { return base_; }
  uint64_t size() const override { return size_; }
  bool writable() const override { return writable_; }
  Status Sync(uint64_t offset, uint64_t length) override {
    if (offset > size_ || length > size_ - offset) {
      return Status::OutOfRange("msync " + path_ + ": range past the mapping");
    }
    if (length == 0) return Status::Ok();
    const uint64_t page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
    uint64_t start = offset / page * page;
    uint64_t end = offset + length;
    if (::msync(base_ + start, end - start, MS_SYNC) != 0) return PosixError("msync", path_, errno);
    return Status::Ok();
  }

 private:
  std::string path_;
  char* base_;
  uint64_t size_;
  bool writable_;
};

class PosixFileLock final : public FileLock {
 public:
  PosixFileLock(std::string path, int fd) : path_(std::move(path)), fd_(fd) {}
  ~PosixFileLock() override {
    ::flock(fd_, LOCK_UN);
    ::close(fd_);
  }
  const std::string& path() const override { return path_; }

 private:
  std::string path_;
  int fd_;
};

int OpenRetry(const char* path, int flags, mode_t mode = 0644) {
  int fd;
  do {
    fd = ::open(path, flags | O_CLOEXEC, mode);
  } while (fd < 0 && errno == EINTR);
  return fd;
}

class PosixEnv final : public Env {
 public:
  StatusOr<std::unique_ptr<SequentialFile>> NewSequentialFile(const std::string& path) override {
    int fd = OpenRetry(path.c_str(), O_RDONLY);
    if (fd < 0) return PosixError("open", path, errno);
    return std::unique_ptr<SequentialFile>(new PosixSequentialFile(path, fd));
  }
  StatusOr<std::unique_ptr<RandomAccessFile>> NewRandomAccessFile(const std::string& path) override {
    int fd = OpenRetry(path.c_str(), O_RDONLY);
    if (fd < 0) return PosixError("open", path, errno);
    return std::unique_ptr<RandomAccessFile>(new PosixRandomAccessFile(path, fd));
  }
  StatusOr<std::unique_ptr<WritableFile>> NewWritableFile(const std::string& path) override {
    int fd = OpenRetry(path.c_str(), O_RDWR | O_CREAT | O_TRUNC);
    if (fd < 0) return PosixError("open", path, errno);
    return std::unique_ptr<WritableFile>(new PosixWritableFile(path, fd, 0));
  }
  StatusOr<std::unique_ptr<WritableFile>> NewAppendableFile(const std::string& path) override {
    int fd = OpenRetry(path.c_str(), O_RDWR | O_CREAT);
    if (fd < 0) return PosixError("open", path, errno);
    struct stat st;
    if (::fstat(fd, &st) != 0) {
      Status s = PosixError("fstat", path, errno);
      ::close(fd);
      return s;
    }
    return std::unique_ptr<WritableFile>(new PosixWritableFile(path, fd, static_cast<uint64_t>(st.st_size)));
  }
  bool FileExists(const std::string& path) override { return ::access(path.c_str(), F_OK) == 0; }
  StatusOr<std::vector<std::string>> GetChildren(const std::string& dir) override {
    DIR* d = ::opendir(dir.c_str());
    if (d == nullptr) return PosixError("opendir", dir, errno);
    std::vector<std::string> out;
    errno = 0;
    while (struct dirent* e = ::readdir(d)) {
      std::string_view n(e->d_name);
      if (n != "." && n != "..") out.emplace_back(n);
    }
    int err = errno;
    ::closedir(d);
    if (err != 0) return PosixError("readdir", dir, err);
    std::sort(out.begin(), out.end());
    return out;
  }
  Status RemoveFile(const std::string& path) override {
    if (::unlink(path.c_str()) != 0) return PosixError("unlink", path, errno);
    return Status::Ok();
  }
  Status CreateDirIfMissing(const std::string& dir) override {
    if (::mkdir(dir.c_str(), 0755) == 0) return Status::Ok();
    if (errno == EEXIST) {
      struct stat st;
      if (::stat(dir.c_str(), &st) == 0 && S_ISDIR(st.st_mode)) return Status::Ok();
      return Status::FailedPrecondition("mkdir " + dir + ": exists and is not a directory");
    }
    return PosixError("mkdir", dir, errno);
  }
  Status RemoveDir(const std::string& dir) override {
    if (::rmdir(dir.c_str()) != 0) return PosixError("rmdir", dir, errno);
    return Status::Ok();
  }
  StatusOr<uint64_t> GetFileSize(const std::string& path) override {
    struct stat st;
    if (::stat(path.c_str(), &st) != 0) return PosixError("stat", path, errno);
    return static_cast<uint64_t>(st.st_size);
  }
  Status RenameFile(const std::string& src, const std::string& dst) override {
    if (::rename(src.c_str(), dst.c_str()) != 0) return PosixError("rename " + src + " ->", dst, errno);
    return Status::Ok();
  }
  Status TruncateFile(const std::string& path, uint64_t size) override {
    if (::truncate(path.c_str(), static_cast<off_t>(size)) != 0) return PosixError("truncate", path, errno);
    return Status::Ok();
  }
  Status SyncDir(const std::string& dir) override {
    int fd = OpenRetry(dir.c_str(), O_RDONLY | O_DIRECTORY);
    if (fd < 0) return PosixError("open dir", dir, errno);
    int r = ::fsync(fd);
    int err = errno;
    ::close(fd);
    if (r != 0) return PosixError("fsync dir", dir, err);
    return Status::Ok();
  }
  StatusOr<std::unique_ptr<FileLock>> LockFile(const std::string& path) override {
    int fd = OpenRetry(path.c_str(), O_RDWR | O_CREAT);
    if (fd < 0) return PosixError("open lock", path, errno);
    if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
      int err = errno;
      ::close(fd);
      if (err == EWOULDBLOCK) {
        return Status::FailedPrecondition("lock " + path + ": held by another process (is another saild using this directory?)");
      }
      return PosixError("flock", path, err);
    }
    return std::unique_ptr<FileLock>(new PosixFileLock(path, fd));
  }
  StatusOr<std::unique_ptr<MappedRegion>> MapFile(const std::string& path, uint64_t offset, uint64_t length,
                                                  bool writable) override {
    const uint64_t page = static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
    if (length == 0) return Status::InvalidArgument("mmap " + path + ": empty range");
    if (offset % page != 0) return Status::InvalidArgument("mmap " + path + ": offset not page-aligned");
    int fd = OpenRetry(path.c_str(), writable ? O_RDWR : O_RDONLY);
    if (fd < 0) return PosixError("open", path, errno);
    struct stat st;
    if (::fstat(fd, &st) != 0) {
      Status s = PosixError("fstat", path, errno);
      ::close(fd);
      return s;
    }
    if (static_cast<uint64_t>(st.st_size) < offset + length) {
      ::close(fd);
      return Status::OutOfRange("mmap " + path + ": range past end of file");
    }
    void* p = ::mmap(nullptr, length, writable ? (PROT_READ | PROT_WRITE) : PROT_READ, MAP_SHARED, fd,
                     static_cast<off_t>(offset));
    int err = errno;
    ::close(fd);  // the mapping keeps its own reference to the file
    if (p == MAP_FAILED) return PosixError("mmap", path, err);
    return std::unique_ptr<MappedRegion>(new PosixMappedRegion(path, static_cast<char*>(p), length, writable));
  }
  int64_t NowUnixMillis() override {
    return std::chrono::duration_cast<std::chrono::milliseconds>(
               std::chrono::system_clock::now().time_since_epoch())
        .count();
  }
};

}  // namespace

Status RandomAccessFile::ReadExact(uint64_t offset, size_t n, char* scratch) const {
  size_t got = 0;
  SAIL_RETURN_IF_ERROR(Read(offset, n, scratch, &got));
  if (got != n) {
    return Status::Corruption("short read at offset " + std::to_string(offset) + ": wanted " + std::to_string(n) +
                              " bytes, file has " + std::to_string(got));
  }
  return Status::Ok();
}

Env* Env::Default() {
  static PosixEnv* env = new PosixEnv();  // never destroyed: used until exit
  return env;
}

Status Env::ReadFileToString(const std::string& path, std::string* out) {
  out->clear();
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<SequentialFile> f, NewSequentialFile(path));
  char buf[65536];
  for (;;) {
    size_t got = 0;
    SAIL_RETURN_IF_ERROR(f->Read(sizeof buf, buf, &got));
    if (got == 0) break;
    out->append(buf, got);
  }
  return Status::Ok();
}

Status Env::WriteFileAtomically(const std::string& path, std::string_view data) {
  const std::string tmp = path + ".tmp";
  std::string dir = ".";
  if (auto slash = path.rfind('/'); slash != std::string::npos) dir = slash == 0 ? "/" : path.substr(0, slash);
  {
    SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, NewWritableFile(tmp));
    Status s = f->Append(data);
    if (s.ok()) s = f->Sync();
    if (s.ok()) s = f->Close();
    if (!s.ok()) {
      (void)RemoveFile(tmp);
      return s;
    }
  }
  Status s = RenameFile(tmp, path);
  if (!s.ok()) {
    (void)RemoveFile(tmp);
    return s;
  }
  return SyncDir(dir);
}

// ---------------------------------------------------------------------------
// FaultInjectionEnv

std::string_view FaultOpName(FaultOp op) noexcept {
  switch (op) {
    case FaultOp::kWrite: return "write";
    case FaultOp::kSync: return "sync";
    case FaultOp::kSyncDir: return "syncdir";
    case FaultOp::kRename: return "rename";
    case FaultOp::kCreate: return "create";
    case FaultOp::kTruncate: return "truncate";
    case FaultOp::kRemove: return "remove";
    case FaultOp::kMapSync: return "msync";
    case FaultOp::kRead: return "read";
  }
  return "unknown";
}

namespace {

class FaultWritableFile final : public WritableFile {
 public:
  FaultWritableFile(FaultInjectionEnv* env, std::unique_ptr<WritableFile> base)
      : env_(env), base_(std::move(base)) {}

  Status Append(std::string_view data) override { return Write(base_->Size(), data); }
  Status Write(uint64_t offset, std::string_view data) override {
    size_t keep = SIZE_MAX;
    Status s = env_->MaybeFail(FaultOp::kWrite, base_->path(), &keep);
    if (!s.ok()) {
      if (keep != SIZE_MAX && keep > 0) {
        std::string_view prefix = data.substr(0, std::min(keep, data.size()));
        env_->NoteWrite(base_->path(), offset, prefix.size());
        (void)base_->Write(offset, prefix);
      }
      return s;
    }
    env_->NoteWrite(base_->path(), offset, data.size());
    return base_->Write(offset, data);
  }
  Status Flush() override { return base_->Flush(); }
  Status Sync() override {
    SAIL_RETURN_IF_ERROR(env_->MaybeFail(FaultOp::kSync, base_->path()));
    SAIL_RETURN_IF_ERROR(base_->Sync());
    env_->NoteSynced(base_->path());
    return Status::Ok();
  }
  Status Truncate(uint64_t size) override {
    SAIL_RETURN_IF_ERROR(env_->MaybeFail(FaultOp::kTruncate, base_->path()));
    env_->NoteTruncate(base_->path(), size);
    return base_->Truncate(size);
  }
  uint64_t Size() const override { return base_->Size(); }
  Status Close() override { return base_->Close(); }
  const std::string& path() const override { return base_->path(); }

 private:
  FaultInjectionEnv* env_;
  std::unique_ptr<WritableFile> base_;
};

class FaultSequentialFile final : public SequentialFile {
 public:
  FaultSequentialFile(FaultInjectionEnv* env, std::string path, std::unique_ptr<SequentialFile> base)
      : env_(env), path_(std::move(path)), base_(std::move(base)) {}
  Status Read(size_t n, char* scratch, size_t* got) override {
    *got = 0;
    SAIL_RETURN_IF_ERROR(env_->MaybeFail(FaultOp::kRead, path_));
    return base_->Read(n, scratch, got);
  }
  Status Skip(uint64_t n) override { return base_->Skip(n); }

 private:
  FaultInjectionEnv* env_;
  std::string path_;
  std::unique_ptr<SequentialFile> base_;
};

class FaultRandomAccessFile final : public RandomAccessFile {
 public:
  FaultRandomAccessFile(FaultInjectionEnv* env, std::string path, std::unique_ptr<RandomAccessFile> base)
      : env_(env), path_(std::move(path)), base_(std::move(base)) {}
  Status Read(uint64_t offset, size_t n, char* scratch, size_t* got) const override {
    *got = 0;
    SAIL_RETURN_IF_ERROR(env_->MaybeFail(FaultOp::kRead, path_));
    return base_->Read(offset, n, scratch, got);
  }

 private:
  FaultInjectionEnv* env_;
  std::string path_;
  std::unique_ptr<RandomAccessFile> base_;
};

class FaultMappedRegion final : public MappedRegion {
 public:
  FaultMappedRegion(FaultInjectionEnv* env, std::string path, std::unique_ptr<MappedRegion> base)
      : env_(env), path_(std::move(path)), base_(std::move(base)) {}
  char* data() const override { return base_->data(); }
  uint64_t size() const override { return base_->size(); }
  bool writable() const override { return base_->writable(); }
  Status Sync(uint64_t offset, uint64_t length) override {
    SAIL_RETURN_IF_ERROR(env_->MaybeFail(FaultOp::kMapSync, path_));
    return base_->Sync(offset, length);
  }

 private:
  FaultInjectionEnv* env_;
  std::string path_;
  std::unique_ptr<MappedRegion> base_;
};

}  // namespace

FaultInjectionEnv::FaultInjectionEnv(Env* target) : EnvWrapper(target) {}

FaultInjectionEnv::~FaultInjectionEnv() {
  for (const PendingRename& r : renames_) {
    if (!r.backup.empty()) (void)target()->RemoveFile(r.backup);
  }
}

void FaultInjectionEnv::SetError(FaultOp op, int err) {
  std::lock_guard<std::mutex> l(mu_);
  error_[static_cast<int>(op)] = err;
}

void FaultInjectionEnv::FailNth(FaultOp op, uint64_t n, int err) {
  std::lock_guard<std::mutex> l(mu_);
  const int i = static_cast<int>(op);
  nth_[i].at = n == 0 ? 0 : count_[i] + n;
  nth_[i].err = err;
}

void FaultInjectionEnv::TearNthWrite(uint64_t n, size_t keep_bytes) {
  std::lock_guard<std::mutex> l(mu_);
  tear_at_ = n == 0 ? 0 : count_[static_cast<int>(FaultOp::kWrite)] + n;
  tear_keep_ = keep_bytes;
}

void FaultInjectionEnv::ClearFaults() {
  std::lock_guard<std::mutex> l(mu_);
  for (int i = 0; i < kFaultOpCount; ++i) {
    error_[i] = 0;
    nth_[i] = NthFault{};
  }
  tear_at_ = 0;
}

uint64_t FaultInjectionEnv::Count(FaultOp op) const {
  std::lock_guard<std::mutex> l(mu_);
  return count_[static_cast<int>(op)];
}

void FaultInjectionEnv::ResetCounts() {
  std::lock_guard<std::mutex> l(mu_);
  for (int i = 0; i < kFaultOpCount; ++i) {
    count_[i] = 0;
    nth_[i] = NthFault{};
  }
  tear_at_ = 0;
}

Status FaultInjectionEnv::MaybeFail(FaultOp op, const std::string& path, size_t* torn_keep) {
  std::lock_guard<std::mutex> l(mu_);
  const int i = static_cast<int>(op);
  const uint64_t n = ++count_[i];
  std::string what = "injected ";
  what += FaultOpName(op);
  what += " fault";
  if (op == FaultOp::kWrite && tear_at_ != 0 && n == tear_at_) {
    tear_at_ = 0;
    if (torn_keep != nullptr) *torn_keep = tear_keep_;
    return Status::FromErrno(EIO, what + " (torn write) " + path);
  }
  if (nth_[i].at != 0 && n == nth_[i].at) {
    int err = nth_[i].err;
    nth_[i] = NthFault{};
    return Status::FromErrno(err, what + " " + path);
  }
  if (error_[i] != 0) return Status::FromErrno(error_[i], what + " " + path);
  return Status::Ok();
}

std::string FaultInjectionEnv::DirOf(const std::string& path) {
  auto slash = path.rfind('/');
  if (slash == std::string::npos) return ".";
  return slash == 0 ? "/" : path.substr(0, slash);
}

FaultInjectionEnv::FileState& FaultInjectionEnv::StateFor(const std::string& path) {
  auto it = files_.find(path);
  if (it != files_.end()) return it->second;
  FileState st;
  auto size = target()->GetFileSize(path);
  st.existed_at_sync = size.ok();
  st.synced_size = size.ok() ? *size : 0;
  return files_.emplace(path, std::move(st)).first->second;
}

void FaultInjectionEnv::SaveForUndo(const std::string& path, uint64_t begin, uint64_t end) {
  FileState& st = StateFor(path);
  end = std::min(end, st.synced_size);  // bytes past the synced size are cut by truncation
  if (begin >= end) return;
  std::string old(end - begin, '\0');
  auto f = target()->NewRandomAccessFile(path);
  size_t got = 0;
  if (f.ok()) (void)(*f)->Read(begin, old.size(), old.data(), &got);
  old.resize(got);
  st.undo.emplace_back(begin, std::move(old));
}

void FaultInjectionEnv::NoteWrite(const std::string& path, uint64_t offset, uint64_t len) {
  std::lock_guard<std::mutex> l(mu_);
  SaveForUndo(path, offset, offset + len);
}

void FaultInjectionEnv::NoteTruncate(const std::string& path, uint64_t new_size) {
  std::lock_guard<std::mutex> l(mu_);
  SaveForUndo(path, new_size, UINT64_MAX);
}

void FaultInjectionEnv::NoteSynced(const std::string& path) {
  std::lock_guard<std::mutex> l(mu_);
  FileState& st = StateFor(path);
  auto size = target()->GetFileSize(path);
  st.synced_size = size.ok() ? *size : 0;
  st.undo.clear();
}

StatusOr<std::unique_ptr<SequentialFile>> FaultInjectionEnv::NewSequentialFile(const std::string& p) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<SequentialFile> f, target()->NewSequentialFile(p));
  return std::unique_ptr<SequentialFile>(new FaultSequentialFile(this, p, std::move(f)));
}

StatusOr<std::unique_ptr<RandomAccessFile>> FaultInjectionEnv::NewRandomAccessFile(const std::string& p) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<RandomAccessFile> f, target()->NewRandomAccessFile(p));
  return std::unique_ptr<RandomAccessFile>(new FaultRandomAccessFile(this, p, std::move(f)));
}

StatusOr<std::unique_ptr<WritableFile>> FaultInjectionEnv::NewWritableFile(const std::string& p) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kCreate, p));
  {
    std::lock_guard<std::mutex> l(mu_);
    (void)StateFor(p);  // first sight: remember whether it existed and its size
  }
  NoteTruncate(p, 0);
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, target()->NewWritableFile(p));
  return std::unique_ptr<WritableFile>(new FaultWritableFile(this, std::move(f)));
}

StatusOr<std::unique_ptr<WritableFile>> FaultInjectionEnv::NewAppendableFile(const std::string& p) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kCreate, p));
  {
    std::lock_guard<std::mutex> l(mu_);
    (void)StateFor(p);
  }
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<WritableFile> f, target()->NewAppendableFile(p));
  return std::unique_ptr<WritableFile>(new FaultWritableFile(this, std::move(f)));
}

Status FaultInjectionEnv::RemoveFile(const std::string& p) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kRemove, p));
  SAIL_RETURN_IF_ERROR(target()->RemoveFile(p));
  // Removals are treated as immediately durable (documented in env.h): the
  // storage layer only removes garbage, which it sweeps again on open.
  std::lock_guard<std::mutex> l(mu_);
  files_.erase(p);
  return Status::Ok();
}

Status FaultInjectionEnv::RenameFile(const std::string& s, const std::string& d) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kRename, s));
  std::lock_guard<std::mutex> l(mu_);
  PendingRename r{s, d, ""};
  if (target()->FileExists(d)) {
    // Keep the replaced file so an unsynced rename can be undone exactly.
    std::string data;
    if (target()->ReadFileToString(d, &data).ok()) {
      r.backup = d + ".fi-backup-" + std::to_string(++backup_seq_);
      auto f = target()->NewWritableFile(r.backup);
      if (!f.ok() || !(*f)->Append(data).ok()) r.backup.clear();
    }
  }
  (void)StateFor(s);
  if (Status rs = target()->RenameFile(s, d); !rs.ok()) {
    if (!r.backup.empty()) (void)target()->RemoveFile(r.backup);
    return rs;
  }
  FileState moved = std::move(files_[s]);
  files_.erase(s);
  files_[d] = std::move(moved);
  renames_.push_back(std::move(r));
  return Status::Ok();
}

Status FaultInjectionEnv::TruncateFile(const std::string& p, uint64_t n) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kTruncate, p));
  NoteTruncate(p, n);
  return target()->TruncateFile(p, n);
}

Status FaultInjectionEnv::SyncDir(const std::string& d) {
  SAIL_RETURN_IF_ERROR(MaybeFail(FaultOp::kSyncDir, d));
  SAIL_RETURN_IF_ERROR(target()->SyncDir(d));
  std::lock_guard<std::mutex> l(mu_);
  for (auto& [path, st] : files_) {
    if (DirOf(path) == d) st.existed_at_sync = true;
  }
  std::vector<PendingRename> keep;
  for (PendingRename& r : renames_) {
    if (DirOf(r.dst) == d && DirOf(r.src) == d) {
      if (!r.backup.empty()) (void)target()->RemoveFile(r.backup);
    } else {
      keep.push_back(std::move(r));
    }
  }
  renames_ = std::move(keep);
  return Status::Ok();
}

StatusOr<std::unique_ptr<MappedRegion>> FaultInjectionEnv::MapFile(const std::string& p, uint64_t off,
                                                                   uint64_t len, bool writable) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<MappedRegion> m, target()->MapFile(p, off, len, writable));
  return std::unique_ptr<MappedRegion>(new FaultMappedRegion(this, p, std::move(m)));
}

void FaultInjectionEnv::ForgetUnsynced() {
  std::lock_guard<std::mutex> l(mu_);
  for (const PendingRename& r : renames_) {
    if (!r.backup.empty()) (void)target()->RemoveFile(r.backup);
  }
  renames_.clear();
  files_.clear();
}

Status FaultInjectionEnv::DropUnsyncedData() {
  std::lock_guard<std::mutex> l(mu_);
  Status first;
  auto note = [&first](Status s) {
    if (first.ok() && !s.ok()) first = std::move(s);
  };
  // 1. File contents: back to the synced size, then undo overwrites newest first.
  for (auto& [path, st] : files_) {
    if (!target()->FileExists(path)) continue;
    note(target()->TruncateFile(path, st.synced_size));
    if (st.undo.empty()) continue;
    auto f = target()->NewAppendableFile(path);
    if (!f.ok()) {
      note(f.status());
      continue;
    }
    for (auto it = st.undo.rbegin(); it != st.undo.rend(); ++it) {
      note((*f)->Write(it->first, it->second));
    }
    note((*f)->Truncate(st.synced_size));
  }
  // 2. Renames not protected by a directory sync, newest first.
  for (auto it = renames_.rbegin(); it != renames_.rend(); ++it) {
    if (target()->FileExists(it->dst)) {
      note(target()->RenameFile(it->dst, it->src));
      auto node = files_.extract(it->dst);
      if (!node.empty()) {
        node.key() = it->src;
        files_.insert(std::move(node));
      }
    }
    if (!it->backup.empty()) note(target()->RenameFile(it->backup, it->dst));
  }
  renames_.clear();
  // 3. Files whose creation was never made durable by a directory sync.
  for (auto& [path, st] : files_) {
    if (!st.existed_at_sync && target()->FileExists(path)) note(target()->RemoveFile(path));
  }
  files_.clear();
  return first;
}

}  // namespace sail
