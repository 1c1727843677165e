// The audio-facing Agent: MFCC front end + loudness normaliser + TwoLevelCore.
#include "engine/agent/agent.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "audio/mfcc.h"
#include "audio/normalizer.h"
#include "engine/agent/core.h"
#include "engine/agent/regate.h"
#include "engine/ihdr/open_regressor.h"
#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::engine {

namespace {
RegressorFactory TreeFactory(const std::string& memory_dir, ihdr::FileSystem* fs) {
  return [memory_dir, fs](const TreeSpec& spec) -> StatusOr<std::unique_ptr<Regressor>> {
    RegressorOptions o;
    o.kind = spec.brute_force ? RegressorKind::kNearestNeighbor : RegressorKind::kIhdr;
    o.shape = spec.shape;
    o.params = spec.params;
    o.fs = fs;
    if (!memory_dir.empty()) o.directory = (std::filesystem::path(memory_dir) / spec.name).string();
    return OpenRegressor(o);
  };
}
}  // namespace

RegressorFactory MakeTreeFactory(const std::string& memory_dir) { return TreeFactory(memory_dir, nullptr); }

namespace {

// The SaveState blob (docs/storage.md §9a), little-endian:
//   "SAILAGS1" | u32 version | u32 effectors | u8 ablation bits |
//   u64 StateHash at save | u64 body length | body | u64 Checksum64(all before)
constexpr std::string_view kStateMagic = "SAILAGS1";
// v2: PUQ items carry the R-tree support (value.r_support).
// v3: the saved StateHash is "sail.agent.v2" (trees hashed through their
// arenas' chunk checksums, docs/agent.md "Determinism"); the body is v2's, but
// a v2 blob's hash cannot be checked by this build, so it is refused by version.
// v4: after the core's tick, four fields of value.confirm_ticks and
// value.max_run_ticks (the action awaiting confirmation and its run, the
// executed action's run length, the action stopped for that length); older
// blobs are refused by version, as before. Still v4 (session 14): with
// context.regate_depth > 0 the body ends with the window's frames as heard;
// (session 15) with value.min_run_ticks > 0 the core's fields are followed by
// its punished-run flag; without them the body is the v4 body of before.
constexpr uint32_t kStateVersion = 4;
constexpr size_t kStateHeaderBytes = 8 + 4 + 4 + 1 + 8 + 8;

}  // namespace

StatusOr<AgentStateInfo> PeekAgentState(std::string_view blob) {
  if (blob.size() < kStateHeaderBytes + 8 || blob.substr(0, kStateMagic.size()) != kStateMagic) {
    return Status::Corruption("agent state: not a SAILAGS1 blob (" + std::to_string(blob.size()) + " bytes)");
  }
  StateReader sr(blob.substr(blob.size() - 8));
  uint64_t sum = 0;
  sr.GetU64(&sum);
  if (sum != Checksum64(blob.data(), blob.size() - 8)) return Status::Corruption("agent state: checksum mismatch");
  StateReader r(blob.substr(kStateMagic.size()));
  AgentStateInfo info;
  uint32_t effectors = 0;
  r.GetU32(&info.version);
  r.GetU32(&effectors);
  info.effectors = static_cast<int>(effectors);
  info.ablation_bits = static_cast<uint8_t>(blob[kStateMagic.size() + 8]);
  StateReader h(blob.substr(kStateMagic.size() + 9));
  h.GetU64(&info.state_hash);
  return info;
}

