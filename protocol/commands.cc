#include "protocol/commands.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>

namespace sail::protocol {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr ArgSpec kIdArg{"id", ArgType::kString, false, 1, kMaxIdempotencyKey,
                         "idempotency key: a re-sent key is acknowledged, not applied twice"};

constexpr std::array<ArgSpec, 1> kArmArgs{{
    {"ticks", ArgType::kInt, false, 1, 1'000'000, "how many recent ticks to draw (default 1100)"},
}};
constexpr std::array<ArgSpec, 1> kAuthArgs{{
    {"token", ArgType::kString, true, 1, 4096, "the token of --token-file"},
}};
constexpr std::array<ArgSpec, 1> kIdOnly{{kIdArg}};
constexpr std::array<ArgSpec, 3> kImposeArgs{{
    {"action", ArgType::kInt, true, 0, kMaxEffectors, "action 1..K (0 releases the arm)"},
    {"ticks", ArgType::kInt, false, 1, 1'000'000, "how many ticks to hold it (default 1)"},
    kIdArg,
}};
constexpr std::array<ArgSpec, 0> kNoArgs{};
constexpr std::array<ArgSpec, 3> kPlotArgs{{
    {"last", ArgType::kNumber, false, 0.01, 86400, "seconds of history (default 20)"},
    {"width", ArgType::kInt, false, 320, 8192, "image width in pixels (default 1400)"},
    {"height", ArgType::kInt, false, 240, 8192, "image height in pixels (default 900)"},
}};
constexpr std::array<ArgSpec, 2> kRewardArgs{{
    {"value", ArgType::kInt, true, -1, 1, "+1 or -1"},
    kIdArg,
}};
constexpr std::array<ArgSpec, 7> kSayArgs{{
    // The resampler's own range (44..1,536,000 Hz) decides within this cap.
    {"rate", ArgType::kInt, true, 1, 1'536'000, "sample rate of the payload in Hz"},
    {"channels", ArgType::kInt, true, 1, 64, "interleaved channels"},
    {"format", ArgType::kString, true, 3, 3, "\"f32\" (float32 LE) or \"s16\" (int16 LE)"},
    {"frames", ArgType::kInt, true, 0, 1 << 30, "sample frames in the payload"},
    {"more", ArgType::kBool, false, 0, 0, "true: another chunk of this utterance follows"},
    {"executed", ArgType::kBool, false, 0, 0, "true: the reply lists each tick's executed action"},
    kIdArg,
}};
constexpr std::array<ArgSpec, 4> kSilenceArgs{{
    {"seconds", ArgType::kNumber, true, 0, 86400, "seconds of silence (0 < s <= 86400; with until: the most)"},
    {"until", ArgType::kString, false, 1, 16, "\"idle\": end once the arm, having moved, is idle (stepped clock)"},
    {"executed", ArgType::kBool, false, 0, 0, "true: the reply lists each tick's executed action"},
    kIdArg,
}};
constexpr std::array<ArgSpec, 1> kSnapshotCreateArgs{{
    {"label", ArgType::kString, false, 0, 256, "a label for the snapshot"},
}};
constexpr std::array<ArgSpec, 1> kSnapshotIdArgs{{
    {"snapshot", ArgType::kString, true, 1, 256, "snapshot id"},
}};
constexpr std::array<ArgSpec, 1> kSnapshotVerifyArgs{{
    {"snapshot", ArgType::kString, false, 1, 256, "snapshot id (default: all)"},
}};
constexpr std::array<ArgSpec, 1> kTelemetryArgs{{
    {"last", ArgType::kNumber, false, 0.01, 86400, "seconds of history (default 20)"},
}};

// Sorted by name (byte order). Keep it so: CommandTableIsSorted() is checked.
constexpr std::array<CommandSpec, 19> kTable{{
    {"arm", kArmArgs, Payload::kNone, false, "PNG of the gripper tip's recent trajectory"},
    {"auth", kAuthArgs, Payload::kNone, false, "TCP sessions: present the token (first request)"},
    {"freeze", kIdOnly, Payload::kNone, true, "test mode: learning stops, behaviour goes on"},
    {"impose", kImposeArgs, Payload::kNone, true, "the teacher holds the arm in an action"},
    {"ping", kNoArgs, Payload::kNone, false, "liveness check"},
    {"plot", kPlotArgs, Payload::kNone, false, "PNG timeline of recent telemetry (Figs. 16-20)"},
    {"reward", kRewardArgs, Payload::kNone, true, "press the reward sensor"},
    {"say", kSayArgs, Payload::kRequired, true, "an utterance: raw PCM in the payload"},
    {"silence", kSilenceArgs, Payload::kNone, true, "silence (advances time in stepped mode)"},
    {"snapshot.create", kSnapshotCreateArgs, Payload::kNone, false, "snapshot the state"},
    {"snapshot.list", kNoArgs, Payload::kNone, false, "list snapshots"},
    {"snapshot.rollback", kSnapshotIdArgs, Payload::kNone, false, "roll back to a snapshot"},
    {"snapshot.show", kSnapshotIdArgs, Payload::kNone, false, "a snapshot's trees"},
    {"snapshot.verify", kSnapshotVerifyArgs, Payload::kNone, false, "verify snapshot checksums"},
    {"status", kNoArgs, Payload::kNone, false, "tick, clock, trees, timing, memory"},
    {"telemetry", kTelemetryArgs, Payload::kNone, false, "recent per-tick telemetry as JSON"},
    {"unfreeze", kIdOnly, Payload::kNone, true, "leave test mode: learning resumes"},
    {"unwatch", kNoArgs, Payload::kNone, false, "stop the telemetry stream of this session"},
    {"watch", kNoArgs, Payload::kNone, false, "stream one event per tick on this session"},
}};

const char* TypeName(ArgType t) {
  switch (t) {
    case ArgType::kInt: return "an integer";
    case ArgType::kNumber: return "a number";
    case ArgType::kString: return "a string";
    case ArgType::kBool: return "a boolean";
  }
  return "?";
}

const char* JsonTypeName(const nlohmann::json& v) {
  if (v.is_number_integer()) return "an integer";
  if (v.is_number()) return "a number";
  return v.type_name();
}

std::string Fmt(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  if (v == std::floor(v) && std::fabs(v) < 1e15) return std::to_string(static_cast<long long>(v));
  std::string s = std::to_string(v);
  while (!s.empty() && s.back() == '0') s.pop_back();
  return s;
}

}  // namespace

