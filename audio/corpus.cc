#include "audio/corpus.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <set>
#include <sstream>

#include "audio/audio_file.h"
#include "audio/mfcc.h"
#include "util/hash.h"

extern char** environ;

namespace sail::audio {
namespace {

// English voices of Debian 12's espeak-ng-data (gmw/ files) and natural
// sounding variants (!v/m1..m7, f1..f5). 8 x 12 = 96 speakers.
constexpr const char* kVoices[] = {"en-us", "en-gb", "en-gb-scotland", "en-gb-x-rp",
                                   "en-029", "en-gb-x-gbclan", "en-us-nyc", "en-gb-x-gbcwmd"};
constexpr const char* kVariants[] = {"m1", "f1", "m2", "f2", "m3", "f3",
                                     "m4", "f4", "m5", "f5", "m6", "m7"};
constexpr int kNumVoices = sizeof(kVoices) / sizeof(kVoices[0]);
constexpr int kNumVariants = sizeof(kVariants) / sizeof(kVariants[0]);

// Base ranges and per-repetition jitter (docs/audio.md).
constexpr int kPitchLo = 25, kPitchHi = 75;
constexpr int kSpeedLo = 135, kSpeedHi = 185;
constexpr int kPitchJitter = 8;        // +- espeak pitch units
constexpr double kSpeedJitter = 0.10;  // +- fraction of the base speed

// Uniform draws written out so that results do not depend on the standard
// library's distribution implementations (only mt19937_64 is specified).
class Rng {
 public:
  explicit Rng(uint64_t seed) : g_(seed) {}
  double Uniform01() { return static_cast<double>(g_() >> 11) * 0x1.0p-53; }
  int UniformInt(int lo, int hi) {  // inclusive
    const int n = hi - lo + 1;
    const int k = static_cast<int>(Uniform01() * n);
    return lo + std::min(k, n - 1);
  }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform01(); }

 private:
  std::mt19937_64 g_;
};

uint64_t MixSeed(uint64_t seed, const std::string& a, const std::string& b) {
  std::string key = std::to_string(seed) + "|" + a + "|" + b;
  return Checksum64(key.data(), key.size());
}

struct TempDir {
  std::string path;
  ~TempDir() {
    if (!path.empty()) {
      std::error_code ec;
      std::filesystem::remove_all(path, ec);
    }
  }
};

Status MakeTempDir(TempDir* t) {
  const char* base = std::getenv("TMPDIR");
  std::string tmpl = std::string(base != nullptr && *base != '\0' ? base : "/tmp") + "/sail-espeak-XXXXXX";
  std::vector<char> buf(tmpl.begin(), tmpl.end());
  buf.push_back('\0');
  if (::mkdtemp(buf.data()) == nullptr) return Status::FromErrno(errno, "mkdtemp " + tmpl);
  t->path = buf.data();
  return Status::Ok();
}

// Runs argv[0] (looked up in PATH) with stdout and stderr going to out_path.
Status RunProgram(const std::vector<std::string>& args, const std::string& out_path) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0600);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  pid_t pid;
  const int err = posix_spawnp(&pid, argv[0], &fa, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&fa);
  if (err != 0) {
    if (err == ENOENT) return Status::NotFound(args[0] + " not found (install espeak-ng)");
    return Status::FromErrno(err, "cannot run " + args[0]);
  }
  int ws = 0;
  while (::waitpid(pid, &ws, 0) < 0) {
    if (errno != EINTR) return Status::FromErrno(errno, "waitpid " + args[0]);
  }
  if (WIFEXITED(ws) && WEXITSTATUS(ws) == 127) {
    return Status::NotFound(args[0] + " not found (install espeak-ng)");
  }
  if (!WIFEXITED(ws) || WEXITSTATUS(ws) != 0) {
    std::ifstream in(out_path);
    std::string first;
    std::getline(in, first);
    return Status::Internal(args[0] + " failed" + (first.empty() ? "" : ": " + first));
  }
  return Status::Ok();
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Checks that espeak-ng knows every voice and variant we use: it silently
// falls back to its default voice for an unknown name, which would merge
// speakers without anyone noticing.
Status CheckVoices(const std::string& espeak, const std::vector<SpeakerSpec>& speakers,
                   const std::string& tmp) {
  const std::string out = tmp + "/voices.txt";
  SAIL_RETURN_IF_ERROR(RunProgram({espeak, "--voices=en"}, out));
  std::set<std::string> languages;
  {
    std::istringstream in(ReadAll(out));
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      std::string pty, lang;
      ls >> pty >> lang;
      languages.insert(lang);
    }
  }
  SAIL_RETURN_IF_ERROR(RunProgram({espeak, "--voices=variant"}, out));
  std::set<std::string> variants;
  {
    std::istringstream in(ReadAll(out));
    std::string line;
    while (std::getline(in, line)) {
      const size_t p = line.find("!v/");
      if (p == std::string::npos) continue;
      size_t e = p + 3;
      while (e < line.size() && line[e] != ' ') ++e;
      variants.insert(line.substr(p + 3, e - p - 3));
    }
  }
  for (const auto& s : speakers) {
    if (!languages.count(s.voice)) {
      return Status::Unsupported("espeak-ng has no voice '" + s.voice + "' (needed by speaker " + s.name + ")");
    }
    if (!variants.count(s.variant)) {
      return Status::Unsupported("espeak-ng has no variant '" + s.variant + "' (needed by speaker " + s.name + ")");
    }
  }
  return Status::Ok();
}

