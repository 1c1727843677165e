// bench/daemon: realtime_grid_bench — saild in realtime mode with no client for
// SECONDS (default 60): do ticks stay on the 18.14 ms grid? (issue 5, item 6)
//
//   realtime_grid_bench [--seconds S] [--saild PATH]
//
// Starts the real saild (realtime clock, fresh memory dir), sleeps S seconds
// without connecting, then connects once and reads status: the tick count vs
// the wall clock's grid, each tick's start lateness (p50/p99/max over the last
// 4096 ticks = the whole run for S <= 74), deadline misses and step times, and
// where the misses came from (status realtime.miss_causes, recent_misses).
// Prints one JSON object and a table. Figures are recorded in docs/daemon.md.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include "client/connection.h"

int main(int argc, char** argv) {
  double seconds = 60;
  std::string saild;
  if (const char* b = std::getenv("SAIL_BINARY_DIR")) saild = std::string(b) + "/daemon/saild";
  for (int i = 1; i + 1 < argc; i += 2) {
    if (!std::strcmp(argv[i], "--seconds")) seconds = std::atof(argv[i + 1]);
    if (!std::strcmp(argv[i], "--saild")) saild = argv[i + 1];
  }
  if (saild.empty()) {
    // Next to this binary: build/<cfg>/bench/daemon/ -> build/<cfg>/daemon/saild
    std::string self(argv[0]);
    saild = self.substr(0, self.rfind('/') + 1) + "../../daemon/saild";
  }
  char tmpl[] = "/tmp/sail-bench-XXXXXX";
  if (!::mkdtemp(tmpl)) return 1;
  const std::string dir = tmpl, mem = dir + "/mem", sock = mem + "/saild.sock";
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execl(saild.c_str(), saild.c_str(), "--memory", mem.c_str(), "--clock", "realtime", "--log-level", "warn",
            static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  const auto t0 = std::chrono::steady_clock::now();
  // Wait for the socket without connecting (a connect would be a client).
  while (::access(sock.c_str(), F_OK) != 0) {
    int st;
    if (::waitpid(pid, &st, WNOHANG) == pid) {
      std::fprintf(stderr, "realtime_grid_bench: saild (%s) exited\n", saild.c_str());
      return 1;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::this_thread::sleep_until(t0 + std::chrono::duration<double>(seconds));
  auto conn = sail::client::Connection::Open(sock);
  if (!conn.ok()) {
    std::fprintf(stderr, "realtime_grid_bench: %s\n", conn.status().ToString().c_str());
    return 1;
  }
  auto r = (*conn)->Call("status");
  ::kill(pid, SIGTERM);
  int st = 0;
  ::waitpid(pid, &st, 0);
  std::string rm = "rm -rf '" + dir + "'";
  if (std::system(rm.c_str()) != 0) std::fprintf(stderr, "could not remove %s\n", dir.c_str());
  if (!r.ok() || !r->ok) {
    std::fprintf(stderr, "realtime_grid_bench: status failed\n");
    return 1;
  }
  const auto& s = r->result;
  const auto& rt = s["realtime"];
  nlohmann::json out = {
      {"seconds", seconds},
      {"ticks", s["tick"]},
      {"expected_ticks", rt["expected_ticks"]},
      {"grid_ticks", rt["grid_ticks"]},
      {"drift_ticks", rt["drift_ticks"]},
      {"lateness_us", rt["lateness_us"]},
      {"max_lateness_ticks", rt["lateness_us"]["max"].get<double>() / (200.0 / 11025 * 1e6)},
      {"deadline_misses", s["deadline_misses"]},
      {"ticks_skipped", rt["ticks_skipped"]},
      {"step_us", s["step_us"]},
      {"wake_us", rt.value("wake_us", nlohmann::json())},
      {"between_ticks_us", rt.value("between_ticks_us", nlohmann::json())},
      {"miss_causes", rt.value("miss_causes", nlohmann::json())},
      {"recent_misses", rt.value("recent_misses", nlohmann::json())},
      {"exit_status", WIFEXITED(st) ? WEXITSTATUS(st) : -1},
  };
  std::printf("%s\n", out.dump().c_str());
  std::printf("realtime grid, %.0f s, no client\n", seconds);
  std::printf("  ticks %s (grid expects %.2f at the status instant; drift %+.3f ticks)\n", s["tick"].dump().c_str(),
              rt["expected_ticks"].get<double>(), rt["drift_ticks"].get<double>());
  std::printf("  tick start lateness us: p50 %s  p99 %s  max %s  (= %.3f ticks)\n",
              rt["lateness_us"]["p50"].dump().c_str(), rt["lateness_us"]["p99"].dump().c_str(),
              rt["lateness_us"]["max"].dump().c_str(), out["max_lateness_ticks"].get<double>());
  std::printf("  deadline misses %s, skipped %s; step us p50 %s p99 %s max %s; saild exit %d\n",
              s["deadline_misses"].dump().c_str(), rt["ticks_skipped"].dump().c_str(), s["step_us"]["p50"].dump().c_str(),
              s["step_us"]["p99"].dump().c_str(), s["step_us"]["max"].dump().c_str(), out["exit_status"].get<int>());
  std::printf("  wake-up lateness us: %s; miss causes: %s\n", out["wake_us"].dump().c_str(),
              out["miss_causes"].dump().c_str());
  return 0;
}
