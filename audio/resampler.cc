#include "audio/resampler.h"

#include <samplerate.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "audio/mfcc.h"

namespace sail::audio {
namespace {

constexpr size_t kOutBufFrames = 4096;

inline float ClampSample(float v) noexcept {
  // [-1, 1): the largest float below 1.
  constexpr float kMax = 0.99999994f;
  return std::clamp(v, -1.0f, kMax);
}

}  // namespace

int DefaultConverter() noexcept { return SRC_SINC_MEDIUM_QUALITY; }

StatusOr<std::unique_ptr<StreamResampler>> StreamResampler::Create(int input_rate, int channels,
                                                                   int converter) {
  if (input_rate < kMinRate || input_rate > kMaxRate) {
    return Status::InvalidArgument("sample rate " + std::to_string(input_rate) +
                                   " Hz cannot be converted to 11025 Hz (supported: " +
                                   std::to_string(kMinRate) + ".." + std::to_string(kMaxRate) + ")");
  }
  if (channels < 1 || channels > kMaxChannels) {
    return Status::InvalidArgument("channel count " + std::to_string(channels) +
                                   " out of range 1.." + std::to_string(kMaxChannels));
  }
  if (src_get_name(converter) == nullptr) {
    return Status::InvalidArgument("unknown libsamplerate converter " + std::to_string(converter));
  }
  const double ratio = static_cast<double>(kSampleRate) / input_rate;
  if (!src_is_valid_ratio(ratio)) {
    return Status::InvalidArgument("resampling ratio " + std::to_string(ratio) +
                                   " outside libsamplerate's limits");
  }
  void* state = nullptr;
  if (input_rate != kSampleRate) {
    int err = 0;
    // Always one channel: we mix down before filtering (cheaper, and the
    // result is the same as filtering each channel then averaging, up to rounding).
    state = src_new(converter, 1, &err);
    if (state == nullptr) {
      return Status::Internal(std::string("libsamplerate: ") + src_strerror(err));
    }
  }
  return std::unique_ptr<StreamResampler>(new StreamResampler(input_rate, channels, state));
}

StreamResampler::StreamResampler(int rate, int channels, void* state)
    : rate_(rate), channels_(channels), state_(state),
      ratio_(static_cast<double>(kSampleRate) / rate) {
  if (state_ != nullptr) {
    block_.reserve(kBlockFrames);
    outbuf_.resize(kOutBufFrames);
  }
}

StreamResampler::~StreamResampler() {
  if (state_ != nullptr) src_delete(static_cast<SRC_STATE*>(state_));
}

Status StreamResampler::Process(std::span<const float> interleaved, std::vector<float>* out) {
  if (finished_) return Status::FailedPrecondition("resampler already finished");
  if (interleaved.size() % static_cast<size_t>(channels_) != 0) {
    return Status::InvalidArgument("chunk of " + std::to_string(interleaved.size()) +
                                   " samples is not a whole number of " +
                                   std::to_string(channels_) + "-channel frames");
  }
  for (size_t i = 0; i < interleaved.size(); ++i) {
    if (!std::isfinite(interleaved[i])) {
      return Status::InvalidArgument("non-finite sample at frame " +
                                     std::to_string(in_frames_ + i / channels_));
    }
  }
  const size_t frames = interleaved.size() / channels_;
  for (size_t f = 0; f < frames; ++f) {
    float mono;
    if (channels_ == 1) {
      mono = interleaved[f];
    } else {
      double s = 0;
      for (int c = 0; c < channels_; ++c) s += interleaved[f * channels_ + c];
      mono = static_cast<float>(s / channels_);
    }
    if (state_ == nullptr) {
      out->push_back(ClampSample(mono));
      ++out_frames_;
    } else {
      block_.push_back(mono);
      if (block_.size() == static_cast<size_t>(kBlockFrames)) {
        SAIL_RETURN_IF_ERROR(RunBlock(false, out));
      }
    }
  }
  in_frames_ += frames;
  return Status::Ok();
}

Status StreamResampler::RunBlock(bool end_of_input, std::vector<float>* out) {
  SRC_STATE* st = static_cast<SRC_STATE*>(state_);
  size_t pos = 0;
  for (;;) {
    SRC_DATA d{};
    d.data_in = block_.data() + pos;
    d.input_frames = static_cast<long>(block_.size() - pos);
    d.data_out = outbuf_.data();
    d.output_frames = static_cast<long>(outbuf_.size());
    d.end_of_input = end_of_input ? 1 : 0;
    d.src_ratio = ratio_;
    const int err = src_process(st, &d);
    if (err != 0) return Status::Internal(std::string("libsamplerate: ") + src_strerror(err));
    for (long i = 0; i < d.output_frames_gen; ++i) out->push_back(ClampSample(outbuf_[i]));
    out_frames_ += static_cast<uint64_t>(d.output_frames_gen);
    pos += static_cast<size_t>(d.input_frames_used);
    if (pos >= block_.size()) {
      // All input consumed; at the end keep draining until the tail is out.
      if (!end_of_input || d.output_frames_gen == 0) break;
    } else if (d.input_frames_used == 0 && d.output_frames_gen == 0) {
      return Status::Internal("libsamplerate made no progress");
    }
  }
  block_.clear();
  return Status::Ok();
}

Status StreamResampler::Finish(std::vector<float>* out) {
  if (finished_) return Status::FailedPrecondition("resampler already finished");
  finished_ = true;
  if (state_ == nullptr) return Status::Ok();
  return RunBlock(true, out);
}

}  // namespace sail::audio
