#include "daemon/handlers.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <memory>
#include <string_view>
#include <vector>

#include <utility>

#include <boost/asio.hpp>

#include "daemon/server.h"
#include "daemon/session.h"
#include "sim/plot.h"
#include "util/hash.h"

namespace sail::daemon {
namespace {

namespace asio = boost::asio;
using nlohmann::json;
using protocol::Request;
using protocol::WireCode;
using protocol::WireError;

using Handler = void (*)(Server&, Session&, Request&, uint64_t);

// Replies from other threads come back through the io_context and find the
// session only if it still exists.
std::weak_ptr<Session> Weak(Session& s) { return s.weak_from_this(); }

void ReplyOk(Session& s, const Request& r, uint64_t slot, const json& result, std::string_view payload = {}) {
  s.FillSlot(slot, protocol::EncodeOk(r.seq, result, payload));
}
void ReplyError(Session& s, const Request& r, uint64_t slot, WireCode code, std::string message) {
  s.FillError(slot, r.seq, WireError{code, std::move(message)});
}

// A tick-loop completion that posts the reply to the I/O thread.
Completion MakeCompletion(Server& server, Session& s, const Request& r, uint64_t slot) {
  return [&io = server.io(), weak = Weak(s), seq = r.seq, slot](InputResult res) {
    asio::post(io, [weak, seq, slot, res = std::move(res)] {
      auto session = weak.lock();
      if (!session || session->closed()) return;
      if (res.shutting_down) {
        session->FillError(slot, seq, {WireCode::kShuttingDown, "saild is stopping; the input was not applied"});
      } else if (!res.status.ok()) {
        session->FillError(slot, seq, protocol::ToWireError(res.status));
      } else {
        session->FillSlot(slot, protocol::EncodeOk(seq, res.result));
      }
    });
  };
}

std::string Key(const Request& r) {
  auto it = r.args.find("id");
  return it == r.args.end() ? std::string() : it->get<std::string>();
}

void HandlePing(Server&, Session& s, Request& r, uint64_t slot) { ReplyOk(s, r, slot, {{"pong", true}}); }

void HandleAuth(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!server.options().tcp_port || !s.needs_auth()) {
    ReplyOk(s, r, slot, {{"authenticated", true}});
    return;
  }
  if (!server.TokenMatches(r.args["token"].get_ref<const std::string&>())) {
    s.FillError(slot, r.seq, {WireCode::kUnauthorized, "wrong token"}, /*close=*/true);
    return;
  }
  s.set_authed();
  ReplyOk(s, r, slot, {{"authenticated", true}});
}

void HandleStatus(Server& server, Session& s, Request& r, uint64_t slot) {
  server.loop().Query([&server, weak = Weak(s), seq = r.seq, slot](const json& status) {
    asio::post(server.io(), [&server, weak, seq, slot, status] {
      auto session = weak.lock();
      if (!session || session->closed()) return;
      json out = status;
      out["clients"] = server.session_count();
      out["watchers"] = server.watcher_count();
      out["watch_cut_offs"] = server.cut_offs();
      out["protocol"] = protocol::kProtocolVersion;
      out["version"] = server.options().version;
      session->FillSlot(slot, protocol::EncodeOk(seq, out));
    });
  });
}

// Decodes the PCM payload into interleaved floats; names the first bad sample.
bool DecodePcm(Session& s, const Request& r, uint64_t slot, std::vector<float>* out) {
  const std::string& format = r.args["format"].get_ref<const std::string&>();
  const int64_t channels = r.args["channels"].get<int64_t>();
  const int64_t frames = r.args["frames"].get<int64_t>();
  size_t width;
  if (format == "f32") {
    width = 4;
  } else if (format == "s16") {
    width = 2;
  } else {
    ReplyError(s, r, slot, WireCode::kBadArgument, "say: format must be \"f32\" or \"s16\", got \"" + format + "\"");
    return false;
  }
  const uint64_t expected = static_cast<uint64_t>(frames) * static_cast<uint64_t>(channels) * width;
  if (expected != r.payload.size()) {
    ReplyError(s, r, slot, WireCode::kBadArgument,
               "say: the payload holds " + std::to_string(r.payload.size()) + " bytes but frames*channels*" +
                   std::to_string(width) + " = " + std::to_string(expected));
    return false;
  }
  const size_t n = r.payload.size() / width;
  out->resize(n);
  const auto* p = reinterpret_cast<const unsigned char*>(r.payload.data());
  for (size_t i = 0; i < n; ++i) {
    if (width == 4) {
      uint32_t u = static_cast<uint32_t>(p[4 * i]) | (static_cast<uint32_t>(p[4 * i + 1]) << 8) |
                   (static_cast<uint32_t>(p[4 * i + 2]) << 16) | (static_cast<uint32_t>(p[4 * i + 3]) << 24);
      float f;
      std::memcpy(&f, &u, 4);
      if (!std::isfinite(f)) {
        ReplyError(s, r, slot, WireCode::kBadArgument,
                   "say: sample " + std::to_string(i) + " (frame " + std::to_string(i / static_cast<size_t>(channels)) +
                       ") is not finite (NaN or infinity); nothing was applied");
        return false;
      }
      (*out)[i] = f;
    } else {
      const auto v = static_cast<int16_t>(static_cast<uint16_t>(p[2 * i] | (p[2 * i + 1] << 8)));
      (*out)[i] = static_cast<float>(v) / 32768.0f;
    }
  }
  return true;
}

void HandleSay(Server& server, Session& s, Request& r, uint64_t slot) {
  const int rate = static_cast<int>(r.args["rate"].get<int64_t>());
  const int channels = static_cast<int>(r.args["channels"].get<int64_t>());
  const bool more = r.args.value("more", false);
  std::vector<float> pcm;
  if (!DecodePcm(s, r, slot, &pcm)) {
    s.say_stream().reset();  // a broken utterance is not continued
    return;
  }
  auto& stream = s.say_stream();
  if (stream && (stream->input_rate() != rate || stream->channels() != channels)) {
    stream.reset();
    ReplyError(s, r, slot, WireCode::kBadArgument,
               "say: a continued utterance (\"more\": true) changed its rate or channel count");
    return;
  }
  std::unique_ptr<audio::StreamResampler> fresh;
  audio::StreamResampler* rs = stream.get();
  if (!rs) {
    auto created = audio::StreamResampler::Create(rate, channels);
    if (!created.ok()) {
      s.FillError(slot, r.seq, protocol::ToWireError(created.status().WithContext("say")));
      return;
    }
    fresh = std::move(created).value();
    rs = fresh.get();
  }
  std::vector<float> mono;
  Status st = rs->Process(pcm, &mono);
  if (st.ok() && !more) st = rs->Finish(&mono);
  if (!st.ok()) {
    stream.reset();
    s.FillError(slot, r.seq, protocol::ToWireError(st.WithContext("say")));
    return;
  }
  if (server.loop().backlog_samples() + mono.size() > server.loop().config().max_backlog_samples) {
    stream.reset();
    ReplyError(s, r, slot, WireCode::kBusy,
               "say: the audio backlog is full (" + std::to_string(server.loop().backlog_samples()) +
                   " samples waiting); retry when earlier audio has been applied");
    return;
  }
  if (more) {
    if (fresh) stream = std::move(fresh);
  } else {
    stream.reset();
  }
  for (float& x : mono) x = std::clamp(x, -1.0f, 1.0f);
  Input in;
  in.kind = Input::Kind::kAudio;
  in.samples = std::move(mono);
  in.want_executed = r.args.value("executed", false);
  in.key = Key(r);
  in.done = MakeCompletion(server, s, r, slot);
  server.loop().Submit(std::move(in));
}

void HandleSilence(Server& server, Session& s, Request& r, uint64_t slot) {
  const double seconds = r.args["seconds"].get<double>();
  Input in;
  in.kind = Input::Kind::kSilence;
  in.silence_samples = static_cast<uint64_t>(std::llround(seconds * engine::kSampleRate));
  in.want_executed = r.args.value("executed", false);
  if (auto u = r.args.find("until"); u != r.args.end()) {
    if (u->get<std::string>() != "idle") {
      ReplyError(s, r, slot, WireCode::kBadArgument,
                 "silence: \"until\" must be \"idle\" (got \"" + u->get<std::string>() + "\")");
      return;
    }
    if (server.loop().config().clock != ClockMode::kStepped) {
      ReplyError(s, r, slot, WireCode::kFailedPrecondition,
                 "silence: \"until\": \"idle\" needs the stepped clock (saild --clock stepped); in realtime mode "
                 "the daemon feeds silence itself");
      return;
    }
    in.until_idle = true;
  }
  in.key = Key(r);
  in.done = MakeCompletion(server, s, r, slot);
  server.loop().Submit(std::move(in));
}

void HandleImpose(Server& server, Session& s, Request& r, uint64_t slot) {
  const int64_t action = r.args["action"].get<int64_t>();
  const int k = server.loop().effectors();
  if (action > k) {
    ReplyError(s, r, slot, WireCode::kOutOfRange,
               "impose: action " + std::to_string(action) + " is out of range: this daemon has " +
                   std::to_string(k) + " effectors (actions 1.." + std::to_string(k) + ", 0 releases the arm)");
    return;
  }
  Input in;
  in.kind = Input::Kind::kImpose;
  in.value = static_cast<int>(action);
  in.ticks = static_cast<int>(r.args.value("ticks", int64_t{1}));
  in.key = Key(r);
  in.done = MakeCompletion(server, s, r, slot);
  server.loop().Submit(std::move(in));
}

void HandleReward(Server& server, Session& s, Request& r, uint64_t slot) {
  const int64_t v = r.args["value"].get<int64_t>();
  if (v == 0) {
    ReplyError(s, r, slot, WireCode::kOutOfRange, "reward: value must be +1 or -1, got 0");
    return;
  }
  Input in;
  in.kind = Input::Kind::kReward;
  in.value = static_cast<int>(v);
  in.key = Key(r);
  in.done = MakeCompletion(server, s, r, slot);
  server.loop().Submit(std::move(in));
}

void SubmitFreeze(Server& server, Session& s, Request& r, uint64_t slot, bool frozen) {
  Input in;
  in.kind = Input::Kind::kFreeze;
  in.value = frozen ? 1 : 0;
  in.key = Key(r);
  in.done = MakeCompletion(server, s, r, slot);
  server.loop().Submit(std::move(in));
}
void HandleFreeze(Server& server, Session& s, Request& r, uint64_t slot) { SubmitFreeze(server, s, r, slot, true); }
void HandleUnfreeze(Server& server, Session& s, Request& r, uint64_t slot) {
  SubmitFreeze(server, s, r, slot, false);
}

void HandleWatch(Server& server, Session& s, Request& r, uint64_t slot) {
  const uint64_t from = server.loop().ring().latest();
  s.set_watching(true, from);
  ReplyOk(s, r, slot, {{"watching", true}, {"from_seq", from}});
}

void HandleUnwatch(Server&, Session& s, Request& r, uint64_t slot) {
  s.set_watching(false, 0);
  ReplyOk(s, r, slot, {{"watching", false}});
}

size_t TicksFor(double seconds) { return static_cast<size_t>(std::ceil(seconds / kTickSeconds)); }

void HandleTelemetry(Server& server, Session& s, Request& r, uint64_t slot) {
  const double last = r.args.value("last", 20.0);
  const auto recs = server.loop().ring().Last(std::min<size_t>(TicksFor(last), 66150));
  json rows = json::array();
  for (const auto& rec : recs) rows.push_back(TelemetryJson(rec));
  ReplyOk(s, r, slot, {{"ticks", rows}});
}

// Runs draw() on the background pool and replies with its PNG.
template <class Draw>
void DrawInBackground(Server& server, Session& s, const Request& r, uint64_t slot, json meta, Draw draw) {
  asio::post(server.background(), [&io = server.io(), weak = Weak(s), seq = r.seq, slot, meta = std::move(meta),
                                   draw = std::move(draw)]() mutable {
    StatusOr<std::string> png = draw();
    asio::post(io, [weak, seq, slot, meta = std::move(meta), png = std::move(png)]() mutable {
      auto session = weak.lock();
      if (!session || session->closed()) return;
      if (!png.ok()) {
        session->FillError(slot, seq, protocol::ToWireError(png.status()));
        return;
      }
      meta["bytes"] = png->size();
      meta["format"] = "png";
      session->FillSlot(slot, protocol::EncodeOk(seq, meta, *png));
    });
  });
}

void HandlePlot(Server& server, Session& s, Request& r, uint64_t slot) {
  const double last = r.args.value("last", 20.0);
  const int width = static_cast<int>(r.args.value("width", int64_t{1400}));
  const int height = static_cast<int>(r.args.value("height", int64_t{900}));
  const auto recs = server.loop().ring().Last(TicksFor(last));
  std::vector<sim::TimelineSample> samples;
  samples.reserve(recs.size());
  for (const auto& rec : recs) {
    const auto& t = rec.t;
    samples.push_back({static_cast<double>(t.tick) * kTickSeconds, t.energy, t.r_action, t.r_confidence,
                       t.p_action, t.p_confidence, rec.arm_action, t.imposed_action, t.attention, t.reward,
                       t.gated});
  }
  json meta = {{"ticks", samples.size()},
               {"first_tick", recs.empty() ? 0 : recs.front().t.tick},
               {"last_tick", recs.empty() ? 0 : recs.back().t.tick}};
  const int k = server.loop().effectors();
  DrawInBackground(server, s, r, slot, std::move(meta), [samples = std::move(samples), k, width, height] {
    return sim::DrawTimelinePng(samples, k, width, height);
  });
}

void HandleArm(Server& server, Session& s, Request& r, uint64_t slot) {
  const size_t ticks = static_cast<size_t>(r.args.value("ticks", int64_t{1100}));
  const auto recs = server.loop().ring().Last(ticks);
  std::vector<sim::TipSample> traj;
  traj.reserve(recs.size());
  for (const auto& rec : recs) traj.push_back({{rec.tip_x, rec.tip_y}, rec.arm_action});
  auto replica = std::make_shared<sim::Arm>(server.loop().arm_config());
  if (!recs.empty()) {
    const auto& q = recs.back().joints;
    replica->set_joints({q[0], q[1], q[2]});
  }
  json meta = {{"ticks", traj.size()}};
  if (!recs.empty()) meta["tip"] = {recs.back().tip_x, recs.back().tip_y};
  DrawInBackground(server, s, r, slot, std::move(meta), [traj = std::move(traj), replica] {
    return sim::DrawArmPng(*replica, traj, 900, 800);
  });
}

// The snapshot commands (docs/protocol.md "snapshot.*"). create and rollback
// run on the tick thread (TickLoop::SnapshotCreate / SnapshotRollback); list
// and show read the catalog here; verify reads every segment on the
// background pool.
SnapshotDone MakeSnapshotDone(Server& server, Session& s, const Request& r, uint64_t slot) {
  return [&io = server.io(), weak = Weak(s), seq = r.seq, slot](StatusOr<json> res) {
    asio::post(io, [weak, seq, slot, res = std::move(res)] {
      auto session = weak.lock();
      if (!session || session->closed()) return;
      if (!res.ok()) {
        session->FillError(slot, seq, protocol::ToWireError(res.status()));
      } else {
        session->FillSlot(slot, protocol::EncodeOk(seq, *res));
      }
    });
  };
}

// Parses a snapshot id argument ("12"); the table checked it is a string.
StatusOr<uint64_t> SnapshotId(const Request& r) {
  const std::string& v = r.args.at("snapshot").get_ref<const std::string&>();
  uint64_t id = 0;
  for (char c : v) {
    if (c < '0' || c > '9' || id > (UINT64_MAX - 9) / 10) {
      return Status::InvalidArgument("snapshot id must be a positive integer, got '" + v + "'");
    }
    id = id * 10 + static_cast<uint64_t>(c - '0');
  }
  if (id == 0) return Status::InvalidArgument("snapshot id must be a positive integer, got '" + v + "'");
  return id;
}

json RowJson(const storage::SnapshotRow& row) {
  return {{"id", std::to_string(row.id)},
          {"label", row.label},
          {"kind", row.kind},
          {"parent", row.parent ? json(std::to_string(*row.parent)) : json(nullptr)},
          {"tick", row.tick},
          {"created", row.created_ms / 1000.0},
          {"created_ms", row.created_ms},
          {"bytes", row.bytes},
          {"written_bytes", row.written_bytes},
          {"state_hash", HexU64(row.state_hash)},
          {"journal_seq", row.journal_seq}};
}

bool HaveStore(Server& server, Session& s, const Request& r, uint64_t slot) {
  if (server.loop().snapshot_store() != nullptr) return true;
  ReplyError(s, r, slot, WireCode::kUnsupported, std::string(r.spec->name) + ": this saild has no snapshot store");
  return false;
}

void HandleSnapshotCreate(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!HaveStore(server, s, r, slot)) return;
  server.loop().SnapshotCreate(r.args.value("label", std::string()), "manual", MakeSnapshotDone(server, s, r, slot));
}

