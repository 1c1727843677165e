// The daemon's command handlers: one per entry of the protocol's command table
// (protocol/commands.h), all with the signature
//   void Handle<Name>(Server&, Session&, protocol::Request&, uint64_t slot)
// A handler fills its reply slot now or later (from a tick-loop completion or
// the background pool). Every failure reply is a protocol::WireError; lower
// layers' Status values become wire errors only through protocol::ToWireError.
//
// Thread-safety: I/O thread only.
#ifndef SAIL_DAEMON_HANDLERS_H_
#define SAIL_DAEMON_HANDLERS_H_

#include <cstdint>

#include <nlohmann/json.hpp>

#include "daemon/telemetry_ring.h"
#include "protocol/message.h"

namespace sail::daemon {

class Server;
class Session;

// Runs the handler of req.spec's command. REQUIRES: req was validated.
void Dispatch(Server& server, Session& session, protocol::Request req, uint64_t slot);
// True when every command of the protocol table has a handler (checked at start).
bool EveryCommandHasAHandler();
// One tick's telemetry as the JSON object of a watch event / telemetry row.
nlohmann::json TelemetryJson(const TelemetryRecord& r);

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_HANDLERS_H_