namespace {

uint8_t AblationBits(const Ablations& a) {
  return static_cast<uint8_t>((a.ptree ? 1 : 0) | (a.attention ? 2 : 0) | (a.level2 ? 4 : 0) | (a.ihdr ? 8 : 0));
}

class AgentImpl final : public Agent {
 public:
  AgentImpl(const AgentConfig& config, std::unique_ptr<TwoLevelCore> core)
      : config_(config), core_(std::move(core)) {
    frames_.reserve(4);
    // Before the front end has a full frame (the first tick) the core hears
    // the normalised MFCC of digital silence.
    std::vector<float> zeros(audio::MfccExtractor::kFrameSize, 0.0f);
    audio::MfccFrame f = audio::ComputeMfcc(zeros).at(0);
    audio::MfccNormalizer n;
    n.Apply(f);
    last_frame_ = f;
    silence_ = f;
    heard_.assign(static_cast<size_t>(audio::ContextLayout::kFrames), HeardFrame{});
    audio_window_.assign(heard_.size() * audio::ContextLayout::kMfcc, 0.0f);
  }

  Status Tick(const TickInput& in, TickTelemetry* out) override {
    if (in.audio.size() != static_cast<size_t>(kHopSamples)) {
      return Status::InvalidArgument("a tick needs exactly " + std::to_string(kHopSamples) + " audio samples, got " +
                                     std::to_string(in.audio.size()));
    }
    double e2 = 0;
    for (float s : in.audio) {
      if (!std::isfinite(s) || s < -1.0f || s > 1.0f) {
        return Status::InvalidArgument("audio samples must be finite and in [-1, 1]");
      }
      e2 += static_cast<double>(s) * s;
    }
    const int k = core_->effectors();
    if (!in.effector_sensors.empty() && in.effector_sensors.size() != static_cast<size_t>(k)) {
      return Status::InvalidArgument("effector_sensors must be empty or have K = " + std::to_string(k) + " values");
    }
    for (float f : in.effector_sensors) {
      if (!(f >= 0.0f && f <= 1.0f)) return Status::InvalidArgument("effector_sensors must be in [0, 1]");
    }
    if (in.imposed_action < 0 || in.imposed_action > k) {
      return Status::InvalidArgument("imposed_action must be in [0, " + std::to_string(k) + "]");
    }
    if (in.reward < -1 || in.reward > 1) return Status::InvalidArgument("reward must be -1, 0 or +1");

    // Everything is valid, and the trees have room for this tick (a full disk
    // refuses it here, before anything changes): the front end advances now.
    SAIL_RETURN_IF_ERROR(core_->PrepareTick());
    frames_.clear();
    mfcc_.Push(in.audio, &frames_);
    if (!frames_.empty()) {
      last_frame_ = frames_.back();
      norm_.Apply(last_frame_);
    }
    std::array<float, 13> scaled{};
    for (size_t i = 0; i < scaled.size(); ++i) {
      // Relative to digital silence: silence is the zero vector, as the
      // zeroed (unattended) channel is, and any sound is a rise in magnitude
      // that intermodal attention sees at its first frame (docs/agent.md
      // "Speech"). The normaliser alone maps silence to c0 = -40, so a
      // word's onset *lowered* the magnitude and attention missed it.
      scaled[i] = static_cast<float>((last_frame_[i] - silence_[i]) * config_.params.context.mfcc_scale);
    }
    CoreInput ci;
    ci.audio = scaled;
    if (config_.params.context.regate_depth != 0) {
      RegateWindow(frames_.empty() ? nullptr : &frames_.back(), scaled);
      ci.audio_window = audio_window_;
    }
    ci.effectors = in.effector_sensors;
    ci.imposed_action = in.imposed_action;
    ci.reward = in.reward;
    const uint64_t t = core_->tick();
    CoreTelemetry ct;
    SAIL_RETURN_IF_ERROR(core_->Tick(ci, &ct));
    if (out != nullptr) {
      *out = TickTelemetry{};
      out->tick = t;
      out->executed_action = ct.executed_action;
      out->r_action = ct.r_action;
      out->r_confidence = ct.r_confidence;
      out->p_action = ct.p_action;
      out->p_confidence = ct.p_confidence;
      out->l2_value = ct.l2_value;
      out->gated = ct.gated;
      out->attention = ct.attention;
      out->eligibility_audio = ct.eligibility_audio;
      out->eligibility_action = ct.eligibility_action;
      out->energy = static_cast<float>(std::sqrt(e2 / kHopSamples));
      out->imposed_action = in.imposed_action;
      out->reward = in.reward;
      out->frozen = core_->frozen();
      out->proposed_action = ct.proposed_action;
      out->candidate_action = ct.candidate_action;
      out->winner_tree = ct.winner_tree;
      out->r_value = ct.r_value;
      out->p_value = ct.p_value;
      out->r_strength = ct.r_strength;
      out->l1_prototype = ct.l1_prototype;
      out->p_strength = ct.p_strength;
    }
    return Status::Ok();
  }

