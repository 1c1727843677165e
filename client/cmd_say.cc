// sailctl say FILE [--id KEY] [--json]: sends an utterance. The file is read
// with libsndfile at its own rate and channel count and sent as raw float32
// PCM (never base64); the daemon resamples it to 11025 Hz mono. A file of more
// than 64 channels (the wire's limit) is averaged to mono before it is sent. Long files go
// in chunks of at most kChunkFrames frames ("more": true on all but the
// last), pipelined; chunk i > 0 carries the key "KEY#i". The reply comes when
// the audio has been applied: it prints the ticks the utterance occupied.
#include <sndfile.h>

#include <cstdio>
#include <cstring>
#include <memory>
#include <vector>

#include "client/daemon_command.h"
#include "protocol/commands.h"

namespace sail::client {
namespace {

// The most channels a say request takes: the command table's range for
// "channels" (protocol/commands.h, the one source of the wire's limits).
int MaxWireChannels() {
  for (const protocol::ArgSpec& a : protocol::FindCommand("say")->args)
    if (a.name == "channels") return static_cast<int>(a.max);
  return 1;
}

struct SayArgs {
  std::string file;
  std::string id;
  bool json = false;
};

int RunSay(const Context& ctx, const SayArgs& a) {
  SF_INFO info{};
  SNDFILE* f = sf_open(a.file.c_str(), SFM_READ, &info);
  if (!f) return Fail("say: cannot read " + a.file + ": " + sf_strerror(nullptr));
  std::vector<float> pcm(static_cast<size_t>(info.frames) * static_cast<size_t>(info.channels));
  const sf_count_t got = pcm.empty() ? 0 : sf_readf_float(f, pcm.data(), info.frames);
  sf_close(f);
  if (got <= 0) return Fail("say: " + a.file + " holds no audio frames");
  pcm.resize(static_cast<size_t>(got) * static_cast<size_t>(info.channels));
  int ch = info.channels;
  if (ch > MaxWireChannels()) {
    // The wire takes at most MaxWireChannels() (docs/protocol.md `say`), and
    // the daemon averages the channels anyway: a wider file (libsndfile reads
    // up to 1,024) is averaged to mono here, frame by frame in channel order.
    const size_t n = static_cast<size_t>(got);
    for (size_t i = 0; i < n; ++i) {
      double sum = 0;
      for (int k = 0; k < ch; ++k) sum += pcm[i * static_cast<size_t>(ch) + static_cast<size_t>(k)];
      pcm[i] = static_cast<float>(sum / ch);
    }
    pcm.resize(n);
    ch = 1;
  }
  // Chunks stay well under the daemon's 8 MiB payload cap.
  const size_t chunk_frames = static_cast<size_t>(std::max(1, (4 << 20) / (4 * ch)));
  const size_t frames = static_cast<size_t>(got);
  return WithConnection(ctx, "say", [&](Connection& c) {
    size_t chunks = 0;
    for (size_t off = 0; off < frames; off += chunk_frames, ++chunks) {
      const size_t n = std::min(chunk_frames, frames - off);
      nlohmann::json args = {{"rate", info.samplerate}, {"channels", ch}, {"format", "f32"}, {"frames", n}};
      if (off + n < frames) args["more"] = true;
      if (!a.id.empty()) args["id"] = chunks == 0 ? a.id : a.id + "#" + std::to_string(chunks);
      std::string payload(n * static_cast<size_t>(ch) * 4, '\0');
      std::memcpy(payload.data(), pcm.data() + off * static_cast<size_t>(ch), payload.size());  // LE host
      if (Status s = c.Send("say", args, payload); !s.ok()) return Fail("say: " + s.message());
    }
    nlohmann::json first, last;
    size_t duplicates = 0;
    for (size_t i = 0; i < chunks; ++i) {
      auto r = c.Receive();
      if (!r.ok()) return Fail("say: " + r.status().message());
      if (r->is_event) {
        --i;
        continue;
      }
      if (!r->ok) return Fail("say: " + DescribeError(r->error));
      if (i == 0) first = r->result;
      last = r->result;
      if (r->result.value("duplicate", false)) ++duplicates;
    }
    nlohmann::json out = last;
    if (first.contains("first_tick") && last.contains("tick")) {
      out["first_tick"] = first["first_tick"];
      out["ticks"] = last["tick"].get<uint64_t>() - first["first_tick"].get<uint64_t>();
    }
    out["chunks"] = chunks;
    out["source_rate"] = info.samplerate;
    out["source_channels"] = info.channels;
    out["source_frames"] = frames;
    if (a.json) return PrintJson(out);
    if (duplicates == chunks) {
      // A re-sent key: the daemon acknowledges without applying it again.
      std::printf("said %s: a duplicate key, already applied at tick %s (now at tick %s)\n", a.file.c_str(),
                  first.value("applied_tick", nlohmann::json()).dump().c_str(), last.value("tick", nlohmann::json()).dump().c_str());
      return kExitOk;
    }
    std::printf("said %s: ticks %s..%s", a.file.c_str(), out.value("first_tick", nlohmann::json()).dump().c_str(),
                out.value("tick", nlohmann::json()).dump().c_str());
    // A re-send after a lost answer: the chunks applied before are not again.
    if (duplicates > 0) std::printf(" (%zu of %zu chunks were duplicates, not applied again)", duplicates, chunks);
    std::printf("\n");
    return kExitOk;
  });
}

}  // namespace

void RegisterSayCommand(CLI::App& app, Context& ctx) {
  auto a = std::make_shared<SayArgs>();
  CLI::App* cmd = app.add_subcommand("say", "send an utterance (any rate/channels libsndfile reads)");
  cmd->add_option("FILE", a->file, "audio file")->required();
  cmd->add_option("--id", a->id, "idempotency key");
  cmd->add_flag("--json", a->json, "print the reply as JSON");
  cmd->callback([&ctx, a] { ctx.exit_code = RunSay(ctx, *a); });
}

}  // namespace sail::client
