// The sailctl command table. Each command lives in its own file
// (client/cmd_<name>.cc) and registers itself on the CLI11 app through one
// Register* function listed in client/sailctl.cc.
//
// Conventions (contract): data goes to stdout (one JSON object with --json);
// an error is one line on stderr and a non-zero exit code.
#ifndef SAIL_CLIENT_COMMAND_H_
#define SAIL_CLIENT_COMMAND_H_

#include <string>

#include <CLI/CLI.hpp>

namespace sail::client {

// Exit codes of sailctl.
inline constexpr int kExitOk = 0;
inline constexpr int kExitError = 1;     // the request failed (error line on stderr)
inline constexpr int kExitUsage = 2;     // bad command line
inline constexpr int kExitCorrupt = 3;   // snapshot verify found corruption

// Options shared by all commands; owned by main().
struct Context {
  std::string socket;  // --socket, else $SAIL_SOCKET
  int exit_code = kExitOk;
};

// Prints "sailctl: <message>" as one line on stderr (newlines in message are
// flattened) and returns kExitError.
int Fail(const std::string& message);

void RegisterFeaturesCommand(CLI::App& app, Context& ctx);
void RegisterCorpusCommand(CLI::App& app, Context& ctx);
// Daemon commands (talk to saild over the protocol; client/connection.h).
void RegisterStatusCommand(CLI::App& app, Context& ctx);
void RegisterSayCommand(CLI::App& app, Context& ctx);
void RegisterSilenceCommand(CLI::App& app, Context& ctx);
void RegisterImposeCommand(CLI::App& app, Context& ctx);
void RegisterRewardCommand(CLI::App& app, Context& ctx);
void RegisterFreezeCommands(CLI::App& app, Context& ctx);  // freeze, unfreeze
void RegisterWatchCommand(CLI::App& app, Context& ctx);
void RegisterPlotCommand(CLI::App& app, Context& ctx);
void RegisterArmCommand(CLI::App& app, Context& ctx);
void RegisterSnapshotCommand(CLI::App& app, Context& ctx);
void RegisterTeachCommand(CLI::App& app, Context& ctx);  // the AudioTeacher (client/cmd_teach.cc)

}  // namespace sail::client

#endif  // SAIL_CLIENT_COMMAND_H_