void HandleSnapshotRollback(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!HaveStore(server, s, r, slot)) return;
  auto id = SnapshotId(r);
  if (!id.ok()) return ReplyError(s, r, slot, WireCode::kBadArgument, id.status().message());
  server.loop().SnapshotRollback(*id, MakeSnapshotDone(server, s, r, slot));
}

void HandleSnapshotList(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!HaveStore(server, s, r, slot)) return;
  storage::SnapshotStore* store = server.loop().snapshot_store();
  auto rows = store->List();
  if (!rows.ok()) return s.FillError(slot, r.seq, protocol::ToWireError(rows.status()));
  auto head = store->GetHead();
  json list = json::array();
  for (const auto& row : *rows) list.push_back(RowJson(row));
  json out = {{"snapshots", list}, {"head", nullptr}};
  if (head.ok() && head->has_value()) out["head"] = std::to_string((*head)->snapshot_id);
  ReplyOk(s, r, slot, out);
}

void HandleSnapshotShow(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!HaveStore(server, s, r, slot)) return;
  auto id = SnapshotId(r);
  if (!id.ok()) return ReplyError(s, r, slot, WireCode::kBadArgument, id.status().message());
  storage::SnapshotStore* store = server.loop().snapshot_store();
  auto row = store->Get(*id);
  if (!row.ok()) return s.FillError(slot, r.seq, protocol::ToWireError(row.status()));
  json out = RowJson(*row);
  out["trees"] = SnapshotTreesJson(row->app_meta);
  auto files = store->Files(*id);
  if (files.ok()) {
    json fl = json::array();
    for (const auto& f : *files) {
      fl.push_back({{"name", f.name}, {"size", f.size}, {"pages", f.pages}, {"zero_pages", f.zero_pages}});
    }
    out["files"] = fl;
  }
  ReplyOk(s, r, slot, out);
}

