#include "audio/audio_file.h"

#include <sndfile.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include "audio/mfcc.h"

namespace sail::audio {
namespace {

constexpr int64_t kReadChunkFrames = 4096;
constexpr int64_t kMaxReadFrames = 1 << 16;  // per Read() call

uint32_t Le32(const unsigned char* p) {
  return static_cast<uint32_t>(p[0]) | static_cast<uint32_t>(p[1]) << 8 |
         static_cast<uint32_t>(p[2]) << 16 | static_cast<uint32_t>(p[3]) << 24;
}

// libsndfile quietly shortens a RIFF/WAVE 'data' chunk that runs past the end
// of the file. We want a cut-off file reported, so walk the chunks ourselves.
// Returns OK for anything that is not RIFF/WAVE.
Status CheckWavNotTruncated(const std::string& path, int64_t file_size) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f == nullptr) return Status::FromErrno(errno, path);
  unsigned char hdr[12];
  Status st;
  if (std::fread(hdr, 1, 12, f) == 12 && std::memcmp(hdr, "RIFF", 4) == 0 &&
      std::memcmp(hdr + 8, "WAVE", 4) == 0) {
    int64_t pos = 12;
    unsigned char ch[8];
    while (std::fread(ch, 1, 8, f) == 8) {
      const uint32_t size = Le32(ch + 4);
      pos += 8;
      if (std::memcmp(ch, "data", 4) == 0) {
        // 0 and ~4 GiB are the "length unknown" markers of streaming writers.
        const bool unknown = size == 0 || size >= 0x7FFFF000u;
        if (!unknown && pos + static_cast<int64_t>(size) > file_size) {
          st = Status::Corruption(path + ": truncated WAV: data chunk declares " +
                                  std::to_string(size) + " bytes, only " +
                                  std::to_string(file_size - pos) + " present");
        }
        break;
      }
      pos += static_cast<int64_t>(size) + (size & 1);
      if (pos > file_size) {
        st = Status::Corruption(path + ": truncated WAV: chunk '" +
                                std::string(reinterpret_cast<char*>(ch), 4) +
                                "' runs past the end of the file");
        break;
      }
      if (std::fseek(f, static_cast<long>(pos), SEEK_SET) != 0) break;
    }
  }
  std::fclose(f);
  return st;
}

}  // namespace

AudioFileReader::~AudioFileReader() {
  if (file_ != nullptr) sf_close(static_cast<SNDFILE*>(file_));
}

StatusOr<std::unique_ptr<AudioFileReader>> AudioFileReader::Open(const std::string& path) {
  struct stat sb;
  if (::stat(path.c_str(), &sb) != 0) {
    if (errno == ENOENT) return Status::NotFound(path + ": no such file");
    return Status::FromErrno(errno, path);
  }
  if (!S_ISREG(sb.st_mode)) return Status::InvalidArgument(path + ": not a regular file");
  if (sb.st_size == 0) return Status::InvalidArgument(path + ": empty file (0 bytes)");
  SAIL_RETURN_IF_ERROR(CheckWavNotTruncated(path, static_cast<int64_t>(sb.st_size)));

  SF_INFO info{};
  SNDFILE* sf = sf_open(path.c_str(), SFM_READ, &info);
  if (sf == nullptr) {
    return Status::Corruption(path + ": not a readable audio file (" + sf_strerror(nullptr) + ")");
  }
  std::unique_ptr<AudioFileReader> r(new AudioFileReader());
  r->path_ = path;
  r->file_ = sf;
  r->rate_ = info.samplerate;
  r->channels_ = info.channels;
  r->declared_frames_ = info.frames;
  if (info.frames <= 0) return Status::InvalidArgument(path + ": no audio frames");
  auto rs = StreamResampler::Create(info.samplerate, info.channels);
  if (!rs.ok()) return rs.status().WithContext(path);
  r->resampler_ = std::move(rs).value();
  return r;
}

