// sailctl: the command-line client of saild, and local tools (features, corpus).
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "client/command.h"

namespace sail::client {

int Fail(const std::string& message) {
  // The contract's "one line on stderr": a message from a lower layer may carry
  // newlines (libsndfile, the daemon's error text), so they are flattened here.
  std::string line = message;
  for (char& c : line) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  std::fprintf(stderr, "sailctl: %s\n", line.c_str());
  return kExitError;
}

}  // namespace sail::client

int main(int argc, char** argv) {
  using namespace sail::client;
  CLI::App app{"sailctl: talk to saild, the sail developmental agent daemon"};
  app.require_subcommand(1);
  // Usage errors too are one line on stderr (contract), prefixed like Fail's;
  // CLI11's default adds a second line. Subcommands inherit the formatter.
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return "sailctl: " + std::string(e.what()) + " (see --help)\n";
  });
  Context ctx;
  if (const char* env = std::getenv("SAIL_SOCKET")) ctx.socket = env;
  app.add_option("--socket", ctx.socket, "saild socket path (default $SAIL_SOCKET)");

  // The command table: one line per command file.
  RegisterFeaturesCommand(app, ctx);
  RegisterCorpusCommand(app, ctx);
  RegisterStatusCommand(app, ctx);
  RegisterSayCommand(app, ctx);
  RegisterSilenceCommand(app, ctx);
  RegisterImposeCommand(app, ctx);
  RegisterRewardCommand(app, ctx);
  RegisterFreezeCommands(app, ctx);
  RegisterWatchCommand(app, ctx);
  RegisterPlotCommand(app, ctx);
  RegisterArmCommand(app, ctx);
  RegisterSnapshotCommand(app, ctx);
  RegisterTeachCommand(app, ctx);

  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // An unknown command name is left over as an extra argument, and CLI11
    // reports only that a command is missing: name the word instead.
    if (app.get_subcommands().empty() && !app.remaining().empty()) {
      std::fprintf(stderr, "sailctl: unknown command '%s' (see --help)\n", app.remaining().front().c_str());
      return kExitUsage;
    }
    return app.exit(e) == 0 ? kExitOk : kExitUsage;
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  return ctx.exit_code;
}
