// sailctl snapshot create [--label L] | list [--json] | show ID [--json] |
// rollback ID [--json] | verify [ID] [--json]: the wire side of the snapshot commands. The
// requests are sent as snapshot.create / .list / .show / .rollback / .verify
// (docs/protocol.md). verify exits 3 (kExitCorrupt) on corruption.
#include <cstdio>
#include <memory>

#include "client/daemon_command.h"

namespace sail::client {
namespace {

struct SnapArgs {
  std::string label;
  std::string id;
  bool json = false;
};

int Run(const Context& ctx, const std::string& sub, nlohmann::json args, const SnapArgs& a) {
  const std::string name = "snapshot " + sub;
  return WithConnection(ctx, name, [&](Connection& c) {
    auto r = c.Call("snapshot." + sub, args);
    if (!r.ok()) return Fail(name + ": " + r.status().message());
    if (!r->ok) {
      Fail(name + ": " + DescribeError(r->error));
      return sub == "verify" && r->error.code == protocol::WireCode::kCorruption ? kExitCorrupt : kExitError;
    }
    if (a.json || sub == "list" || sub == "show") return PrintJson(r->result);
    if (sub == "create") {
      std::printf("%s\n", r->result.value("id", std::string()).c_str());
      return kExitOk;
    }
    std::printf("%s: %s\n", name.c_str(), r->result.dump().c_str());
    return kExitOk;
  });
}

}  // namespace

void RegisterSnapshotCommand(CLI::App& app, Context& ctx) {
  CLI::App* snap = app.add_subcommand("snapshot", "snapshots of the learned state");
  snap->require_subcommand(1);
  auto a = std::make_shared<SnapArgs>();
  CLI::App* create = snap->add_subcommand("create", "snapshot the state now (prints the id)");
  create->add_option("--label", a->label, "label");
  create->add_flag("--json", a->json, "print the whole reply (capture/commit times, bytes written) as JSON");
  create->callback([&ctx, a] {
    nlohmann::json args = nlohmann::json::object();
    if (!a->label.empty()) args["label"] = a->label;
    ctx.exit_code = Run(ctx, "create", args, *a);
  });
  CLI::App* list = snap->add_subcommand("list", "list snapshots");
  list->add_flag("--json", a->json, "JSON");
  list->callback([&ctx, a] { ctx.exit_code = Run(ctx, "list", nlohmann::json::object(), *a); });
  CLI::App* show = snap->add_subcommand("show", "a snapshot's trees");
  show->add_option("ID", a->id, "snapshot id")->required();
  show->add_flag("--json", a->json, "JSON");
  show->callback([&ctx, a] { ctx.exit_code = Run(ctx, "show", {{"snapshot", a->id}}, *a); });
  CLI::App* rollback = snap->add_subcommand("rollback", "roll the state back to a snapshot");
  rollback->add_option("ID", a->id, "snapshot id")->required();
  rollback->add_flag("--json", a->json, "print the reply as one JSON object");
  rollback->callback([&ctx, a] { ctx.exit_code = Run(ctx, "rollback", {{"snapshot", a->id}}, *a); });
  CLI::App* verify = snap->add_subcommand("verify", "verify snapshot checksums (non-zero exit on corruption)");
  verify->add_option("ID", a->id, "snapshot id (default: all)");
  verify->add_flag("--json", a->json, "print the report as one JSON object");
  verify->callback([&ctx, a] {
    nlohmann::json args = nlohmann::json::object();
    if (!a->id.empty()) args["snapshot"] = a->id;
    ctx.exit_code = Run(ctx, "verify", args, *a);
  });
}

}  // namespace sail::client
