// The command table of the sail protocol: every command's name, arguments
// (name, type, required, range), payload rule and flags. It is the single
// source the daemon dispatches on, the client builds requests from, and
// docs/protocol.md documents (MPD's AllCommands.cxx).
//
// The table is sorted by name (checked by CommandTableIsSorted(), asserted at
// daemon start and in tests); lookup is a binary search.
//
// Thread-safety: immutable, constexpr data; pure functions.
#ifndef SAIL_PROTOCOL_COMMANDS_H_
#define SAIL_PROTOCOL_COMMANDS_H_

#include <cstdint>
#include <optional>
#include <span>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/wire_error.h"

namespace sail::protocol {

enum class ArgType { kInt, kNumber, kString, kBool };

struct ArgSpec {
  std::string_view name;
  ArgType type;
  bool required;
  double min;  // numbers: inclusive range; strings: length range
  double max;
  std::string_view help;
};

enum class Payload { kNone, kRequired };

struct CommandSpec {
  std::string_view name;
  std::span<const ArgSpec> args;
  Payload payload;
  // A learning input: takes the idempotency key "id", and its effects enter
  // the tick loop's ordered input queue.
  bool learning;
  std::string_view help;
};

// Idempotency keys: 1..128 bytes.
inline constexpr size_t kMaxIdempotencyKey = 128;
// Effector count bounds (contract: K in [1, 16]).
inline constexpr int kMaxEffectors = 16;

std::span<const CommandSpec> CommandTable() noexcept;
bool CommandTableIsSorted() noexcept;
// nullptr when no command has that name.
const CommandSpec* FindCommand(std::string_view name) noexcept;

// Checks args (a JSON object) and the payload presence against spec: unknown
// arguments, missing required ones, types, ranges. Returns the first problem
// as a bad_argument / out_of_range error naming the argument.
std::optional<WireError> ValidateArgs(const CommandSpec& spec, const nlohmann::json& args,
                                      bool has_payload);

}  // namespace sail::protocol

#endif  // SAIL_PROTOCOL_COMMANDS_H_
