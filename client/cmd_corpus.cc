// sailctl corpus synth | summary: the built-in espeak-ng corpus and a features
// summary of any LABEL_SPEAKER_REP corpus directory. See docs/audio.md.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "audio/audio_file.h"
#include "audio/corpus.h"
#include "audio/mfcc.h"
#include "client/command.h"

namespace sail::client {
namespace {

struct SynthArgs {
  std::string out;
  int speakers = 10;
  int reps = 5;
  std::string words;
  uint64_t seed = 1;
};

int RunSynth(const SynthArgs& a) {
  audio::CorpusOptions o;
  o.out_dir = a.out;
  o.speakers = a.speakers;
  o.reps = a.reps;
  o.seed = a.seed;
  if (!a.words.empty()) {
    std::stringstream ss(a.words);
    std::string w;
    while (std::getline(ss, w, ',')) o.words.push_back(w);
    if (o.words.empty()) return Fail("corpus synth: --words is empty");
  }
  auto list = audio::SynthesizeCorpus(o);
  if (!list.ok()) return Fail("corpus synth: " + list.status().ToString());
  int64_t samples = 0;
  for (const auto& u : *list) samples += u.samples;
  std::printf("corpus synth: %zu files (%d speakers x %d reps x %zu words), %.1f s of audio in %s\n",
              list->size(), o.speakers, o.reps,
              o.words.empty() ? audio::DefaultCorpusWords().size() : o.words.size(),
              static_cast<double>(samples) / audio::kSampleRate, a.out.c_str());
  return kExitOk;
}

struct SummaryArgs {
  std::string dir;
  bool json = false;
};

int RunSummary(const SummaryArgs& a) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(a.dir, ec)) return Fail("corpus summary: " + a.dir + ": not a directory");
  std::vector<std::string> names;
  // The error_code forms throughout: a range-for's ++ and is_regular_file()
  // without one throw filesystem_error (a crash here) on an I/O error.
  fs::directory_iterator it(a.dir, ec);
  for (; !ec && it != fs::directory_iterator(); it.increment(ec)) {
    std::error_code fec;
    if (!it->is_regular_file(fec)) continue;
    const std::string n = it->path().filename().string();
    const std::string ext = it->path().extension().string();
    if (ext == ".tsv" || ext == ".txt" || ext == ".tmp") continue;
    if (audio::ParseCorpusFileName(n)) names.push_back(n);
  }
  if (ec) return Fail("corpus summary: " + a.dir + ": " + ec.message());
  if (names.empty()) return Fail("corpus summary: " + a.dir + ": no LABEL_SPEAKER_REP audio files");
  std::sort(names.begin(), names.end());