void HandleSnapshotVerify(Server& server, Session& s, Request& r, uint64_t slot) {
  if (!HaveStore(server, s, r, slot)) return;
  uint64_t id = 0;
  if (r.args.contains("snapshot")) {
    auto v = SnapshotId(r);
    if (!v.ok()) return ReplyError(s, r, slot, WireCode::kBadArgument, v.status().message());
    id = *v;
  }
  storage::SnapshotStore* store = server.loop().snapshot_store();
  asio::post(server.background(), [&io = server.io(), store, id, weak = Weak(s), seq = r.seq, slot] {
    storage::VerifyReport rep;
    const Status st = store->Verify(id, &rep);
    json intact = json::array(), damaged = json::array();
    for (const auto& [sid, ok] : rep.intact) (ok ? intact : damaged).push_back(std::to_string(sid));
    json out = {{"ok", st.ok()},
                {"snapshots_checked", rep.snapshots_checked},
                {"pages_checked", rep.pages_checked},
                {"bytes_checked", rep.bytes_checked},
                {"intact", intact},
                {"damaged", damaged},
                {"problems", rep.problems}};
    asio::post(io, [weak, seq, slot, st, out = std::move(out)] {
      auto session = weak.lock();
      if (!session || session->closed()) return;
      if (st.ok()) {
        session->FillSlot(slot, protocol::EncodeOk(seq, out));
        return;
      }
      // The error names the first problem and the intact snapshots.
      std::string msg = st.message();
      if (!out["intact"].empty()) msg += "; intact snapshots: " + out["intact"].dump();
      session->FillError(slot, seq, {protocol::ToWireError(st).code, msg});
    });
  });
}