std::string TwoDigits(int i) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "s%02d", i);
  return buf;
}

}  // namespace

std::vector<std::string> DefaultCorpusWords() {
  return {"one", "two", "three", "four", "start", "upper", "lower", "left", "right", "ten"};
}

int MaxSpeakers() { return kNumVoices * kNumVariants; }

StatusOr<std::vector<SpeakerSpec>> MakeSpeakers(int n, uint64_t seed) {
  if (n < 1 || n > MaxSpeakers()) {
    return Status::InvalidArgument("speakers must be in 1.." + std::to_string(MaxSpeakers()) +
                                   ", got " + std::to_string(n));
  }
  Rng rng(MixSeed(seed, "speakers", ""));
  std::vector<SpeakerSpec> out;
  for (int i = 0; i < n; ++i) {
    SpeakerSpec s;
    s.name = TwoDigits(i + 1);
    // Consecutive speakers change voice; the variant walks with the voice so
    // that (voice, variant) pairs are distinct for all MaxSpeakers().
    const int v = i % kNumVoices;
    s.voice = kVoices[v];
    s.variant = kVariants[(i / kNumVoices + 5 * v) % kNumVariants];
    s.base_pitch = rng.UniformInt(kPitchLo, kPitchHi);
    s.base_speed = rng.UniformInt(kSpeedLo, kSpeedHi);
    out.push_back(s);
  }
  return out;
}

std::vector<std::pair<int, int>> RepetitionJitter(const SpeakerSpec& s, int reps, uint64_t seed,
                                                  const std::string& word) {
  Rng rng(MixSeed(seed, s.name, word));
  std::set<std::pair<int, int>> seen;
  std::vector<std::pair<int, int>> out;
  for (int r = 0; r < reps; ++r) {
    std::pair<int, int> ps;
    for (int attempt = 0;; ++attempt) {
      const int pitch = std::clamp(s.base_pitch + rng.UniformInt(-kPitchJitter, kPitchJitter), 0, 99);
      const double f = rng.Uniform(1.0 - kSpeedJitter, 1.0 + kSpeedJitter);
      const int speed = std::clamp(static_cast<int>(std::lround(s.base_speed * f)), 80, 450);
      ps = {pitch, speed};
      // The jitter box holds 17 pitches x 27..37 speeds >= 459 pairs, so
      // kMaxCorpusReps (400) always finds fresh ones; the cap only bounds the
      // loop for callers asking for more.
      if (!seen.count(ps) || attempt > 1000) break;
    }
    seen.insert(ps);
    out.push_back(ps);
  }
  return out;
}

bool IsValidLabel(const std::string& label) {
  if (label.empty() || label.size() > 32) return false;
  if (!std::isalnum(static_cast<unsigned char>(label[0]))) return false;
  for (const char c : label) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '\'' && c != '-') return false;
  }
  return true;
}

std::vector<float> TrimSilence(const std::vector<float>& x, int keep_samples) {
  float peak = 0;
  for (const float v : x) peak = std::max(peak, std::fabs(v));
  if (peak == 0) return {};
  const float thr = 0.01f * peak;
  size_t first = 0, last = x.size() - 1;
  while (first < x.size() && std::fabs(x[first]) < thr) ++first;
  while (last > first && std::fabs(x[last]) < thr) --last;
  std::vector<float> out;
  const size_t keep = static_cast<size_t>(keep_samples);
  const size_t begin = first >= keep ? first - keep : 0;
  const size_t end = std::min(x.size(), last + 1 + keep);
  out.assign(keep - (first - begin), 0.0f);  // zero-pad a short lead
  out.insert(out.end(), x.begin() + static_cast<std::ptrdiff_t>(begin),
             x.begin() + static_cast<std::ptrdiff_t>(end));
  out.insert(out.end(), keep - (end - (last + 1)), 0.0f);
  return out;
}

StatusOr<std::vector<float>> SynthesizeWord(const std::string& word, const VoiceParams& voice,
                                            const std::string& espeak) {
  if (!IsValidLabel(word)) return Status::InvalidArgument("bad word '" + word + "'");
  TempDir tmp;
  SAIL_RETURN_IF_ERROR(MakeTempDir(&tmp));
  const std::string wav = tmp.path + "/word.wav";
  SAIL_RETURN_IF_ERROR(RunProgram({espeak, "-w", wav, "-v", voice.voice + "+" + voice.variant, "-p",
                                   std::to_string(voice.pitch), "-s", std::to_string(voice.speed),
                                   "--", word},
                                  tmp.path + "/log.txt"));
  auto buf = ReadAudioFile(wav);
  if (!buf.ok()) return buf.status().WithContext(espeak + " output");
  std::vector<float> trimmed =
      TrimSilence(buf->samples, kSampleRate * kKeepSilenceMs / 1000);
  if (trimmed.empty()) return Status::Internal(espeak + " produced silence for '" + word + "'");
  return trimmed;
}

