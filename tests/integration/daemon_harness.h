// Test harness: starts the real saild (from the build tree) in a private
// temporary directory, runs the real sailctl, and stops saild with SIGTERM.
#ifndef SAIL_TESTS_INTEGRATION_DAEMON_HARNESS_H_
#define SAIL_TESTS_INTEGRATION_DAEMON_HARNESS_H_

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace sail::testing {

std::string BinaryDir();
std::string SaildPath();
std::string SailctlPath();
// A fresh private (0700) directory under $TMPDIR or /tmp.
std::string MakeTempDir();

// A restartable real saild on a fixed --memory directory (the storage tests
// restart one many times): Start() waits until the socket accepts, Kill() is
// kill -9, Terminate() is SIGTERM. stderr is appended to MEMORY.log, so a test
// can read what every incarnation said.
class SaildProcess {
 public:
  explicit SaildProcess(std::string memory, std::vector<std::string> extra = {}, std::string clock = "stepped");
  ~SaildProcess();  // kill -9 if still running
  SaildProcess(const SaildProcess&) = delete;
  SaildProcess& operator=(const SaildProcess&) = delete;

  // Starts saild and waits until its socket accepts (true) or it exited
  // (false; exit_status() says how).
  bool Start();
  void Kill();
  // SIGTERM, wait; the exit status (-1 if killed by a signal or not running).
  int Terminate();
  int pid() const { return pid_; }
  int exit_status() const { return exit_status_; }
  const std::string& memory() const { return memory_; }
  std::string socket() const { return memory_ + "/saild.sock"; }
  std::string log_path() const { return memory_ + ".log"; }
  std::string log() const;

 private:
  std::string memory_;
  std::vector<std::string> extra_;
  std::string clock_;
  int pid_ = -1;
  int exit_status_ = 0;
};

// One saild for one test, in a private temporary directory removed at the end
// (SAIL_KEEP_TEST_DIRS keeps it). SAIL_SAILD_ABLATE / SAIL_SAILD_PARAMS add
// --ablate / --param to every such daemon (exploration knobs).
class Daemon {
 public:
  // Starts `saild --memory DIR/mem --clock CLOCK extra...` and waits until its
  // socket accepts connections (or the process died: then ok() is false).
  explicit Daemon(const std::string& clock = "stepped", std::vector<std::string> extra = {});
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  bool ok() const { return proc_.pid() > 0; }
  const std::string& dir() const { return dir_; }
  std::string memory() const { return proc_.memory(); }
  std::string socket() const { return proc_.socket(); }
  std::string log() const { return proc_.log(); }  // saild's stderr so far
  // SIGTERM, wait; returns the exit status (or -1 if killed by a signal).
  int Terminate() { return proc_.Terminate(); }
  int pid() const { return proc_.pid(); }

 private:
  std::string dir_;
  SaildProcess proc_;
};

struct RunResult {
  int exit_code = -1;
  std::string out;
  std::string err;
};
// Runs sailctl with args against `socket` (SAIL_SOCKET), capturing output.
RunResult Sailctl(const std::string& socket, const std::vector<std::string>& args,
                  const std::vector<std::string>& env = {});
// sailctl status --json, parsed (empty object on failure).
nlohmann::json Status(const std::string& socket);

}  // namespace sail::testing

#endif  // SAIL_TESTS_INTEGRATION_DAEMON_HARNESS_H_
