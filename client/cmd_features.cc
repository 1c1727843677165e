// sailctl features FILE [--csv] [--dump-samples F.raw]: the raw MFCC frames of
// an audio file, computed locally (no daemon). See docs/audio.md.
#include <cstdio>
#include <string>
#include <vector>

#include "audio/audio_file.h"
#include "audio/mfcc.h"
#include "client/command.h"

namespace sail::client {
namespace {

struct FeaturesArgs {
  std::string file;
  bool csv = false;
  std::string dump_samples;
};

int RunFeatures(const FeaturesArgs& a) {
  auto buf = audio::ReadAudioFile(a.file);
  if (!buf.ok()) return Fail("features: " + buf.status().ToString());
  if (!a.dump_samples.empty()) {
    // float32 little-endian, mono, 11025 Hz: the exact input of the MFCC stage.
    std::FILE* f = std::fopen(a.dump_samples.c_str(), "wb");
    if (f == nullptr) return Fail("features: cannot write " + a.dump_samples);
    const size_t n = buf->samples.size();
    const bool ok = std::fwrite(buf->samples.data(), sizeof(float), n, f) == n;
    if (std::fclose(f) != 0 || !ok) return Fail("features: write failed: " + a.dump_samples);
  }
  const std::vector<audio::MfccFrame> frames = audio::ComputeMfcc(buf->samples);
  if (a.csv) {
    // 13 comma-separated columns per frame, no header; %.9g round-trips a float.
    for (const auto& fr : frames) {
      for (int i = 0; i < audio::MfccExtractor::kCoeffs; ++i) {
        std::printf(i == 0 ? "%.9g" : ",%.9g", static_cast<double>(fr[i]));
      }
      std::printf("\n");
    }
  } else {
    // Contract: one row per frame, 13 columns. The summary and the column
    // names are '#' comment lines (numpy.loadtxt, awk and gnuplot skip them);
    // frame t starts at t * 200 / 11025 s.
    std::printf("# %s: %d Hz, %d ch, %lld frames in -> %zu samples at 11025 Hz, %zu MFCC frames\n",
                a.file.c_str(), buf->source_rate, buf->source_channels,
                static_cast<long long>(buf->source_frames), buf->samples.size(), frames.size());
    std::printf("#");
    for (int i = 0; i < audio::MfccExtractor::kCoeffs; ++i) {
      std::printf(i == 0 ? "%8s" : " %9s", ("c" + std::to_string(i)).c_str());
    }
    std::printf("\n");
    for (const auto& fr : frames) {
      for (int i = 0; i < audio::MfccExtractor::kCoeffs; ++i) {
        std::printf(i == 0 ? "%9.4f" : " %9.4f", static_cast<double>(fr[i]));
      }
      std::printf("\n");
    }
  }
  if (std::fflush(stdout) != 0) return Fail("features: cannot write to stdout");
  return kExitOk;
}

}  // namespace

void RegisterFeaturesCommand(CLI::App& app, Context& ctx) {
  auto args = std::make_shared<FeaturesArgs>();
  CLI::App* cmd = app.add_subcommand(
      "features", "print the raw MFCC frames of an audio file (13 columns, one row per frame)");
  cmd->add_option("FILE", args->file, "audio file (anything libsndfile reads)")->required();
  cmd->add_flag("--csv", args->csv, "comma-separated rows, no header");
  cmd->add_option("--dump-samples", args->dump_samples,
                  "also write the 11025 Hz mono samples as raw float32 LE to this file");
  cmd->callback([args, &ctx] { ctx.exit_code = RunFeatures(*args); });
}

}  // namespace sail::client