StatusOr<std::vector<CorpusUtterance>> SynthesizeCorpus(const CorpusOptions& o) {
  if (o.out_dir.empty()) return Status::InvalidArgument("no output directory");
  if (o.reps < 1 || o.reps > kMaxCorpusReps) {
    return Status::InvalidArgument("reps must be in 1.." + std::to_string(kMaxCorpusReps));
  }
  std::vector<std::string> words = o.words.empty() ? DefaultCorpusWords() : o.words;
  std::set<std::string> distinct;
  for (const auto& w : words) {
    if (!IsValidLabel(w)) {
      return Status::InvalidArgument("bad word '" + w +
                                     "' (1..32 of letters, digits, ' and -; no '_')");
    }
    if (!distinct.insert(w).second) return Status::InvalidArgument("word '" + w + "' given twice");
  }
  SAIL_ASSIGN_OR_RETURN(std::vector<SpeakerSpec> speakers, MakeSpeakers(o.speakers, o.seed));
  TempDir tmp;
  SAIL_RETURN_IF_ERROR(MakeTempDir(&tmp));
  SAIL_RETURN_IF_ERROR(CheckVoices(o.espeak, speakers, tmp.path));

  std::error_code ec;
  std::filesystem::create_directories(o.out_dir, ec);
  if (ec) return Status::IOError(o.out_dir + ": " + ec.message());

  std::vector<CorpusUtterance> list;
  for (const auto& s : speakers) {
    for (const auto& w : words) {
      const auto jit = RepetitionJitter(s, o.reps, o.seed, w);
      for (int r = 0; r < o.reps; ++r) {
        VoiceParams vp{s.voice, s.variant, jit[r].first, jit[r].second};
        auto samples = SynthesizeWord(w, vp, o.espeak);
        if (!samples.ok()) return samples.status().WithContext(w + "/" + s.name);
        CorpusUtterance u;
        u.file = w + "_" + s.name + "_" + std::to_string(r) + ".wav";
        u.label = w;
        u.speaker = s.name;
        u.rep = r;
        u.pitch = vp.pitch;
        u.speed = vp.speed;
        u.samples = static_cast<int64_t>(samples->size());
        SAIL_RETURN_IF_ERROR(WriteWav16(o.out_dir + "/" + u.file, *samples, kSampleRate));
        list.push_back(u);
      }
    }
  }
  std::ostringstream sp;
  sp << "speaker\tvoice\tvariant\tbase_pitch\tbase_speed\n";
  for (const auto& s : speakers) {
    sp << s.name << '\t' << s.voice << '\t' << s.variant << '\t' << s.base_pitch << '\t'
       << s.base_speed << '\n';
  }
  std::ostringstream ut;
  ut << "file\tlabel\tspeaker\trep\tpitch\tspeed\tsamples\n";
  for (const auto& u : list) {
    ut << u.file << '\t' << u.label << '\t' << u.speaker << '\t' << u.rep << '\t' << u.pitch << '\t'
       << u.speed << '\t' << u.samples << '\n';
  }
  for (const auto& [name, text] : {std::pair<std::string, std::string>{"speakers.tsv", sp.str()},
                                   {"utterances.tsv", ut.str()}}) {
    const std::string path = o.out_dir + "/" + name;
    std::ofstream f(path + ".tmp", std::ios::binary | std::ios::trunc);
    f << text;
    f.close();
    if (!f) return Status::IOError(path + ".tmp: write failed");
    std::filesystem::rename(path + ".tmp", path, ec);
    if (ec) return Status::IOError(path + ": " + ec.message());
  }
  return list;
}

std::optional<CorpusName> ParseCorpusFileName(const std::string& file_name) {
  const size_t dot = file_name.rfind('.');
  const std::string stem = dot == std::string::npos ? file_name : file_name.substr(0, dot);
  const size_t a = stem.find('_');
  if (a == std::string::npos) return std::nullopt;
  const size_t b = stem.find('_', a + 1);
  if (b == std::string::npos || stem.find('_', b + 1) != std::string::npos) return std::nullopt;
  CorpusName n;
  n.label = stem.substr(0, a);
  n.speaker = stem.substr(a + 1, b - a - 1);
  const std::string rep = stem.substr(b + 1);
  if (n.label.empty() || n.speaker.empty() || rep.empty() || rep.size() > 9) return std::nullopt;
  for (const char c : rep) {
    if (c < '0' || c > '9') return std::nullopt;
  }
  n.rep = std::stoi(rep);
  return n;
}

}  // namespace sail::audio
