#include "protocol/frame.h"

#include <cassert>
#include <cstring>

namespace sail::protocol {
namespace {

void PutU32(std::string* out, uint32_t v) {
  char b[4] = {static_cast<char>(v & 0xff), static_cast<char>((v >> 8) & 0xff),
               static_cast<char>((v >> 16) & 0xff), static_cast<char>((v >> 24) & 0xff)};
  out->append(b, 4);
}

uint32_t GetU32(const char* p) {
  const auto* u = reinterpret_cast<const unsigned char*>(p);
  return static_cast<uint32_t>(u[0]) | (static_cast<uint32_t>(u[1]) << 8) |
         (static_cast<uint32_t>(u[2]) << 16) | (static_cast<uint32_t>(u[3]) << 24);
}

}  // namespace

std::string EncodeFrame(std::string_view header, std::string_view payload) {
  assert(header.size() <= UINT32_MAX && payload.size() <= UINT32_MAX);
  std::string out;
  out.reserve(kFramePrefixBytes + header.size() + payload.size());
  PutU32(&out, static_cast<uint32_t>(header.size()));
  PutU32(&out, static_cast<uint32_t>(payload.size()));
  out.append(header);
  out.append(payload);
  return out;
}

void FrameDecoder::Append(const char* data, size_t size) {
  if (failed_) return;
  // Compact before growing so the buffer stays about one frame large.
  if (pos_ > 0 && pos_ == buf_.size()) {
    buf_.clear();
    pos_ = 0;
  } else if (pos_ > 64 * 1024 && pos_ * 2 > buf_.size()) {
    buf_.erase(0, pos_);
    pos_ = 0;
  }
  buf_.append(data, size);
}

std::optional<Frame> FrameDecoder::Next(WireError* error) {
  if (failed_) {
    *error = {WireCode::kBadFrame, "stream already failed"};
    return std::nullopt;
  }
  const size_t avail = buf_.size() - pos_;
  if (avail < kFramePrefixBytes) return std::nullopt;
  const uint32_t header_len = GetU32(buf_.data() + pos_);
  const uint32_t payload_len = GetU32(buf_.data() + pos_ + 4);
  if (header_len == 0) {
    failed_ = true;
    *error = {WireCode::kBadFrame, "frame header length is 0 (a frame needs a JSON header)"};
    return std::nullopt;
  }
  if (header_len > limits_.max_header) {
    failed_ = true;
    *error = {WireCode::kBadFrame, "frame header of " + std::to_string(header_len) +
                                       " bytes exceeds the cap of " +
                                       std::to_string(limits_.max_header)};
    return std::nullopt;
  }
  if (payload_len > limits_.max_payload) {
    failed_ = true;
    *error = {WireCode::kBadFrame, "frame payload of " + std::to_string(payload_len) +
                                       " bytes exceeds the cap of " +
                                       std::to_string(limits_.max_payload)};
    return std::nullopt;
  }
  const size_t total = kFramePrefixBytes + size_t{header_len} + size_t{payload_len};
  if (avail < total) return std::nullopt;
  Frame f;
  const char* p = buf_.data() + pos_ + kFramePrefixBytes;
  f.header.assign(p, header_len);
  f.payload.assign(p + header_len, payload_len);
  pos_ += total;
  return f;
}

}  // namespace sail::protocol
