// Reading audio files for the front end: anything libsndfile reads (WAV, FLAC,
// OGG, AIFF, ...), any rate and channel count -> mono float in [-1, 1) at
// 11025 Hz, through StreamResampler. Writing 16-bit PCM WAV (the corpus).
//
// Errors (one Status, message names the file; docs/audio.md lists them):
//   missing file                  -> kNotFound
//   zero-length file              -> kInvalidArgument ("empty file (0 bytes)")
//   not a regular file            -> kInvalidArgument ("not a regular file")
//   not audio                     -> kCorruption ("not a readable audio file (...)")
//   truncated WAV                 -> kCorruption ("truncated WAV: ...")
//   zero frames                   -> kInvalidArgument ("no audio frames")
//   NaN / Inf sample              -> kCorruption ("non-finite sample (NaN/Inf) at frame N, channel C")
//   rate libsamplerate can't take -> kInvalidArgument
// libsndfile quietly shortens a RIFF/WAVE data chunk that runs past the end of
// the file; Open() walks the RIFF chunks itself and reports the cut instead.
//
// Thread-safety: an AudioFileReader is not shared between threads; the free
// functions are reentrant.
#ifndef SAIL_AUDIO_AUDIO_FILE_H_
#define SAIL_AUDIO_AUDIO_FILE_H_

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "audio/resampler.h"
#include "util/status.h"

namespace sail::audio {

struct AudioBuffer {
  std::vector<float> samples;   // mono, 11025 Hz, in [-1, 1)
  int sample_rate = 11025;      // always kSampleRate
  int source_rate = 0;          // the file's rate
  int source_channels = 0;      // the file's channel count
  int64_t source_frames = 0;    // frames read from the file
};

// Reads and converts a whole file (an AudioFileReader drained to the end).
StatusOr<AudioBuffer> ReadAudioFile(const std::string& path);

// Chunked reading: Open, then Read until *eof. The concatenated output equals
// ReadAudioFile's samples bit for bit, whatever the chunk sizes.
class AudioFileReader {
 public:
  static StatusOr<std::unique_ptr<AudioFileReader>> Open(const std::string& path);
  ~AudioFileReader();
  AudioFileReader(const AudioFileReader&) = delete;
  AudioFileReader& operator=(const AudioFileReader&) = delete;

  // Reads up to max_frames source frames (clamped to 1..65536), appends the converted samples
  // to *out and sets *eof once the file is exhausted and the resampler flushed.
  // On error the reader is unusable (further calls return the same error).
  Status Read(int64_t max_frames, std::vector<float>* out, bool* eof);

  int source_rate() const noexcept { return rate_; }
  int source_channels() const noexcept { return channels_; }
  int64_t source_frames_read() const noexcept { return frames_read_; }
  // The frame count the header announces (may exceed what is really there).
  int64_t declared_frames() const noexcept { return declared_frames_; }

 private:
  AudioFileReader() = default;

  std::string path_;
  void* file_ = nullptr;  // SNDFILE*, owned
  int rate_ = 0;
  int channels_ = 0;
  int64_t declared_frames_ = 0;
  int64_t frames_read_ = 0;
  std::unique_ptr<StreamResampler> resampler_;
  std::vector<float> chunk_;
  Status error_;
  bool eof_ = false;
};

// Converts interleaved samples held in memory (e.g. received from a client)
// the same way a file is converted.
StatusOr<std::vector<float>> ConvertToFrontEndRate(std::span<const float> interleaved,
                                                   int rate, int channels);

// Writes mono samples as a 16-bit PCM WAV (values clipped to [-1, 1), rounded
// to nearest). The file is written to PATH.tmp and renamed into place.
Status WriteWav16(const std::string& path, std::span<const float> samples, int rate);

}  // namespace sail::audio

#endif  // SAIL_AUDIO_AUDIO_FILE_H_
