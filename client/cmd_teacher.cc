// The teacher's small inputs: silence, impose, reward, freeze, unfreeze. Each
// is one request; each takes --id KEY (idempotency) and --json.
#include <cstdio>
#include <memory>

#include "client/daemon_command.h"

namespace sail::client {
namespace {

struct Common {
  std::string id;
  bool json = false;
};

void AddCommon(CLI::App* cmd, Common& c) {
  cmd->add_option("--id", c.id, "idempotency key: a re-sent key is acknowledged, not applied twice");
  cmd->add_flag("--json", c.json, "print the reply as JSON");
}

int Simple(const Context& ctx, const char* name, nlohmann::json args, const Common& c) {
  if (!c.id.empty()) args["id"] = c.id;
  return WithConnection(ctx, name, [&](Connection& conn) {
    return CallAndReport(conn, name, name, args, [&](const protocol::Reply& r) {
      if (c.json) return PrintJson(r.result);
      std::printf("%s: %s\n", name, r.result.dump().c_str());
      return kExitOk;
    });
  });
}

}  // namespace

void RegisterSilenceCommand(CLI::App& app, Context& ctx) {
  auto c = std::make_shared<Common>();
  auto seconds = std::make_shared<double>(0);
  CLI::App* cmd = app.add_subcommand("silence", "send SECONDS of silence (advances time in stepped mode)");
  cmd->add_option("SECONDS", *seconds, "seconds")->required()->check(CLI::Range(0.0, 86400.0));
  AddCommon(cmd, *c);
  cmd->callback([&ctx, c, seconds] { ctx.exit_code = Simple(ctx, "silence", {{"seconds", *seconds}}, *c); });
}

void RegisterImposeCommand(CLI::App& app, Context& ctx) {
  auto c = std::make_shared<Common>();
  auto action = std::make_shared<int>(0);
  auto ticks = std::make_shared<int>(1);
  CLI::App* cmd = app.add_subcommand("impose", "the teacher holds the arm: ACTION for N ticks");
  cmd->add_option("ACTION", *action, "1..K (0 releases)")->required();
  cmd->add_option("--ticks", *ticks, "ticks to hold it (default 1)");
  AddCommon(cmd, *c);
  cmd->callback([&ctx, c, action, ticks] {
    ctx.exit_code = Simple(ctx, "impose", {{"action", *action}, {"ticks", *ticks}}, *c);
  });
}

void RegisterRewardCommand(CLI::App& app, Context& ctx) {
  auto c = std::make_shared<Common>();
  auto value = std::make_shared<std::string>();
  CLI::App* cmd = app.add_subcommand("reward", "press the reward sensor: +1 or -1");
  cmd->add_option("VALUE", *value, "+1 | -1")->required();
  AddCommon(cmd, *c);
  cmd->callback([&ctx, c, value] {
    int v;
    if (*value == "+1" || *value == "1") {
      v = 1;
    } else if (*value == "-1") {
      v = -1;
    } else {
      ctx.exit_code = Fail("reward: VALUE must be +1 or -1, got '" + *value + "'");
      return;
    }
    ctx.exit_code = Simple(ctx, "reward", {{"value", v}}, *c);
  });
}

void RegisterFreezeCommands(CLI::App& app, Context& ctx) {
  for (const char* name : {"freeze", "unfreeze"}) {
    auto c = std::make_shared<Common>();
    CLI::App* cmd = app.add_subcommand(name, std::string(name) == "freeze"
                                                 ? "test mode: learning stops, behaviour continues"
                                                 : "leave test mode: learning resumes");
    AddCommon(cmd, *c);
    cmd->callback([&ctx, c, name] { ctx.exit_code = Simple(ctx, name, nlohmann::json::object(), *c); });
  }
}

}  // namespace sail::client