  void SetFrozen(bool frozen) override { core_->SetFrozen(frozen); }
  bool frozen() const override { return core_->frozen(); }
  uint64_t tick() const override { return core_->tick(); }
  int effectors() const override { return core_->effectors(); }

  uint64_t StateHash() const override {
    Hasher h;
    h.UpdateString("sail.agent.v2");
    core_->HashState(h);
    mfcc_.HashState(h);
    norm_.HashState(h);
    h.UpdateF32(last_frame_);
    if (config_.params.context.regate_depth != 0) {
      for (const HeardFrame& f : heard_) {
        h.UpdateF32(f.scaled);
        h.UpdateF64(f.c0);
        h.UpdateF64(f.level);
      }
    }
    return h.Digest();
  }
  uint64_t LearnedStateHash() const override { return core_->LearnedHash(); }

  std::vector<Tree> Trees() const override {
    std::vector<Tree> t;
    for (auto& [name, tree] : core_->Trees()) t.push_back(Tree{name, tree->Stats()});
    return t;
  }
  Status Flush() override { return core_->Flush(); }

  std::string SaveState() const override {
    StateWriter body;
    SaveBody(body);
    StateWriter w;
    std::string out(kStateMagic);
    w.PutU32(kStateVersion);
    w.PutU32(static_cast<uint32_t>(core_->effectors()));
    out += w.data();
    out.push_back(static_cast<char>(AblationBits(config_.ablate)));
    StateWriter tail;
    tail.PutU64(StateHash());
    tail.PutBytes(body.data());
    out += tail.data();
    StateWriter sum;
    sum.PutU64(Checksum64(out.data(), out.size()));
    out += sum.data();
    return out;
  }

  Status LoadState(std::string_view blob) override {
    SAIL_ASSIGN_OR_RETURN(const AgentStateInfo info, PeekAgentState(blob));
    if (info.version != kStateVersion) {
      return Status::InvalidArgument("agent state: version " + std::to_string(info.version) + " (this build reads " +
                                     std::to_string(kStateVersion) + ")");
    }
    if (info.effectors != core_->effectors() || info.ablation_bits != AblationBits(config_.ablate)) {
      return Status::InvalidArgument("agent state: saved by an agent with K = " + std::to_string(info.effectors) +
                                     " and ablation bits " + std::to_string(info.ablation_bits) +
                                     ", this one has K = " + std::to_string(core_->effectors()) + " and " +
                                     std::to_string(AblationBits(config_.ablate)));
    }
    const uint64_t saved_hash = info.state_hash;
    // After the header (magic, version, K, ablation bits, saved hash): the
    // length-prefixed body, then the checksum PeekAgentState has verified.
    constexpr size_t kBodyAt = kStateHeaderBytes - 8;
    StateReader rest(blob.substr(kBodyAt, blob.size() - 8 - kBodyAt));
    std::string body;
    if (!rest.GetBytes(&body) || rest.remaining() != 0) {
      return Status::Corruption("agent state: bad length fields");
    }
    // Loading is not atomic component by component, so keep the current
    // state and put it back on any failure: the caller sees all or nothing.
    StateWriter backup;
    SaveBody(backup);
    Status st = LoadBody(body);
    if (st.ok() && StateHash() != saved_hash) {
      st = Status::FailedPrecondition("agent state: state_hash after loading is " + HexU64(StateHash()) +
                                      ", saved " + HexU64(saved_hash) +
                                      " (the trees, or the agent parameters given with saild --param, differ from those this "
                                      "state was saved with)");
    }
    if (!st.ok()) {
      const Status undo = LoadBody(backup.data());
      if (!undo.ok()) return Status::Internal("agent state: cannot restore the previous state: " + undo.ToString());
    }
    return st;
  }

