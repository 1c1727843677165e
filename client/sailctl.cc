// sailctl: the command-line client of saild, and local tools (features, corpus).
#include <cstdio>
#include <cstdlib>
#include <algorithm>
#include <exception>
#include <string>
#include <vector>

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

namespace {

CLI::App* FindSubcommand(CLI::App* parent, const std::string& name) {
  const auto subs = parent->get_subcommands([&](CLI::App* s) { return s->check_name(name); });
  return subs.empty() ? nullptr : subs.front();
}

// The contract's global `--json` ("where output is data"): `sailctl --json
// status` means `sailctl status --json`. A --json before the command is moved
// to just after the command's (possibly nested) name, so the command's own
// flag takes it, and a command whose output is not data refuses it as an
// unexpected argument.
std::vector<std::string> HoistGlobalJson(CLI::App& app, int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  size_t i = 0;
  bool json = false;
  while (i < args.size()) {
    if (args[i] == "--socket") {
      i += 2;
    } else if (args[i] == "--json") {
      json = true;
      args.erase(args.begin() + static_cast<std::ptrdiff_t>(i));
    } else if (!args[i].empty() && args[i][0] == '-') {
      ++i;
    } else {
      break;
    }
  }
  if (!json) return args;
  CLI::App* cmd = i < args.size() ? FindSubcommand(&app, args[i]) : nullptr;
  if (cmd == nullptr) {
    args.insert(args.begin() + static_cast<std::ptrdiff_t>(std::min(i, args.size())), "--json");
    return args;  // the parse reports the missing or unknown command
  }
  ++i;
  while (i < args.size()) {
    CLI::App* sub = FindSubcommand(cmd, args[i]);
    if (sub == nullptr) break;
    cmd = sub;
    ++i;
  }
  args.insert(args.begin() + static_cast<std::ptrdiff_t>(i), "--json");
  return args;
}

}  // namespace
}  // namespace sail::client

int main(int argc, char** argv) {
  using namespace sail::client;
  CLI::App app{"sailctl: talk to saild, the sail developmental agent daemon", "sailctl"};
  app.require_subcommand(1);
  // Usage errors too are one line on stderr (contract), prefixed like Fail's;
  // CLI11's default adds a second line. Subcommands inherit the formatter.
  app.failure_message([](const CLI::App*, const CLI::Error& e) {
    return "sailctl: " + std::string(e.what()) + " (see --help)\n";
  });
  Context ctx;
  if (const char* env = std::getenv("SAIL_SOCKET")) ctx.socket = env;
  app.add_option("--socket", ctx.socket, "saild socket path (default $SAIL_SOCKET)");
  // Documented here for --help; main moves it after the command (HoistGlobalJson).
  bool json_hoisted = false;
  app.add_flag("--json", json_hoisted, "before the command: as the command's own --json (commands whose output is data)");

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

  std::vector<std::string> args = HoistGlobalJson(app, argc, argv);
  try {
    std::reverse(args.begin(), args.end());  // CLI11 takes a vector last argument first
    app.parse(args);
  } catch (const CLI::ParseError& e) {
    // An unknown command name is left over as an extra argument, and CLI11
    // reports only that a command is missing: name the word instead.
    if (e.get_exit_code() != 0 && app.get_subcommands().empty() && !app.remaining().empty()) {
      const std::string word = app.remaining().front();  // remaining() returns a copy
      std::fprintf(stderr, "sailctl: unknown %s '%s' (see --help)\n", word.rfind('-', 0) == 0 ? "option" : "command",
                   word.c_str());
      return kExitUsage;
    }
    return app.exit(e) == 0 ? kExitOk : kExitUsage;
  } catch (const std::exception& e) {
    return Fail(e.what());
  }
  return ctx.exit_code;
}
