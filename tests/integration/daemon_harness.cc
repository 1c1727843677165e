#include "tests/integration/daemon_harness.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

extern "C" char** environ;

namespace sail::testing {

std::string BinaryDir() {
  const char* b = std::getenv("SAIL_BINARY_DIR");
  return b ? b : ".";
}
std::string SaildPath() { return BinaryDir() + "/daemon/saild"; }
std::string SailctlPath() { return BinaryDir() + "/client/sailctl"; }

std::string MakeTempDir() {
  const char* t = std::getenv("TMPDIR");
  std::string tmpl = std::string(t && *t ? t : "/tmp") + "/sail-it-XXXXXX";
  if (!::mkdtemp(tmpl.data())) return {};
  return tmpl;
}

namespace {

bool CanConnect(const std::string& path) {
  const int fd = ::socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un a{};
  a.sun_family = AF_UNIX;
  std::strncpy(a.sun_path, path.c_str(), sizeof a.sun_path - 1);
  const bool ok = ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  ::close(fd);
  return ok;
}

std::string ReadAll(int fd) {
  std::string s;
  char buf[65536];
  for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) > 0;) s.append(buf, static_cast<size_t>(n));
  return s;
}

}  // namespace

namespace {

std::vector<std::string> KnobArgs(std::vector<std::string> args) {
  // Exploration knob: SAIL_SAILD_ABLATE=ihdr (for example) starts every test
  // daemon with --ablate ihdr, to compare the learning with the brute force.
  if (const char* a = std::getenv("SAIL_SAILD_ABLATE")) args.insert(args.end(), {"--ablate", a});
  // SAIL_SAILD_PARAMS="value.theta=0.1,value.epsilon=2": one --param per entry.
  if (const char* p = std::getenv("SAIL_SAILD_PARAMS")) {
    const std::string all = p;
    for (size_t b = 0; b < all.size();) {
      size_t e = all.find(',', b);
      if (e == std::string::npos) e = all.size();
      if (e > b) args.insert(args.end(), {"--param", all.substr(b, e - b)});
      b = e + 1;
    }
  }
  return args;
}

}  // namespace

SaildProcess::SaildProcess(std::string memory, std::vector<std::string> extra, std::string clock)
    : memory_(std::move(memory)), extra_(std::move(extra)), clock_(std::move(clock)) {}

SaildProcess::~SaildProcess() { Kill(); }

bool SaildProcess::Start() {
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
  // Wait for the socket; give up only if the process is gone.
  for (;;) {
    if (CanConnect(socket())) return true;
    int st = 0;
    if (::waitpid(pid_, &st, WNOHANG) == pid_) {
      pid_ = -1;
      exit_status_ = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
      return false;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

void SaildProcess::Kill() {
  if (pid_ <= 0) return;
  ::kill(pid_, SIGKILL);
  int st = 0;
  ::waitpid(pid_, &st, 0);
  pid_ = -1;
}

int SaildProcess::Terminate() {
  if (pid_ <= 0) return -1;
  ::kill(pid_, SIGTERM);
  int st = 0;
  ::waitpid(pid_, &st, 0);
  pid_ = -1;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

std::string SaildProcess::log() const {
  std::ifstream f(log_path());
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

Daemon::Daemon(const std::string& clock, std::vector<std::string> extra)
    : dir_(MakeTempDir()), proc_(dir_ + "/mem", KnobArgs(std::move(extra)), clock) {
  proc_.Start();
}

Daemon::~Daemon() {
  proc_.Terminate();
  if (!dir_.empty() && std::getenv("SAIL_KEEP_TEST_DIRS") == nullptr) {
    std::string cmd = "rm -rf '" + dir_ + "'";
    if (std::system(cmd.c_str()) != 0) {
      // Best effort.
    }
  }
}

RunResult Sailctl(const std::string& socket, const std::vector<std::string>& args,
                  const std::vector<std::string>& env) {
  // Everything the child needs is built before fork(): tests fork while other
  // threads run, so the child may only call async-signal-safe functions.
  std::vector<std::string> all = {SailctlPath()};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_strings;
  for (char** e = environ; *e; ++e) {
    const std::string kv(*e);
    if (kv.rfind("SAIL_SOCKET=", 0) == 0) continue;
    bool overridden = false;
    for (const auto& o : env) overridden |= kv.substr(0, kv.find('=') + 1) == o.substr(0, o.find('=') + 1);
    if (!overridden) env_strings.push_back(kv);
  }
  env_strings.push_back("SAIL_SOCKET=" + socket);
  env_strings.insert(env_strings.end(), env.begin(), env.end());
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);

  int out[2], err[2];
  RunResult r;
  if (::pipe2(out, O_CLOEXEC) != 0 || ::pipe2(err, O_CLOEXEC) != 0) return r;
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(out[1], 1);
    ::dup2(err[1], 2);
    ::execve(argv[0], argv.data(), envp.data());
    ::_exit(127);
  }
  ::close(out[1]);
  ::close(err[1]);
  std::string e_text;
  std::thread te([&] { e_text = ReadAll(err[0]); });
  r.out = ReadAll(out[0]);
  te.join();
  r.err = e_text;
  ::close(out[0]);
  ::close(err[0]);
  int st = 0;
  ::waitpid(pid, &st, 0);
  r.exit_code = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return r;
}

nlohmann::json Status(const std::string& socket) {
  const RunResult r = Sailctl(socket, {"status", "--json"});
  if (r.exit_code != 0) return nlohmann::json::object();
  auto j = nlohmann::json::parse(r.out, nullptr, false);
  return j.is_discarded() ? nlohmann::json::object() : j;
}

}  // namespace sail::testing