Status AudioFileReader::Read(int64_t max_frames, std::vector<float>* out, bool* eof) {
  *eof = false;
  if (!error_.ok()) return error_;
  if (eof_) {
    *eof = true;
    return Status::Ok();
  }
  // Clamp: the chunk buffer is max_frames * channels floats, and a caller's
  // "read everything" (INT64_MAX) must not become a huge allocation.
  max_frames = std::clamp<int64_t>(max_frames, 1, kMaxReadFrames);
  SNDFILE* sf = static_cast<SNDFILE*>(file_);
  chunk_.resize(static_cast<size_t>(max_frames) * channels_);
  const sf_count_t got = sf_readf_float(sf, chunk_.data(), max_frames);
  if (got < 0 || sf_error(sf) != SF_ERR_NO_ERROR) {
    error_ = Status::Corruption(path_ + ": read error after frame " + std::to_string(frames_read_) +
                                ": " + sf_strerror(sf));
    return error_;
  }
  const size_t n = static_cast<size_t>(got) * channels_;
  for (size_t i = 0; i < n; ++i) {
    if (!std::isfinite(chunk_[i])) {
      error_ = Status::Corruption(path_ + ": non-finite sample (NaN/Inf) at frame " +
                                  std::to_string(frames_read_ + static_cast<int64_t>(i / channels_)) +
                                  ", channel " + std::to_string(i % channels_));
      return error_;
    }
  }
  Status st = resampler_->Process(std::span<const float>(chunk_.data(), n), out);
  if (!st.ok()) {
    error_ = st.WithContext(path_);
    return error_;
  }
  frames_read_ += got;
  if (got < max_frames) {
    if (frames_read_ == 0) {
      error_ = Status::InvalidArgument(path_ + ": no audio frames");
      return error_;
    }
    st = resampler_->Finish(out);
    if (!st.ok()) {
      error_ = st.WithContext(path_);
      return error_;
    }
    eof_ = true;
    *eof = true;
  }
  return Status::Ok();
}

StatusOr<AudioBuffer> ReadAudioFile(const std::string& path) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<AudioFileReader> r, AudioFileReader::Open(path));
  AudioBuffer buf;
  buf.source_rate = r->source_rate();
  buf.source_channels = r->source_channels();
  // Reserve from the header's frame count, but never trust a (possibly
  // corrupt) header with more than ~100 minutes' worth up front.
  const double expected =
      static_cast<double>(r->declared_frames()) * kSampleRate / r->source_rate() + 64;
  buf.samples.reserve(static_cast<size_t>(std::min(expected, 64.0 * 1024 * 1024)));
  bool eof = false;
  while (!eof) SAIL_RETURN_IF_ERROR(r->Read(kReadChunkFrames, &buf.samples, &eof));
  buf.source_frames = r->source_frames_read();
  return buf;
}

StatusOr<std::vector<float>> ConvertToFrontEndRate(std::span<const float> interleaved, int rate,
                                                   int channels) {
  SAIL_ASSIGN_OR_RETURN(std::unique_ptr<StreamResampler> rs, StreamResampler::Create(rate, channels));
  std::vector<float> out;
  SAIL_RETURN_IF_ERROR(rs->Process(interleaved, &out));
  SAIL_RETURN_IF_ERROR(rs->Finish(&out));
  return out;
}

Status WriteWav16(const std::string& path, std::span<const float> samples, int rate) {
  if (rate <= 0) return Status::InvalidArgument("bad sample rate " + std::to_string(rate));
  if (samples.size() > 0x3FFFFFF0u) return Status::InvalidArgument(path + ": too many samples for WAV");
  // A plain 44-byte RIFF/WAVE header written by hand: the bytes depend only on
  // the samples (no tool strings or timestamps), so corpora are reproducible.
  const uint32_t data_bytes = static_cast<uint32_t>(samples.size() * 2);
  std::string bytes;
  bytes.reserve(44 + data_bytes);
  auto u32 = [&](uint32_t v) {
    for (int i = 0; i < 4; ++i) bytes.push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
  };
  auto u16 = [&](uint16_t v) {
    bytes.push_back(static_cast<char>(v & 0xFF));
    bytes.push_back(static_cast<char>(v >> 8));
  };
  bytes += "RIFF";
  u32(36 + data_bytes);
  bytes += "WAVEfmt ";
  u32(16);
  u16(1);  // PCM
  u16(1);  // mono
  u32(static_cast<uint32_t>(rate));
  u32(static_cast<uint32_t>(rate) * 2);
  u16(2);
  u16(16);
  bytes += "data";
  u32(data_bytes);
  for (const float s : samples) {
    const double v = std::isfinite(s) ? std::round(static_cast<double>(s) * 32768.0) : 0.0;
    const int q = static_cast<int>(std::clamp(v, -32768.0, 32767.0));
    u16(static_cast<uint16_t>(static_cast<int16_t>(q)));
  }
  const std::string tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
  if (f == nullptr) return Status::FromErrno(errno, tmp);
  const bool ok = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
  const int werr = errno;
  if (std::fclose(f) != 0 || !ok) {
    const int err = ok ? errno : werr;
    std::remove(tmp.c_str());
    return Status::FromErrno(err, tmp);
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    const int err = errno;
    std::remove(tmp.c_str());
    return Status::FromErrno(err, path);
  }
  return Status::Ok();
}

}  // namespace sail::audio
