// sailctl status [--json]: the daemon's tick, clock, trees, timing and memory
// (contract fields: tick, clock, frozen, state_hash, trees, step_us,
// deadline_misses, memory_bytes, head).
#include <cstdio>
#include <memory>

#include "client/daemon_command.h"

namespace sail::client {

void RegisterStatusCommand(CLI::App& app, Context& ctx) {
  auto json_out = std::make_shared<bool>(false);
  CLI::App* cmd = app.add_subcommand("status", "the daemon's state: tick, trees, timing, memory");
  cmd->add_flag("--json", *json_out, "one JSON object");
  cmd->callback([&ctx, json_out] {
    ctx.exit_code = WithConnection(ctx, "status", [&](Connection& c) {
      return CallAndReport(c, "status", "status", nlohmann::json::object(), [&](const protocol::Reply& r) {
        const auto& s = r.result;
        if (*json_out) return PrintJson(s);
        std::printf("tick            %s\n", s["tick"].dump().c_str());
        std::printf("clock           %s\n", s.value("clock", "?").c_str());
        std::printf("frozen          %s\n", s["frozen"].dump().c_str());
        std::printf("state_hash      %s\n", s.value("state_hash", "?").c_str());
        for (const auto& t : s["trees"]) {
          std::printf("tree %-10s prototypes %s nodes %s depth %s\n", t.value("name", "?").c_str(),
                      t["prototypes"].dump().c_str(), t["nodes"].dump().c_str(), t["depth"].dump().c_str());
        }
        const auto& st = s["step_us"];
        std::printf("step_us         p50 %s  p99 %s  max %s\n", st["p50"].dump().c_str(), st["p99"].dump().c_str(),
                    st["max"].dump().c_str());
        std::printf("deadline_misses %s\n", s["deadline_misses"].dump().c_str());
        std::printf("memory_bytes    %s\n", s["memory_bytes"].dump().c_str());
        std::printf("head            %s\n", s["head"].dump().c_str());
        std::printf("clients         %s\n", s["clients"].dump().c_str());
        return std::fflush(stdout) == 0 ? kExitOk : Fail("cannot write to stdout");
      });
    });
  });
}

}  // namespace sail::client