  constexpr int kC = audio::MfccExtractor::kCoeffs;
  std::vector<double> sum(kC, 0), sum2(kC, 0), lo(kC, INFINITY), hi(kC, -INFINITY);
  uint64_t total_frames = 0;
  double total_seconds = 0;
  std::map<std::string, int> per_label, per_speaker;
  nlohmann::json files = nlohmann::json::array();
  if (!a.json) std::printf("%-28s %-10s %-8s %4s %7s %6s\n", "file", "label", "speaker", "rep", "dur_s", "frames");
  for (const auto& n : names) {
    const auto cn = *audio::ParseCorpusFileName(n);
    auto buf = audio::ReadAudioFile(a.dir + "/" + n);
    if (!buf.ok()) return Fail("corpus summary: " + buf.status().ToString());
    const auto frames = audio::ComputeMfcc(buf->samples);
    const double dur = static_cast<double>(buf->samples.size()) / audio::kSampleRate;
    for (const auto& f : frames) {
      for (int i = 0; i < kC; ++i) {
        const double v = f[i];
        sum[i] += v;
        sum2[i] += v * v;
        lo[i] = std::min(lo[i], v);
        hi[i] = std::max(hi[i], v);
      }
    }
    total_frames += frames.size();
    total_seconds += dur;
    ++per_label[cn.label];
    ++per_speaker[cn.speaker];
    if (a.json) {
      files.push_back({{"file", n}, {"label", cn.label}, {"speaker", cn.speaker}, {"rep", cn.rep},
                       {"seconds", dur}, {"frames", frames.size()}});
    } else {
      std::printf("%-28s %-10s %-8s %4d %7.3f %6zu\n", n.c_str(), cn.label.c_str(),
                  cn.speaker.c_str(), cn.rep, dur, frames.size());
    }
  }
  std::vector<double> mean(kC, 0), sd(kC, 0);
  for (int i = 0; i < kC; ++i) {
    if (total_frames == 0) {
      lo[i] = hi[i] = 0;
      continue;
    }
    mean[i] = sum[i] / static_cast<double>(total_frames);
    sd[i] = std::sqrt(std::max(0.0, sum2[i] / static_cast<double>(total_frames) - mean[i] * mean[i]));
  }
  if (a.json) {
    nlohmann::json j;
    j["files"] = files;
    j["count"] = names.size();
    j["labels"] = per_label;
    j["speakers"] = per_speaker;
    j["seconds"] = total_seconds;
    j["frames"] = total_frames;
    j["mfcc"] = {{"mean", mean}, {"std", sd}, {"min", lo}, {"max", hi}};
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("\n%zu files, %zu labels, %zu speakers, %.2f s, %llu MFCC frames\n", names.size(),
                per_label.size(), per_speaker.size(), total_seconds,
                static_cast<unsigned long long>(total_frames));
    std::printf("%-5s", "");
    for (int i = 0; i < kC; ++i) std::printf(" %7s", ("c" + std::to_string(i)).c_str());
    std::printf("\n");
    const std::pair<const char*, const std::vector<double>*> rows[] = {
        {"mean", &mean}, {"std", &sd}, {"min", &lo}, {"max", &hi}};
    for (const auto& [name, v] : rows) {
      std::printf("%-5s", name);
      for (int i = 0; i < kC; ++i) std::printf(" %7.2f", (*v)[i]);
      std::printf("\n");
    }
  }
  if (std::fflush(stdout) != 0) return Fail("corpus summary: cannot write to stdout");
  return kExitOk;
}

}  // namespace

void RegisterCorpusCommand(CLI::App& app, Context& ctx) {
  CLI::App* corpus = app.add_subcommand("corpus", "the built-in espeak-ng corpus");
  corpus->require_subcommand(1);

  auto s = std::make_shared<SynthArgs>();
  CLI::App* synth = corpus->add_subcommand(
      "synth", "synthesize a multi-speaker corpus LABEL_SPEAKER_REP.wav (11025 Hz, 16-bit)");
  synth->add_option("--out", s->out, "output directory (created if absent)")->required();
  synth->add_option("--speakers", s->speakers, "number of synthetic speakers")
      ->check(CLI::Range(1, audio::MaxSpeakers()));
  synth->add_option("--reps", s->reps, "repetitions per word and speaker")
      ->check(CLI::Range(1, audio::kMaxCorpusReps));
  synth->add_option("--words", s->words,
                    "comma-separated words (default: one,two,three,four,start,upper,lower,left,right,ten)");
  synth->add_option("--seed", s->seed, "seed of the speakers' pitch/speed and the jitter");
  synth->callback([s, &ctx] { ctx.exit_code = RunSynth(*s); });

  auto m = std::make_shared<SummaryArgs>();
  CLI::App* summary = corpus->add_subcommand(
      "summary", "per-file label/speaker/rep/duration/frames and aggregate MFCC statistics");
  summary->add_option("DIR", m->dir, "corpus directory")->required();
  summary->add_flag("--json", m->json, "one JSON object instead of the tables");
  summary->callback([m, &ctx] { ctx.exit_code = RunSummary(*m); });
}

}  // namespace sail::client
