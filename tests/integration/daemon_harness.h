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

class Daemon {
 public:
  // Starts `saild --memory DIR/mem --clock CLOCK extra...` and waits until its
  // socket accepts connections (or the process died: then ok() is false).
  explicit Daemon(const std::string& clock = "stepped", std::vector<std::string> extra = {});
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  bool ok() const { return pid_ > 0 && ready_; }
  const std::string& dir() const { return dir_; }
  std::string memory() const { return dir_ + "/mem"; }
  std::string socket() const { return dir_ + "/mem/saild.sock"; }
  std::string log() const;  // saild's stderr so far
  // SIGTERM, wait; returns the exit status (or -1 if killed by a signal).
  int Terminate();
  int pid() const { return pid_; }

 private:
  std::string dir_;
  int pid_ = -1;
  bool ready_ = false;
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
