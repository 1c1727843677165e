// Framing of the sail protocol (docs/protocol.md, "Framing").
//
// A frame is
//   u32 LE  header_len   1 .. limits.max_header
//   u32 LE  payload_len  0 .. limits.max_payload
//   header_len bytes     a UTF-8 JSON object (the message)
//   payload_len bytes    raw binary payload (PCM audio, a PNG), never base64
// Both lengths are checked the moment the 8-byte prefix is complete, before any
// body byte is buffered, so an oversized frame costs the daemon 8 bytes.
//
// Thread-safety: a FrameDecoder belongs to one session (one thread).
#ifndef SAIL_PROTOCOL_FRAME_H_
#define SAIL_PROTOCOL_FRAME_H_

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "protocol/wire_error.h"

namespace sail::protocol {

inline constexpr size_t kFramePrefixBytes = 8;
// Client -> daemon caps (the daemon's per-client buffer never holds more than
// one frame of at most 8 + kMaxRequestHeader + kMaxRequestPayload bytes).
inline constexpr uint32_t kMaxRequestHeader = 64 * 1024;
inline constexpr uint32_t kMaxRequestPayload = 8 * 1024 * 1024;
// Daemon -> client caps (replies may carry a PNG).
inline constexpr uint32_t kMaxReplyHeader = 16 * 1024 * 1024;
inline constexpr uint32_t kMaxReplyPayload = 64 * 1024 * 1024;

struct FrameLimits {
  uint32_t max_header = kMaxRequestHeader;
  uint32_t max_payload = kMaxRequestPayload;
};

struct Frame {
  std::string header;   // JSON text
  std::string payload;  // raw bytes
};

// Encodes one frame. REQUIRES: header and payload sizes fit in u32.
std::string EncodeFrame(std::string_view header, std::string_view payload = {});

// Incremental decoder: Append() bytes as they arrive, then call Next() until it
// returns no frame. After an error the decoder stays failed (the connection
// must be closed: the byte stream cannot be resynchronised).
class FrameDecoder {
 public:
  explicit FrameDecoder(FrameLimits limits = {}) : limits_(limits) {}

  void Append(const char* data, size_t size);
  // Returns a complete frame, or nullopt if more bytes are needed.
  // On a framing violation sets *error (code bad_frame) and returns nullopt.
  std::optional<Frame> Next(WireError* error);

  bool failed() const noexcept { return failed_; }
  // Bytes received but not yet returned as frames.
  size_t buffered() const noexcept { return buf_.size() - pos_; }
  // True when part of a frame (e.g. a prefix with no body) is buffered.
  bool mid_frame() const noexcept { return buffered() > 0; }

 private:
  FrameLimits limits_;
  std::string buf_;
  size_t pos_ = 0;
  bool failed_ = false;
};

}  // namespace sail::protocol

#endif  // SAIL_PROTOCOL_FRAME_H_
