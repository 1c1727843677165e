// Messages of the sail protocol (docs/protocol.md): requests, replies, events
// and the greeting, as JSON headers of frames (protocol/frame.h).
//
//   request   {"cmd": NAME, "args": {...}?, "seq": UINT?}        [+ payload]
//   reply     {"ok": true,  "seq": UINT?, "result": {...}}        [+ payload]
//             {"ok": false, "seq": UINT?, "error": {"code", "message"}}
//   event     {"event": NAME, "data": {...}}       (watch stream)
//   greeting  {"greeting": "saild", "protocol": N, ...}  (first frame, daemon -> client)
//
// Thread-safety: pure functions and values.
#ifndef SAIL_PROTOCOL_MESSAGE_H_
#define SAIL_PROTOCOL_MESSAGE_H_

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/commands.h"
#include "protocol/frame.h"
#include "protocol/wire_error.h"

namespace sail::protocol {

#ifndef SAIL_PROTOCOL_VERSION
#error "SAIL_PROTOCOL_VERSION must be defined by the build (top-level CMakeLists.txt)"
#endif
inline constexpr int kProtocolVersion = SAIL_PROTOCOL_VERSION;

// JSON nesting deeper than this is rejected before parsing (bad_json).
inline constexpr int kMaxJsonDepth = 32;

struct Request {
  const CommandSpec* spec = nullptr;  // never null in a parsed request
  nlohmann::json args = nlohmann::json::object();
  std::optional<uint64_t> seq;        // echoed in the reply
  std::string payload;
};

// Parses a JSON text into an object with the depth cap, without exceptions.
// Returns nullopt and sets *error (bad_json) on failure.
std::optional<nlohmann::json> ParseJson(std::string_view text, WireError* error);

// Parses and validates one request frame against the command table. On failure
// returns nullopt, sets *error, and sets *seq if the request carried a valid
// "seq" (so the error reply can echo it).
std::optional<Request> ParseRequest(Frame frame, WireError* error, std::optional<uint64_t>* seq);

// Builds a request frame (client side). args must be an object.
std::string EncodeRequest(std::string_view cmd, const nlohmann::json& args,
                          std::optional<uint64_t> seq = std::nullopt, std::string_view payload = {});

std::string EncodeOk(std::optional<uint64_t> seq, const nlohmann::json& result,
                     std::string_view payload = {});
std::string EncodeError(std::optional<uint64_t> seq, const WireError& error);
std::string EncodeEvent(std::string_view name, const nlohmann::json& data);

struct Greeting {
  int protocol = 0;
  std::string server_version;
  std::string clock;
  int effectors = 0;
  bool auth_required = false;
};
std::string EncodeGreeting(const Greeting& g);
// Parses a greeting frame header; error if it is not one or the version differs.
std::optional<Greeting> ParseGreeting(std::string_view header, WireError* error);

// A reply as the client sees it.
struct Reply {
  bool ok = false;
  std::optional<uint64_t> seq;
  nlohmann::json result = nlohmann::json::object();
  WireError error;
  std::string payload;
  bool is_event = false;     // an event frame, not a reply
  std::string event;         // its name
};
std::optional<Reply> ParseReply(Frame frame, WireError* error);

}  // namespace sail::protocol

#endif  // SAIL_PROTOCOL_MESSAGE_H_
