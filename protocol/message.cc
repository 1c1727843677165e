#include "protocol/message.h"

#include <utility>

namespace sail::protocol {
namespace {

// Depth of [ and { outside strings; stops early past the cap. The parser below
// is iterative, but nlohmann's value destructor and dump() recurse, so we cap.
bool DepthWithin(std::string_view s, int cap) {
  int depth = 0;
  bool in_string = false;
  bool escape = false;
  for (char c : s) {
    if (in_string) {
      if (escape) {
        escape = false;
      } else if (c == '\\') {
        escape = true;
      } else if (c == '"') {
        in_string = false;
      }
      continue;
    }
    if (c == '"') {
      in_string = true;
    } else if (c == '[' || c == '{') {
      if (++depth > cap) return false;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return true;
}

// Typed field access that never throws (value() throws on a type mismatch).
std::string StringField(const nlohmann::json& j, const char* key, std::string fallback = {}) {
  auto it = j.find(key);
  return it != j.end() && it->is_string() ? it->get<std::string>() : fallback;
}
int IntField(const nlohmann::json& j, const char* key, int fallback = 0) {
  auto it = j.find(key);
  return it != j.end() && it->is_number_integer() ? it->get<int>() : fallback;
}
bool BoolField(const nlohmann::json& j, const char* key, bool fallback = false) {
  auto it = j.find(key);
  return it != j.end() && it->is_boolean() ? it->get<bool>() : fallback;
}

std::string Dump(const nlohmann::json& j) {
  // Replace invalid UTF-8 instead of throwing: messages may quote client input.
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

std::optional<nlohmann::json> ParseJson(std::string_view text, WireError* error) {
  if (!DepthWithin(text, kMaxJsonDepth)) {
    *error = {WireCode::kBadJson, "JSON nested deeper than " + std::to_string(kMaxJsonDepth) + " levels"};
    return std::nullopt;
  }
  nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    *error = {WireCode::kBadJson, "frame header is not valid JSON"};
    return std::nullopt;
  }
  return j;
}

std::optional<Request> ParseRequest(Frame frame, WireError* error, std::optional<uint64_t>* seq) {
  seq->reset();
  auto j = ParseJson(frame.header, error);
  if (!j) return std::nullopt;
  if (!j->is_object()) {
    *error = {WireCode::kBadRequest, "a request must be a JSON object"};
    return std::nullopt;
  }
  if (auto it = j->find("seq"); it != j->end()) {
    if (!it->is_number_unsigned() && !(it->is_number_integer() && it->get<int64_t>() >= 0)) {
      *error = {WireCode::kBadRequest, "\"seq\" must be a non-negative integer"};
      return std::nullopt;
    }
    *seq = it->get<uint64_t>();
  }
  for (const auto& [key, value] : j->items()) {
    (void)value;
    if (key != "cmd" && key != "args" && key != "seq") {
      *error = {WireCode::kBadRequest, "unknown request field '" + key + "'"};
      return std::nullopt;
    }
  }
  auto cmd = j->find("cmd");
  if (cmd == j->end() || !cmd->is_string()) {
    *error = {WireCode::kBadRequest, "a request needs \"cmd\": a string"};
    return std::nullopt;
  }
  const std::string& name = cmd->get_ref<const std::string&>();
  const CommandSpec* spec = FindCommand(name);
  if (spec == nullptr) {
    std::string shown = name.size() > 64 ? name.substr(0, 64) + "..." : name;
    *error = {WireCode::kUnknownCommand, "unknown command " + Dump(nlohmann::json(shown))};
    return std::nullopt;
  }
  Request r;
  r.spec = spec;
  if (auto a = j->find("args"); a != j->end()) r.args = std::move(*a);
  if (auto e = ValidateArgs(*spec, r.args, !frame.payload.empty())) {
    *error = std::move(*e);
    return std::nullopt;
  }
  r.seq = *seq;
  r.payload = std::move(frame.payload);
  return r;
}

std::string EncodeRequest(std::string_view cmd, const nlohmann::json& args, std::optional<uint64_t> seq,
                          std::string_view payload) {
  nlohmann::json j = {{"cmd", cmd}, {"args", args}};
  if (seq) j["seq"] = *seq;
  return EncodeFrame(Dump(j), payload);
}

std::string EncodeOk(std::optional<uint64_t> seq, const nlohmann::json& result, std::string_view payload) {
  nlohmann::json j = {{"ok", true}, {"result", result}};
  if (seq) j["seq"] = *seq;
  return EncodeFrame(Dump(j), payload);
}

std::string EncodeError(std::optional<uint64_t> seq, const WireError& error) {
  nlohmann::json j = {{"ok", false},
                      {"error", {{"code", WireCodeName(error.code)}, {"message", error.message}}}};
  if (seq) j["seq"] = *seq;
  return EncodeFrame(Dump(j));
}

std::string EncodeEvent(std::string_view name, const nlohmann::json& data) {
  return EncodeFrame(Dump(nlohmann::json{{"event", name}, {"data", data}}));
}

std::string EncodeGreeting(const Greeting& g) {
  nlohmann::json j = {{"greeting", "saild"},        {"protocol", g.protocol},
                      {"version", g.server_version}, {"clock", g.clock},
                      {"effectors", g.effectors},    {"auth", g.auth_required},
                      {"max_header", kMaxRequestHeader}, {"max_payload", kMaxRequestPayload}};
  return EncodeFrame(Dump(j));
}

std::optional<Greeting> ParseGreeting(std::string_view header, WireError* error) {
  auto j = ParseJson(header, error);
  if (!j) return std::nullopt;
  if (!j->is_object() || StringField(*j, "greeting") != "saild" || !j->contains("protocol") ||
      !(*j)["protocol"].is_number_integer()) {
    *error = {WireCode::kBadRequest, "the peer did not greet as saild"};
    return std::nullopt;
  }
  Greeting g;
  g.protocol = (*j)["protocol"].get<int>();
  if (g.protocol != kProtocolVersion) {
    *error = {WireCode::kUnsupported, "saild speaks protocol " + std::to_string(g.protocol) +
                                          ", this client speaks " + std::to_string(kProtocolVersion)};
    return std::nullopt;
  }
  g.server_version = StringField(*j, "version");
  g.clock = StringField(*j, "clock");
  g.effectors = IntField(*j, "effectors");
  g.auth_required = BoolField(*j, "auth");
  return g;
}

std::optional<Reply> ParseReply(Frame frame, WireError* error) {
  auto j = ParseJson(frame.header, error);
  if (!j) return std::nullopt;
  if (!j->is_object()) {
    *error = {WireCode::kBadRequest, "a reply must be a JSON object"};
    return std::nullopt;
  }
  Reply r;
  r.payload = std::move(frame.payload);
  if (auto ev = j->find("event"); ev != j->end() && ev->is_string()) {
    r.is_event = true;
    r.ok = true;
    r.event = ev->get<std::string>();
    if (auto d = j->find("data"); d != j->end()) r.result = std::move(*d);
    return r;
  }
  auto ok = j->find("ok");
  if (ok == j->end() || !ok->is_boolean()) {
    *error = {WireCode::kBadRequest, "a reply needs \"ok\": a boolean"};
    return std::nullopt;
  }
  r.ok = ok->get<bool>();
  if (auto s = j->find("seq"); s != j->end() && s->is_number_unsigned()) r.seq = s->get<uint64_t>();
  if (r.ok) {
    if (auto res = j->find("result"); res != j->end()) r.result = std::move(*res);
  } else {
    auto e = j->find("error");
    if (e == j->end() || !e->is_object()) {
      r.error = {WireCode::kInternal, "error reply without an error object"};
    } else {
      r.error.code = WireCodeFromName(StringField(*e, "code", "internal")).value_or(WireCode::kInternal);
      r.error.message = StringField(*e, "message");
    }
  }
  return r;
}

}  // namespace sail::protocol
