// The input journal's payload encoding (docs/storage.md §9b): every learning
// input the daemon acknowledges is first appended to storage::Journal as one
// record, type = JournalType below, key = the input's idempotency key, and
// payload = EncodeInput(). On restart DecodeInput() turns each record back
// into the same Input, which the tick loop applies through the same code path
// as a live one, so a replay is bit-identical.
//
// Payload format (version 1, little-endian; the record itself is framed and
// checksummed by the journal):
//   u8 version (= 1) | u64 tick (the agent's tick when the loop applied it:
//   replay applies it before running that tick, so inputs interleave with
//   ticks exactly as they did live), then by type:
//     kAudio:   u64 n | n x f32 (bit patterns; finite, 11025 Hz mono)
//     kSilence: u64 samples
//     kSilenceUntilIdle: u64 samples (the most it may run; Input::until_idle)
//     kImpose:  u32 action (0..16) | u32 ticks (1..1000000, the protocol's range)
//     kReward:  i32 value (-1 or +1)
//     kFreeze:  u8 frozen (0 = unfreeze, 1 = freeze)
//     kIdle:    u64 ticks (realtime ticks that ran with no input: silence)
//
// Thread-safety: pure functions. Failure: DecodeInput returns kCorruption for
// a payload that is short, long, of an unknown version or type, or holds a
// value no live input could have had; it never crashes on any bytes.
#ifndef SAIL_DAEMON_INPUT_CODEC_H_
#define SAIL_DAEMON_INPUT_CODEC_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "daemon/tick_loop.h"
#include "util/status.h"

namespace sail::daemon {

enum class JournalType : uint8_t {
  kAudio = 1,
  kSilence = 2,
  kImpose = 3,
  kReward = 4,
  kFreeze = 5,
  kIdle = 6,  // realtime ticks without input (replayed as that many ticks of silence)
  kSilenceUntilIdle = 7,  // a silence that ends when the arm goes idle (protocol "until": "idle")
};

inline constexpr uint8_t kInputPayloadVersion = 1;
inline constexpr uint64_t kMaxJournaledSamples = 11025ull * 600;  // one input: at most 10 minutes of audio

// The journal type for a live input kind (kSilence for a silence of either
// form), and for an input (kSilenceUntilIdle for an "until idle" silence).
JournalType JournalTypeOf(Input::Kind kind) noexcept;
JournalType JournalTypeOf(const Input& in) noexcept;

// The payload of `in` (kind, samples / silence_samples / value / ticks).
// REQUIRES: `in` was validated by the handler (values in range).
std::string EncodeInput(const Input& in, uint64_t tick);
// The payload of a realtime idle record of `ticks` ticks starting at `tick`.
std::string EncodeIdle(uint64_t tick, uint64_t ticks);

// What one journal record decodes to: an Input (key filled from `key`, done
// empty), or for kIdle the number of idle ticks.
struct DecodedRecord {
  uint64_t tick = 0;        // when it was applied
  bool idle = false;
  uint64_t idle_ticks = 0;  // idle only
  Input input;              // otherwise
};
StatusOr<DecodedRecord> DecodeInput(uint8_t type, std::string_view key, std::string_view payload);

}  // namespace sail::daemon

#endif  // SAIL_DAEMON_INPUT_CODEC_H_