 private:
  void SaveBody(StateWriter& body) const {
    core_->SaveState(body);
    mfcc_.SaveState(body);
    norm_.SaveState(body);
    body.PutF32s(last_frame_);
    // Only with context.regate_depth (docs/storage.md §9a): the window's
    // frames as heard, oldest first.
    if (config_.params.context.regate_depth != 0) {
      for (const HeardFrame& f : heard_) {
        body.PutF32s(f.scaled);
        body.PutF64(f.c0);
        body.PutF64(f.level);
      }
    }
  }
  Status LoadBody(std::string_view body) {
    StateReader r(body);
    bool ok = core_->LoadState(r) && mfcc_.LoadState(r) && norm_.LoadState(r) && r.GetF32s(last_frame_);
    if (ok && config_.params.context.regate_depth != 0) {
      for (HeardFrame& f : heard_) {
        ok = ok && r.GetF32s(f.scaled) && r.GetF64(&f.c0) && r.GetF64(&f.level);
        // +inf marks a tick without a frame; anything else not finite would
        // make the core refuse every later tick after the front end advanced.
        ok = ok && std::all_of(f.scaled.begin(), f.scaled.end(), [](float v) { return std::isfinite(v); }) &&
             !std::isnan(f.c0) && f.c0 != -std::numeric_limits<double>::infinity() && std::isfinite(f.level);
      }
    }
    if (!ok || !r.ok() || r.remaining() != 0) {
      return Status::Corruption("agent state: the body is damaged or of another layout");
    }
    return Status::Ok();
  }

  // context.regate_depth: records this tick's frame as heard (raw: the
  // extractor's frame, or null on a tick without one, which re-hears the last
  // one as the core does), then renders the window into audio_window_.
  void RegateWindow(const audio::MfccFrame* raw, std::span<const float> scaled) {
    std::rotate(heard_.begin(), heard_.begin() + 1, heard_.end());
    HeardFrame& now = heard_.back();
    std::copy(scaled.begin(), scaled.end(), now.scaled.begin());
    now.c0 = raw != nullptr ? (*raw)[0] : std::numeric_limits<double>::infinity();
    now.level = norm_.level();
    RenderRegated(heard_, norm_.level(), config_.params.context.regate_depth, audio_window_);
  }

  AgentConfig config_;
  std::unique_ptr<TwoLevelCore> core_;
  audio::MfccExtractor mfcc_;
  audio::MfccFrame silence_{};  // the normalised MFCC of digital silence
  audio::MfccNormalizer norm_;
  audio::MfccFrame last_frame_{};
  std::vector<audio::MfccFrame> frames_;
  // context.regate_depth: the window's frames as heard, oldest first, and
  // the window the core is given.
  std::vector<HeardFrame> heard_;
  std::vector<float> audio_window_;
};

}  // namespace

StatusOr<std::unique_ptr<Agent>> Agent::Open(const AgentConfig& config) {
  if (!config.memory_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(config.memory_dir, ec);
    if (ec) return Status::FromErrno(ec.value(), "memory directory " + config.memory_dir);
  }
  CoreConfig cc;
  cc.effectors = config.effectors;
  cc.ablate = config.ablate;
  cc.params = config.params;
  SAIL_ASSIGN_OR_RETURN(auto core, TwoLevelCore::Create(cc, TreeFactory(config.memory_dir, config.fs)));
  return std::unique_ptr<Agent>(new AgentImpl(config, std::move(core)));
}

}  // namespace sail::engine
