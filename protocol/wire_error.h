// The wire error model of the sail protocol, and THE one place where a lower
// layer's sail::Status becomes a wire error (ToWireError).
//
// Every error reply carries {"code": <name>, "message": <text>}. The names are
// part of the protocol (docs/protocol.md, "Error codes"): never rename one.
//
// Thread-safety: pure functions and values.
#ifndef SAIL_PROTOCOL_WIRE_ERROR_H_
#define SAIL_PROTOCOL_WIRE_ERROR_H_

#include <optional>
#include <string>
#include <string_view>

#include "util/status.h"

namespace sail::protocol {

enum class WireCode : int {
  kBadFrame = 1,        // framing violated (oversized, empty header); connection closed
  kBadJson = 2,         // header is not valid JSON (or nested too deeply)
  kBadRequest = 3,      // JSON valid but not a request object (no "cmd", bad "seq"...)
  kUnknownCommand = 4,  // "cmd" names no command in the table
  kBadArgument = 5,     // missing/unknown argument, wrong type, payload mismatch, bad audio
  kOutOfRange = 6,      // a value outside its documented range (action > K, ...)
  kUnsupported = 7,     // valid request this daemon cannot serve (rate, snapshot storage)
  kNotFound = 8,        // a named object does not exist
  kFailedPrecondition = 9,  // not in a state to do this
  kCorruption = 10,     // stored data failed a check
  kIOError = 11,        // the OS refused an operation
  kNoSpace = 12,        // disk full
  kBusy = 13,           // a queue or backlog cap was reached; retry later
  kUnauthorized = 14,   // TCP session without the right token; connection closed
  kShuttingDown = 15,   // the daemon is stopping; the request was not applied
  kTimeout = 16,        // the session was idle too long; connection closed
  kInternal = 17,       // a bug
};

struct WireError {
  WireCode code = WireCode::kInternal;
  std::string message;
};

// "bad_argument", "out_of_range", ...
std::string_view WireCodeName(WireCode code) noexcept;
std::optional<WireCode> WireCodeFromName(std::string_view name) noexcept;

// THE mapping sail::Status -> wire error (MPD's ToAck). REQUIRES: !status.ok().
// kInvalidArgument -> bad_argument, kNotFound -> not_found, kCorruption ->
// corruption, kIOError -> io_error, kNoSpace -> no_space, kUnsupported ->
// unsupported, kFailedPrecondition -> failed_precondition, kOutOfRange ->
// out_of_range, kInternal (and anything else) -> internal. The message is kept.
WireError ToWireError(const Status& status);

}  // namespace sail::protocol

#endif  // SAIL_PROTOCOL_WIRE_ERROR_H_
