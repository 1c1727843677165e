// sailctl plot [--last SECONDS] -o FILE.png: a timeline like the paper's Figs.
// 16-20, drawn by the daemon with OpenCV from the telemetry it keeps.
// sailctl arm [--ticks N] -o FILE.png: the gripper tip's recent trajectory
// (Fig. 5(II)).
#include <cstdio>
#include <memory>

#include "client/daemon_command.h"

namespace sail::client {
namespace {

struct PictureArgs {
  double last = 20;
  int ticks = 1100;
  int width = 1400;
  int height = 900;
  std::string out;
  bool json = false;
};

int Fetch(const Context& ctx, const char* name, const nlohmann::json& args, const PictureArgs& a) {
  return WithConnection(ctx, name, [&](Connection& c) {
    return CallAndReport(c, name, name, args, [&](const protocol::Reply& r) {
      if (r.payload.empty()) return Fail(std::string(name) + ": the daemon sent no picture");
      if (Status s = WriteFileAtomic(a.out, r.payload); !s.ok()) return Fail(std::string(name) + ": " + s.message());
      nlohmann::json out = r.result;
      out["file"] = a.out;
      if (a.json) return PrintJson(out);
      std::printf("%s: wrote %s (%zu bytes, %s ticks)\n", name, a.out.c_str(), r.payload.size(),
                  out["ticks"].dump().c_str());
      return kExitOk;
    });
  });
}

}  // namespace

void RegisterPlotCommand(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<PictureArgs>();
  CLI::App* cmd = app.add_subcommand("plot", "timeline picture of recent ticks (Figs. 16-20)");
  cmd->add_option("--last", a->last, "seconds of history (default 20)")->check(CLI::Range(0.01, 86400.0));
  cmd->add_option("--width", a->width, "pixels")->check(CLI::Range(320, 8192));
  cmd->add_option("--height", a->height, "pixels")->check(CLI::Range(240, 8192));
  cmd->add_option("-o,--out", a->out, "output PNG")->required();
  cmd->add_flag("--json", a->json, "print the reply as JSON");
  cmd->callback([&ctx, a] {
    ctx.exit_code = Fetch(ctx, "plot", {{"last", a->last}, {"width", a->width}, {"height", a->height}}, *a);
  });
}

void RegisterArmCommand(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<PictureArgs>();
  CLI::App* cmd = app.add_subcommand("arm", "the arm's recent trajectory (Fig. 5(II))");
  cmd->add_option("--ticks", a->ticks, "recent ticks to draw (default 1100, 20 s)")->check(CLI::Range(1, 1000000));
  cmd->add_option("-o,--out", a->out, "output PNG")->required();
  cmd->add_flag("--json", a->json, "print the reply as JSON");
  cmd->callback([&ctx, a] { ctx.exit_code = Fetch(ctx, "arm", {{"ticks", a->ticks}}, *a); });
}

}  // namespace sail::client