std::span<const CommandSpec> CommandTable() noexcept { return kTable; }

bool CommandTableIsSorted() noexcept {
  return std::is_sorted(kTable.begin(), kTable.end(),
                        [](const CommandSpec& a, const CommandSpec& b) { return a.name < b.name; }) &&
         std::adjacent_find(kTable.begin(), kTable.end(), [](const CommandSpec& a, const CommandSpec& b) {
           return a.name == b.name;
         }) == kTable.end();
}

const CommandSpec* FindCommand(std::string_view name) noexcept {
  auto it = std::lower_bound(kTable.begin(), kTable.end(), name,
                             [](const CommandSpec& c, std::string_view n) { return c.name < n; });
  if (it == kTable.end() || it->name != name) return nullptr;
  return &*it;
}

std::optional<WireError> ValidateArgs(const CommandSpec& spec, const nlohmann::json& args,
                                      bool has_payload) {
  const std::string cmd(spec.name);
  if (!args.is_object()) {
    return WireError{WireCode::kBadArgument, cmd + ": \"args\" must be an object"};
  }
  for (auto it = args.begin(); it != args.end(); ++it) {
    const std::string& key = it.key();
    bool known = std::any_of(spec.args.begin(), spec.args.end(),
                             [&](const ArgSpec& a) { return a.name == key; });
    if (!known) return WireError{WireCode::kBadArgument, cmd + ": unknown argument '" + key + "'"};
  }
  for (const ArgSpec& a : spec.args) {
    const std::string name(a.name);
    auto it = args.find(name);
    if (it == args.end()) {
      if (a.required) return WireError{WireCode::kBadArgument, cmd + ": missing argument '" + name + "'"};
      continue;
    }
    const nlohmann::json& v = *it;
    auto type_error = [&] {
      return WireError{WireCode::kBadArgument, cmd + ": argument '" + name + "' must be " +
                                                   TypeName(a.type) + ", got " + JsonTypeName(v)};
    };
    switch (a.type) {
      case ArgType::kBool:
        if (!v.is_boolean()) return type_error();
        break;
      case ArgType::kInt: {
        if (!v.is_number_integer()) return type_error();
        bool in_range;
        if (v.is_number_unsigned()) {
          const auto x = static_cast<double>(v.get<uint64_t>());
          in_range = x >= a.min && x <= a.max;
        } else {
          const auto x = static_cast<double>(v.get<int64_t>());
          in_range = x >= a.min && x <= a.max;
        }
        if (!in_range) {
          return WireError{WireCode::kOutOfRange, cmd + ": argument '" + name + "' must be in [" +
                                                      Fmt(a.min) + ", " + Fmt(a.max) + "], got " +
                                                      v.dump()};
        }
        break;
      }
      case ArgType::kNumber: {
        if (!v.is_number()) return type_error();
        const double x = v.get<double>();
        if (!std::isfinite(x) || x < a.min || x > a.max) {
          return WireError{WireCode::kOutOfRange, cmd + ": argument '" + name + "' must be in [" +
                                                      Fmt(a.min) + ", " + Fmt(a.max) + "], got " +
                                                      v.dump()};
        }
        break;
      }
      case ArgType::kString: {
        if (!v.is_string()) return type_error();
        const size_t n = v.get_ref<const std::string&>().size();
        if (static_cast<double>(n) < a.min || static_cast<double>(n) > a.max) {
          return WireError{WireCode::kOutOfRange, cmd + ": argument '" + name + "' must be " +
                                                      Fmt(a.min) + ".." + Fmt(a.max) +
                                                      " bytes long, got " + std::to_string(n)};
        }
        break;
      }
    }
  }
  if (spec.payload == Payload::kRequired && !has_payload) {
    return WireError{WireCode::kBadArgument, cmd + ": a binary payload is required"};
  }
  if (spec.payload == Payload::kNone && has_payload) {
    return WireError{WireCode::kBadArgument, cmd + ": takes no binary payload"};
  }
  return std::nullopt;
}

}  // namespace sail::protocol