struct HandlerEntry {
  std::string_view name;
  Handler fn;
};
// Same order as protocol::CommandTable().
constexpr std::array<HandlerEntry, 19> kHandlers{{
    {"arm", HandleArm},
    {"auth", HandleAuth},
    {"freeze", HandleFreeze},
    {"impose", HandleImpose},
    {"ping", HandlePing},
    {"plot", HandlePlot},
    {"reward", HandleReward},
    {"say", HandleSay},
    {"silence", HandleSilence},
    {"snapshot.create", HandleSnapshotCreate},
    {"snapshot.list", HandleSnapshotList},
    {"snapshot.rollback", HandleSnapshotRollback},
    {"snapshot.show", HandleSnapshotShow},
    {"snapshot.verify", HandleSnapshotVerify},
    {"status", HandleStatus},
    {"telemetry", HandleTelemetry},
    {"unfreeze", HandleUnfreeze},
    {"unwatch", HandleUnwatch},
    {"watch", HandleWatch},
}};

Handler FindHandler(std::string_view name) {
  for (const auto& h : kHandlers) {
    if (h.name == name) return h.fn;
  }
  return nullptr;
}

}  // namespace

bool EveryCommandHasAHandler() {
  for (const auto& c : protocol::CommandTable()) {
    if (!FindHandler(c.name)) return false;
  }
  return protocol::CommandTable().size() == kHandlers.size();
}

void Dispatch(Server& server, Session& session, Request req, uint64_t slot) {
  Handler h = FindHandler(req.spec->name);
  if (!h) {
    session.FillError(slot, req.seq, {WireCode::kInternal, "no handler for " + std::string(req.spec->name)});
    return;
  }
  h(server, session, req, slot);
}

nlohmann::json TelemetryJson(const TelemetryRecord& r) {
  const auto& t = r.t;
  return {{"tick", t.tick},
          {"executed_action", t.executed_action},
          {"r_action", t.r_action},
          {"r_confidence", t.r_confidence},
          {"p_action", t.p_action},
          {"p_confidence", t.p_confidence},
          {"attention", t.attention == 0 ? "audition" : "action"},
          {"eligibility_audio", t.eligibility_audio},
          {"eligibility_action", t.eligibility_action},
          {"l2_value", t.l2_value},
          {"gated", t.gated},
          {"energy", t.energy},
          {"imposed_action", t.imposed_action},
          {"reward", t.reward},
          {"frozen", t.frozen},
          {"arm", {{"action", r.arm_action}, {"tip", {r.tip_x, r.tip_y}}}},
          {"step_us", r.step_us}};
}

}  // namespace sail::daemon
