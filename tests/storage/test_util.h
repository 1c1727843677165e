// Helpers shared by the storage tests: temp directories (real files), status
// assertions, deterministic bytes, and a fork()ed child whose progress the
// parent reads from a pipe before killing it with SIGKILL.
#ifndef SAIL_TESTS_STORAGE_TEST_UTIL_H_
#define SAIL_TESTS_STORAGE_TEST_UTIL_H_

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <random>
#include <string>

#include "util/status.h"

#define ASSERT_SAIL_OK(expr)                                 \
  do {                                                       \
    ::sail::Status s_ = (expr);                              \
    ASSERT_TRUE(s_.ok()) << #expr << " -> " << s_.ToString(); \
  } while (0)
#define EXPECT_SAIL_OK(expr)                                 \
  do {                                                       \
    ::sail::Status s_ = (expr);                              \
    EXPECT_TRUE(s_.ok()) << #expr << " -> " << s_.ToString(); \
  } while (0)

namespace sail::storage::testing {

// A fresh directory under $TMPDIR (or /tmp), removed with its contents at scope end.
class TempDir {
 public:
  TempDir() {
    const char* base = std::getenv("TMPDIR");
    std::string tmpl = std::string(base != nullptr ? base : "/tmp") + "/sail-storage-XXXXXX";
    char* p = ::mkdtemp(tmpl.data());
    if (p == nullptr) std::abort();
    path_ = p;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }
  std::string Sub(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// Deterministic pseudo-random bytes for (seed, n).
inline std::string Bytes(uint64_t seed, size_t n) {
  std::mt19937_64 rng(seed);
  std::string s(n, '\0');
  for (size_t i = 0; i < n; ++i) s[i] = static_cast<char>(rng() & 0xff);
  return s;
}

// Runs body(write_fd) in a child process. The child reports progress by
// writing 8-byte integers to write_fd and never returns (it _exit()s when
// body returns). The parent reads reports with ReadReport().
class Child {
 public:
  explicit Child(const std::function<void(int)>& body) {
    int fds[2];
    if (::pipe(fds) != 0) std::abort();
    pid_ = ::fork();
    if (pid_ < 0) std::abort();
    if (pid_ == 0) {
      ::close(fds[0]);
      body(fds[1]);
      ::_exit(0);
    }
    ::close(fds[1]);
    rfd_ = fds[0];
  }
  ~Child() {
    if (pid_ > 0) Kill();
    if (rfd_ >= 0) ::close(rfd_);
  }
  // Blocks for the next report; false at EOF (the child exited or died).
  bool ReadReport(uint64_t* v) {
    size_t got = 0;
    char* p = reinterpret_cast<char*>(v);
    while (got < sizeof *v) {
      ssize_t r = ::read(rfd_, p + got, sizeof *v - got);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) return false;
      got += static_cast<size_t>(r);
    }
    return true;
  }
  // SIGKILL and reap. Returns the raw wait status.
  int Kill() {
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    return st;
  }
  // Waits for a normal exit; returns the wait status.
  int Wait() {
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    return st;
  }
  static void Report(int fd, uint64_t v) {
    if (::write(fd, &v, sizeof v) != static_cast<ssize_t>(sizeof v)) ::_exit(3);
  }

 private:
  pid_t pid_ = -1;
  int rfd_ = -1;
};

}  // namespace sail::storage::testing

#endif  // SAIL_TESTS_STORAGE_TEST_UTIL_H_
