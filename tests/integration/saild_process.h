// A restartable real saild on a fixed --memory directory, for the storage
// integration tests (crash recovery, snapshots): Start() waits for the
// socket, Kill() is kill -9, Terminate() is SIGTERM. stderr is appended to
// MEMORY.log, so a test can read what every incarnation said.
#ifndef SAIL_TESTS_INTEGRATION_SAILD_PROCESS_H_
#define SAIL_TESTS_INTEGRATION_SAILD_PROCESS_H_

#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/integration/daemon_harness.h"

namespace sail::testing {

inline bool SocketAccepts(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return false;
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

class SaildProcess {
 public:
  explicit SaildProcess(std::string memory, std::vector<std::string> extra = {}, std::string clock = "stepped")
      : memory_(std::move(memory)), extra_(std::move(extra)), clock_(std::move(clock)) {}
  ~SaildProcess() {
    if (pid_ > 0) Kill();
  }
  SaildProcess(const SaildProcess&) = delete;
  SaildProcess& operator=(const SaildProcess&) = delete;

  // Starts saild and waits until its socket accepts (true) or it exited
  // (false; exit_status() says how).
  bool Start() {
    std::vector<std::string> args = {SaildPath(), "--memory", memory_, "--clock", clock_};
    args.insert(args.end(), extra_.begin(), extra_.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int log_fd = ::open(log_path().c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0600);
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(log_fd, 2);
      ::execv(argv[0], argv.data());
      ::_exit(127);
    }
    ::close(log_fd);
    for (;;) {
      if (SocketAccepts(socket())) return true;
      int st = 0;
      if (::waitpid(pid_, &st, WNOHANG) == pid_) {
        pid_ = -1;
        exit_status_ = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
        return false;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
  }
  void Kill() {
    if (pid_ <= 0) return;
    ::kill(pid_, SIGKILL);
    int st;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
  }
  int Terminate() {
    ::kill(pid_, SIGTERM);
    int st = 0;
    ::waitpid(pid_, &st, 0);
    pid_ = -1;
    return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  }
  int pid() const { return pid_; }
  int exit_status() const { return exit_status_; }
  const std::string& memory() const { return memory_; }
  std::string socket() const { return memory_ + "/saild.sock"; }
  std::string log_path() const { return memory_ + ".log"; }
  std::string log() const {
    std::ifstream f(log_path());
    std::stringstream ss;
    ss << f.rdbuf();
    return ss.str();
  }

 private:
  std::string memory_;
  std::vector<std::string> extra_;
  std::string clock_;
  pid_t pid_ = -1;
  int exit_status_ = 0;
};

}  // namespace sail::testing

#endif  // SAIL_TESTS_INTEGRATION_SAILD_PROCESS_H_
