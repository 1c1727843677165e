// Streaming conversion of interleaved float audio at any rate and channel count
// to mono float at 11025 Hz (libsamplerate, SRC_SINC_MEDIUM_QUALITY).
//
// Streaming guarantee: the output depends only on the concatenation of the
// input chunks, never on how it was split. Channels are first mixed down (the
// mean of the channels, in double, rounded to float), the mono samples are
// collected into fixed blocks of kBlockFrames and libsamplerate's full
// src_process API is called once per complete block (and once with
// end_of_input at Finish()), with a fixed output buffer. So the sequence of
// calls libsamplerate sees is the same for every chunking, bit for bit.
// Mono input at exactly 11025 Hz passes through unchanged (no filtering).
// Output is clamped to [-1, 1) (the sinc filter can overshoot full scale).
//
// Thread-safety: not shared between threads.
#ifndef SAIL_AUDIO_RESAMPLER_H_
#define SAIL_AUDIO_RESAMPLER_H_

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "util/status.h"

namespace sail::audio {

// The libsamplerate converter used by the front end (see docs/audio.md for the
// cost/quality measurements behind the choice).
int DefaultConverter() noexcept;  // SRC_SINC_MEDIUM_QUALITY

class StreamResampler {
 public:
  static constexpr int kBlockFrames = 1024;   // mono frames per src_process block
  static constexpr int kMinRate = 44;         // 11025 / 256 rounded up (libsamplerate ratio limit)
  static constexpr int kMaxRate = 1536000;    // beyond this a rate is not audio
  static constexpr int kMaxChannels = 1024;

  // kInvalidArgument for rate outside [kMinRate, kMaxRate], channels outside
  // [1, kMaxChannels], or a converter libsamplerate does not know;
  // kInternal if libsamplerate fails to initialise.
  static StatusOr<std::unique_ptr<StreamResampler>> Create(int input_rate, int channels,
                                                           int converter = DefaultConverter());
  ~StreamResampler();
  StreamResampler(const StreamResampler&) = delete;
  StreamResampler& operator=(const StreamResampler&) = delete;

  // Consumes interleaved frames (size must be a multiple of channels()) and
  // appends the mono 11025 Hz samples that became available to *out.
  // kInvalidArgument if the size is not a multiple of channels or a sample is
  // not finite (nothing is consumed then); kFailedPrecondition after Finish().
  Status Process(std::span<const float> interleaved, std::vector<float>* out);

  // Flushes the filter's tail into *out. After Finish() only Process()
  // errors; the total output is then about input_frames * 11025 / rate.
  Status Finish(std::vector<float>* out);

  int input_rate() const noexcept { return rate_; }
  int channels() const noexcept { return channels_; }
  bool passthrough() const noexcept { return state_ == nullptr; }
  uint64_t input_frames() const noexcept { return in_frames_; }
  uint64_t output_frames() const noexcept { return out_frames_; }

 private:
  StreamResampler(int rate, int channels, void* state);
  Status RunBlock(bool end_of_input, std::vector<float>* out);

  int rate_;
  int channels_;
  void* state_;                // SRC_STATE*, owned; null = passthrough
  double ratio_;
  std::vector<float> block_;   // collected mono input, < kBlockFrames frames between calls
  std::vector<float> outbuf_;  // fixed-size src output buffer
  uint64_t in_frames_ = 0;
  uint64_t out_frames_ = 0;
  bool finished_ = false;
};

}  // namespace sail::audio

#endif  // SAIL_AUDIO_RESAMPLER_H_
