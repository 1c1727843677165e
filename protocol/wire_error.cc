#include "protocol/wire_error.h"

#include <array>
#include <utility>

namespace sail::protocol {
namespace {

constexpr std::array<std::pair<WireCode, std::string_view>, 17> kNames = {{
    {WireCode::kBadFrame, "bad_frame"},
    {WireCode::kBadJson, "bad_json"},
    {WireCode::kBadRequest, "bad_request"},
    {WireCode::kUnknownCommand, "unknown_command"},
    {WireCode::kBadArgument, "bad_argument"},
    {WireCode::kOutOfRange, "out_of_range"},
    {WireCode::kUnsupported, "unsupported"},
    {WireCode::kNotFound, "not_found"},
    {WireCode::kFailedPrecondition, "failed_precondition"},
    {WireCode::kCorruption, "corruption"},
    {WireCode::kIOError, "io_error"},
    {WireCode::kNoSpace, "no_space"},
    {WireCode::kBusy, "busy"},
    {WireCode::kUnauthorized, "unauthorized"},
    {WireCode::kShuttingDown, "shutting_down"},
    {WireCode::kTimeout, "timeout"},
    {WireCode::kInternal, "internal"},
}};

}  // namespace

std::string_view WireCodeName(WireCode code) noexcept {
  for (const auto& [c, name] : kNames) {
    if (c == code) return name;
  }
  return "internal";
}

std::optional<WireCode> WireCodeFromName(std::string_view name) noexcept {
  for (const auto& [c, n] : kNames) {
    if (n == name) return c;
  }
  return std::nullopt;
}

WireError ToWireError(const Status& status) {
  WireCode code = WireCode::kInternal;
  switch (status.code()) {
    case StatusCode::kInvalidArgument: code = WireCode::kBadArgument; break;
    case StatusCode::kNotFound: code = WireCode::kNotFound; break;
    case StatusCode::kCorruption: code = WireCode::kCorruption; break;
    case StatusCode::kIOError: code = WireCode::kIOError; break;
    case StatusCode::kNoSpace: code = WireCode::kNoSpace; break;
    case StatusCode::kUnsupported: code = WireCode::kUnsupported; break;
    case StatusCode::kFailedPrecondition: code = WireCode::kFailedPrecondition; break;
    case StatusCode::kOutOfRange: code = WireCode::kOutOfRange; break;
    case StatusCode::kOk:  // a bug in the caller: OK is not an error
    case StatusCode::kInternal: code = WireCode::kInternal; break;
  }
  return WireError{code, status.message()};
}

}  // namespace sail::protocol
