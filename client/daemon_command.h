// Helpers shared by sailctl's daemon commands (cmd_status.cc, cmd_say.cc ...):
// connect, run one request, report errors the contract's way (one stderr line,
// non-zero exit).
#ifndef SAIL_CLIENT_DAEMON_COMMAND_H_
#define SAIL_CLIENT_DAEMON_COMMAND_H_

#include <functional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "client/command.h"
#include "client/connection.h"

namespace sail::client {

// Connects (ctx.socket / $SAIL_SOCKET) and runs fn; transport errors become
// "sailctl: NAME: ..." and kExitError.
int WithConnection(const Context& ctx, std::string_view name, const std::function<int(Connection&)>& fn);
// Calls cmd and, on success, hands the reply to on_ok; an error reply prints
// "sailctl: NAME: code: message" and returns kExitError.
int CallAndReport(Connection& c, std::string_view name, std::string_view cmd, const nlohmann::json& args,
                  const std::function<int(const protocol::Reply&)>& on_ok, std::string_view payload = {});
// Writes bytes to path atomically (path.tmp + rename).
Status WriteFileAtomic(const std::string& path, std::string_view bytes);
// Prints one JSON object on stdout (compact) followed by a newline.
int PrintJson(const nlohmann::json& j);

}  // namespace sail::client

#endif  // SAIL_CLIENT_DAEMON_COMMAND_H_
