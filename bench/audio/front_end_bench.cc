// Cost of the audio front end per tick, and of resampling (docs/audio.md).
//   build/release/bench/audio/audio_bench --benchmark_min_time=0.5
#include <benchmark/benchmark.h>
#include <samplerate.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "audio/context.h"
#include "audio/front_end.h"
#include "audio/mfcc.h"
#include "audio/normalizer.h"
#include "audio/resampler.h"

namespace sail::audio {
namespace {

std::vector<float> SpeechLike(size_t n, uint64_t seed) {
  // Noise modulated by a 4 Hz envelope plus a harmonic buzz: content does not
  // change the cost (fixed FFT size), but keep it speech-shaped anyway.
  std::mt19937_64 g(seed);
  std::vector<float> x(n);
  for (size_t i = 0; i < n; ++i) {
    const double t = static_cast<double>(i) / kSampleRate;
    const double env = 0.5 + 0.5 * std::sin(2 * std::numbers::pi * 4 * t);
    const double noise = static_cast<double>(g() >> 11) * 0x1.0p-53 - 0.5;
    x[i] = static_cast<float>(env * (0.3 * std::sin(2 * std::numbers::pi * 140 * t) + 0.1 * noise));
  }
  return x;
}

// One tick of the whole path: 200 samples -> MFCC frame -> normalised ->
// context vector (K = 4, 570 floats) assembled.
void BM_FrontEndTick(benchmark::State& state) {
  const auto x = SpeechLike(kSampleRate * 10, 1);
  AudioFrontEnd fe(ContextLayout{static_cast<int>(state.range(0))});
  const std::vector<float> eff(static_cast<size_t>(state.range(0)), 0.0f);
  size_t pos = 0;
  float sink = 0;
  for (auto _ : state) {
    if (pos + 200 > x.size()) pos = 0;
    fe.Tick(std::span<const float>(x.data() + pos, 200), 0, eff, 0);
    sink += fe.context()[0];
    pos += 200;
  }
  benchmark::DoNotOptimize(sink);
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FrontEndTick)->Arg(4)->Arg(3)->Unit(benchmark::kMicrosecond);

void BM_MfccFrame(benchmark::State& state) {
  const auto x = SpeechLike(kSampleRate * 10, 2);
  MfccExtractor ex;
  std::vector<MfccFrame> out;
  out.reserve(4);
  size_t pos = 0;
  for (auto _ : state) {
    if (pos + 200 > x.size()) pos = 0;
    out.clear();
    ex.Push(std::span<const float>(x.data() + pos, 200), &out);
    benchmark::DoNotOptimize(out.data());
    pos += 200;
  }
}
BENCHMARK(BM_MfccFrame)->Unit(benchmark::kMicrosecond);

void BM_NormalizeAndContext(benchmark::State& state) {
  MfccNormalizer n;
  ContextWindow w(ContextLayout{4});
  const std::vector<float> eff(4, 0.0f);
  MfccFrame f{};
  float c0 = -20;
  for (auto _ : state) {
    f[0] = c0;
    c0 = c0 > 10 ? -40 : c0 + 1;
    n.Apply(f);
    w.Push(f, 0, eff, 0);
    benchmark::DoNotOptimize(w.vector().data());
  }
}
BENCHMARK(BM_NormalizeAndContext)->Unit(benchmark::kMicrosecond);

// Resampling one second of mono input at state.range(0) Hz with converter
// state.range(1), fed in 4096-frame chunks; reported per input second.
void BM_ResampleOneSecond(benchmark::State& state) {
  const int rate = static_cast<int>(state.range(0));
  const int conv = static_cast<int>(state.range(1));
  std::mt19937_64 g(3);
  std::vector<float> x(static_cast<size_t>(rate));
  for (auto& v : x) v = static_cast<float>(static_cast<double>(g() >> 11) * 0x1.0p-53 - 0.5);
  std::vector<float> out;
  out.reserve(12000);
  for (auto _ : state) {
    auto rs = StreamResampler::Create(rate, 1, conv);
    out.clear();
    for (size_t p = 0; p < x.size(); p += 4096) {
      const size_t n = std::min<size_t>(4096, x.size() - p);
      (void)(*rs)->Process(std::span<const float>(x.data() + p, n), &out);
    }
    (void)(*rs)->Finish(&out);
    benchmark::DoNotOptimize(out.data());
  }
  state.SetLabel(src_get_name(conv));
}
BENCHMARK(BM_ResampleOneSecond)
    ->ArgsProduct({{8000, 22050, 44100}, {SRC_SINC_FASTEST, SRC_SINC_MEDIUM_QUALITY, SRC_SINC_BEST_QUALITY}})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace sail::audio

BENCHMARK_MAIN();
