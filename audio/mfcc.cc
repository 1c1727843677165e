#include "audio/mfcc.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace sail::audio {

double HzToMel(double hz) noexcept { return 2595.0 * std::log10(1.0 + hz / 700.0); }
double MelToHz(double mel) noexcept { return 700.0 * (std::pow(10.0, mel / 2595.0) - 1.0); }

MfccExtractor::MfccExtractor() {
  constexpr double kPi = std::numbers::pi;
  for (int n = 0; n < kFrameSize; ++n) {
    window_[n] = 0.54 - 0.46 * std::cos(2.0 * kPi * n / (kFrameSize - 1));
  }
  // Mel boundaries b_j = j mel(5512.5) / 27 and the triangles evaluated at the
  // mel value of each bin's centre frequency.
  const double top = HzToMel(kSampleRate / 2.0);
  std::array<double, kFilters + 2> b{};
  for (int j = 0; j < kFilters + 2; ++j) b[j] = j * top / (kFilters + 1);
  for (int m = 0; m < kFilters; ++m) {
    const double lo = b[m], peak = b[m + 1], hi = b[m + 2];
    filter_lo_[m] = kBins;
    filter_hi_[m] = 0;
    for (int k = 0; k < kBins; ++k) {
      const double u = HzToMel(k * static_cast<double>(kSampleRate) / kFrameSize);
      double w = 0;
      if (u > lo && u <= peak) {
        w = (u - lo) / (peak - lo);
      } else if (u > peak && u < hi) {
        w = (hi - u) / (hi - peak);
      }
      filters_[m][k] = w;
      if (w > 0) {
        filter_lo_[m] = std::min(filter_lo_[m], k);
        filter_hi_[m] = std::max(filter_hi_[m], k + 1);
      }
    }
    if (filter_hi_[m] == 0) filter_lo_[m] = 0;  // empty filter (cannot happen at 256 points)
  }
  const double norm = std::sqrt(2.0 / kFilters);
  for (int i = 0; i < kCoeffs; ++i) {
    for (int m = 0; m < kFilters; ++m) {
      dct_[i][m] = norm * std::cos(kPi * i * (m + 0.5) / kFilters);  // m here is 0-based: (m+1) - 0.5
    }
  }
  for (int k = 0; k < kFrameSize / 2; ++k) {
    twiddle_re_[k] = std::cos(-2.0 * kPi * k / kFrameSize);
    twiddle_im_[k] = std::sin(-2.0 * kPi * k / kFrameSize);
  }
  int bits = 0;
  while ((1 << bits) < kFrameSize) ++bits;
  for (int i = 0; i < kFrameSize; ++i) {
    int r = 0;
    for (int j = 0; j < bits; ++j) {
      if (i & (1 << j)) r |= 1 << (bits - 1 - j);
    }
    bitrev_[i] = r;
  }
}

void MfccExtractor::Reset() noexcept {
  prev_x_ = 0;
  ring_.fill(0);
  samples_ = 0;
  frames_ = 0;
}

void MfccExtractor::Push(std::span<const float> samples, std::vector<MfccFrame>* frames_out) {
  for (const float s : samples) {
    const double x = s;
    ring_[samples_ % kFrameSize] = x - kPreEmphasis * prev_x_;
    prev_x_ = x;
    ++samples_;
    // Frame t ends at sample 200t + 255, i.e. once samples_ == 200t + 256.
    if (samples_ >= static_cast<uint64_t>(kFrameSize) &&
        (samples_ - kFrameSize) % kHop == 0) {
      EmitFrame(frames_out);
    }
  }
}

void MfccExtractor::EmitFrame(std::vector<MfccFrame>* frames_out) {
  // The oldest sample of the frame, y[samples_ - 256], sits at ring_[samples_ % 256].
  const uint64_t start = samples_ - kFrameSize;
  for (int n = 0; n < kFrameSize; ++n) {
    const int r = bitrev_[n];
    re_[r] = ring_[(start + n) % kFrameSize] * window_[n];
    im_[r] = 0;
  }
  // Iterative radix-2 decimation-in-time FFT.
  for (int len = 2; len <= kFrameSize; len <<= 1) {
    const int half = len / 2;
    const int step = kFrameSize / len;
    for (int i = 0; i < kFrameSize; i += len) {
      for (int j = 0; j < half; ++j) {
        const double wr = twiddle_re_[j * step], wi = twiddle_im_[j * step];
        const int a = i + j, b = a + half;
        const double tr = re_[b] * wr - im_[b] * wi;
        const double ti = re_[b] * wi + im_[b] * wr;
        re_[b] = re_[a] - tr;
        im_[b] = im_[a] - ti;
        re_[a] += tr;
        im_[a] += ti;
      }
    }
  }
  std::array<double, kBins> power;
  for (int k = 0; k < kBins; ++k) power[k] = re_[k] * re_[k] + im_[k] * im_[k];
  std::array<double, kFilters> logmel;
  for (int m = 0; m < kFilters; ++m) {
    double e = 0;
    for (int k = filter_lo_[m]; k < filter_hi_[m]; ++k) e += filters_[m][k] * power[k];
    // max() also maps a NaN energy to the floor on some paths; keep NaN visible
    // instead, so bad input is never silently turned into "silence".
    logmel[m] = std::isnan(e) ? e : std::log(std::max(e, kLogFloor));
  }
  MfccFrame frame;
  for (int i = 0; i < kCoeffs; ++i) {
    double c = 0;
    for (int m = 0; m < kFilters; ++m) c += dct_[i][m] * logmel[m];
    frame[i] = static_cast<float>(c);
  }
  frames_out->push_back(frame);
  ++frames_;
}

void MfccExtractor::HashState(Hasher& h) const {
  h.UpdateString("mfcc.v1");
  h.UpdateF64(prev_x_);
  h.UpdateU64(samples_);
  h.UpdateU64(frames_);
  // The ring in stream order (oldest first), so equal histories hash equal.
  for (int n = 0; n < kFrameSize; ++n) h.UpdateF64(ring_[(samples_ + n) % kFrameSize]);
}

void MfccExtractor::SaveState(StateWriter& w) const {
  w.PutF64(prev_x_);
  w.PutF64s(ring_);
  w.PutU64(samples_);
  w.PutU64(frames_);
}

bool MfccExtractor::LoadState(StateReader& r) {
  double prev = 0;
  std::array<double, kFrameSize> ring{};
  uint64_t samples = 0, frames = 0;
  if (!r.GetF64(&prev) || !r.GetF64s(ring) || !r.GetU64(&samples) || !r.GetU64(&frames)) return false;
  prev_x_ = prev;
  ring_ = ring;
  samples_ = samples;
  frames_ = frames;
  return true;
}

std::vector<MfccFrame> ComputeMfcc(std::span<const float> samples) {
  MfccExtractor ex;
  std::vector<MfccFrame> out;
  if (samples.size() >= static_cast<size_t>(MfccExtractor::kFrameSize)) {
    out.reserve((samples.size() - MfccExtractor::kFrameSize) / MfccExtractor::kHop + 1);
  }
  ex.Push(samples, &out);
  return out;
}

}  // namespace sail::audio
