// sailctl watch [--json] [--count N]: live per-tick telemetry. One line per
// tick: executed action, R-tree and P-tree actions and confidences, attention,
// audio energy (JSON lines with --json). Runs until interrupted, the daemon
// stops, or N ticks were shown.
#include <cstdio>
#include <memory>

#include "client/daemon_command.h"

namespace sail::client {
namespace {

struct WatchArgs {
  bool json = false;
  long long count = 0;
};

int RunWatch(const Context& ctx, const WatchArgs& a) {
  return WithConnection(ctx, "watch", [&](Connection& c) {
    auto r = c.Call("watch");
    if (!r.ok()) return Fail("watch: " + r.status().message());
    if (!r->ok) return Fail("watch: " + DescribeError(r->error));
    if (!a.json) {
      std::printf("%10s %4s %4s %10s %4s %10s %9s %10s %4s %3s\n", "tick", "exec", "R", "R_conf", "P", "P_conf",
                  "attention", "energy", "imp", "rw");
    }
    for (long long shown = 0; a.count <= 0 || shown < a.count;) {
      auto ev = c.Receive();
      if (!ev.ok()) return shown > 0 ? kExitOk : Fail("watch: " + ev.status().message());
      if (!ev->is_event || ev->event != "tick") continue;
      const auto& d = ev->result;
      if (a.json) {
        if (PrintJson(d) != kExitOk) return kExitError;
      } else {
        auto num = [&](const char* k) { return d.contains(k) && d[k].is_number() ? d[k].get<double>() : 0.0; };
        std::printf("%10lld %4d %4d %10.4g %4d %10.4g %9s %10.4g %4d %3d\n", static_cast<long long>(num("tick")),
                    static_cast<int>(num("executed_action")), static_cast<int>(num("r_action")), num("r_confidence"),
                    static_cast<int>(num("p_action")), num("p_confidence"),
                    d.value("attention", std::string("?")).c_str(), num("energy"),
                    static_cast<int>(num("imposed_action")), static_cast<int>(num("reward")));
        if (std::fflush(stdout) != 0) return kExitError;
      }
      ++shown;
    }
    return kExitOk;
  });
}

}  // namespace

void RegisterWatchCommand(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<WatchArgs>();
  CLI::App* cmd = app.add_subcommand("watch", "live per-tick telemetry");
  cmd->add_flag("--json", a->json, "JSON lines");
  cmd->add_option("--count", a->count, "stop after N ticks (default: run until interrupted)");
  cmd->callback([&ctx, a] { ctx.exit_code = RunWatch(ctx, *a); });
}

}  // namespace sail::client
