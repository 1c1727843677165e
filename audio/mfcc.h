// Streaming MFCC front end of sail, in exactly this convention (docs/audio.md):
//   1. pre-emphasis on the stream: y[n] = x[n] - 0.97 x[n-1], x[-1] = 0;
//   2. frame t is y[200t .. 200t+255]; Hamming w[n] = 0.54 - 0.46 cos(2 pi n / 255);
//   3. 256-point FFT, power P[k] = |X[k]|^2, k = 0..128;
//   4. 26 triangular mel filters, boundaries b_j = j mel(5512.5) / 27, j = 0..27,
//      filter m weighs bin k by the triangle (b_{m-1}, b_m, b_{m+1}) evaluated at
//      u = mel(k 11025 / 256), mel(f) = 2595 log10(1 + f / 700);
//   5. L_m = ln(max(sum_k w_m[k] P[k], 1e-10));
//   6. c_i = sqrt(2/26) sum_{m=1..26} L_m cos(pi i (m - 0.5) / 26), i = 0..12.
// Frames are emitted only when complete (no padding). All arithmetic is in
// double; the output is rounded to float once, at the end.
//
// Thread-safety: an MfccExtractor is not shared between threads; the free
// functions are pure.
#ifndef SAIL_AUDIO_MFCC_H_
#define SAIL_AUDIO_MFCC_H_

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "util/hash.h"
#include "util/state_codec.h"

namespace sail::audio {

// The front end's sample rate (one tick = kHop samples = 18.14 ms).
inline constexpr int kSampleRate = 11025;

using MfccFrame = std::array<float, 13>;

// mel(f) = 2595 log10(1 + f / 700) and its inverse.
double HzToMel(double hz) noexcept;
double MelToHz(double mel) noexcept;

class MfccExtractor {
 public:
  static constexpr int kCoeffs = 13;
  static constexpr int kFrameSize = 256;
  static constexpr int kHop = 200;
  static constexpr int kFilters = 26;
  static constexpr int kBins = kFrameSize / 2 + 1;  // 129
  static constexpr double kPreEmphasis = 0.97;
  static constexpr double kLogFloor = 1e-10;

  MfccExtractor();

  // Consumes `samples` (mono, 11025 Hz, any count, including 0) and appends
  // every frame that became complete to *frames_out (never clears it). The
  // result does not depend on how a stream is split into calls: Push(a+b)
  // equals Push(a); Push(b), bit for bit. Feeding kHop samples per call
  // yields exactly one frame per call from the 2nd call on.
  // Allocation-free except for frames_out's own growth (reserve it).
  // REQUIRES: frames_out != nullptr. Samples should be finite: a NaN/Inf makes
  // the frames that contain it NaN (callers validate input; ReadAudioFile does).
  void Push(std::span<const float> samples, std::vector<MfccFrame>* frames_out);

  // Back to the freshly constructed state (x[-1] = 0, no samples seen).
  void Reset() noexcept;

  uint64_t samples_pushed() const noexcept { return samples_; }
  uint64_t frames_emitted() const noexcept { return frames_; }

  // Feeds the streaming state (previous sample, ring of the last 256
  // pre-emphasised samples in stream order, counters) into h.
  void HashState(Hasher& h) const;
  // The streaming state (previous sample, ring, counters) as bytes, and back.
  // LoadState returns false (state unchanged) if the bytes are short/damaged.
  void SaveState(StateWriter& w) const;
  bool LoadState(StateReader& r);

  // The filter bank weight of filter m (0-based, 0..25) on bin k (0..128).
  double FilterWeight(int m, int k) const noexcept { return filters_[m][k]; }

 private:
  void EmitFrame(std::vector<MfccFrame>* frames_out);

  // Constant tables (built in the constructor).
  std::array<double, kFrameSize> window_{};
  std::array<std::array<double, kBins>, kFilters> filters_{};
  std::array<int, kFilters> filter_lo_{};  // first bin with a non-zero weight
  std::array<int, kFilters> filter_hi_{};  // one past the last
  std::array<std::array<double, kFilters>, kCoeffs> dct_{};
  std::array<double, kFrameSize / 2> twiddle_re_{};
  std::array<double, kFrameSize / 2> twiddle_im_{};
  std::array<int, kFrameSize> bitrev_{};

  // Streaming state.
  double prev_x_ = 0;                         // x[n-1]
  std::array<double, kFrameSize> ring_{};     // y[n] at ring_[n % 256]
  uint64_t samples_ = 0;                      // samples pushed so far
  uint64_t frames_ = 0;                       // frames emitted so far

  // Scratch (kept as members so Push does not allocate).
  std::array<double, kFrameSize> re_{};
  std::array<double, kFrameSize> im_{};
};

// Convenience: the MFCC frames of a whole signal (a fresh extractor).
std::vector<MfccFrame> ComputeMfcc(std::span<const float> samples);

}  // namespace sail::audio

#endif  // SAIL_AUDIO_MFCC_H_
