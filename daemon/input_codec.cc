#include "daemon/input_codec.h"

#include <cmath>

#include "util/state_codec.h"

namespace sail::daemon {

JournalType JournalTypeOf(Input::Kind kind) noexcept {
  switch (kind) {
    case Input::Kind::kAudio: return JournalType::kAudio;
    case Input::Kind::kSilence: return JournalType::kSilence;
    case Input::Kind::kImpose: return JournalType::kImpose;
    case Input::Kind::kReward: return JournalType::kReward;
    case Input::Kind::kFreeze: return JournalType::kFreeze;
  }
  return JournalType::kSilence;  // unreachable: every kind is listed
}

JournalType JournalTypeOf(const Input& in) noexcept {
  if (in.kind == Input::Kind::kSilence && in.until_idle) return JournalType::kSilenceUntilIdle;
  return JournalTypeOf(in.kind);
}

std::string EncodeInput(const Input& in, uint64_t tick) {
  StateWriter w;
  std::string out(1, static_cast<char>(kInputPayloadVersion));
  w.PutU64(tick);
  switch (in.kind) {
    case Input::Kind::kAudio:
      w.PutF32s(in.samples);
      break;
    case Input::Kind::kSilence:
      w.PutU64(in.silence_samples);
      break;
    case Input::Kind::kImpose:
      w.PutU32(static_cast<uint32_t>(in.value));
      w.PutU32(static_cast<uint32_t>(in.ticks));
      break;
    case Input::Kind::kReward:
      w.PutU32(static_cast<uint32_t>(in.value));
      break;
    case Input::Kind::kFreeze:
      w.PutBool(in.value != 0);
      break;
  }
  out += w.data();
  return out;
}

std::string EncodeIdle(uint64_t tick, uint64_t ticks) {
  StateWriter w;
  w.PutU64(tick);
  w.PutU64(ticks);
  return std::string(1, static_cast<char>(kInputPayloadVersion)) + w.data();
}

StatusOr<DecodedRecord> DecodeInput(uint8_t type, std::string_view key, std::string_view payload) {
  auto bad = [&](const std::string& why) {
    return Status::Corruption("journal record of type " + std::to_string(type) + ": " + why);
  };
  if (payload.empty()) return bad("empty payload");
  if (static_cast<uint8_t>(payload[0]) != kInputPayloadVersion) {
    return bad("payload version " + std::to_string(static_cast<uint8_t>(payload[0])));
  }
  StateReader r(payload.substr(1));
  DecodedRecord d;
  d.input.key = std::string(key);
  if (!r.GetU64(&d.tick)) return bad("short");
  switch (static_cast<JournalType>(type)) {
    case JournalType::kAudio: {
      uint64_t n = 0;
      if (!r.GetU64(&n)) return bad("short");
      if (n > kMaxJournaledSamples || n * 4 != r.remaining()) return bad("audio length " + std::to_string(n));
      d.input.kind = Input::Kind::kAudio;
      d.input.samples.resize(static_cast<size_t>(n));
      for (float& f : d.input.samples) {
        r.GetF32(&f);
        if (!std::isfinite(f)) return bad("non-finite sample");
      }
      break;
    }
    case JournalType::kSilence:
    case JournalType::kSilenceUntilIdle:
      d.input.kind = Input::Kind::kSilence;
      d.input.until_idle = static_cast<JournalType>(type) == JournalType::kSilenceUntilIdle;
      if (!r.GetU64(&d.input.silence_samples)) return bad("short");
      break;
    case JournalType::kImpose: {
      uint32_t action = 0, ticks = 0;
      if (!r.GetU32(&action) || !r.GetU32(&ticks)) return bad("short");
      if (action > 16 || ticks < 1 || ticks > 1000000) return bad("impose out of range");
      d.input.kind = Input::Kind::kImpose;
      d.input.value = static_cast<int>(action);
      d.input.ticks = static_cast<int>(ticks);
      break;
    }
    case JournalType::kReward: {
      uint32_t v = 0;
      if (!r.GetU32(&v)) return bad("short");
      const auto value = static_cast<int32_t>(v);
      if (value != -1 && value != 1) return bad("reward " + std::to_string(value));
      d.input.kind = Input::Kind::kReward;
      d.input.value = value;
      break;
    }
    case JournalType::kFreeze: {
      bool frozen = false;
      if (!r.GetBool(&frozen)) return bad("short or not a boolean");
      d.input.kind = Input::Kind::kFreeze;
      d.input.value = frozen ? 1 : 0;
      break;
    }
    case JournalType::kIdle:
      d.idle = true;
      if (!r.GetU64(&d.idle_ticks)) return bad("short");
      break;
    default:
      return bad("unknown type");
  }
  if (!r.ok() || r.remaining() != 0) return bad("trailing bytes");
  return d;
}

}  // namespace sail::daemon
