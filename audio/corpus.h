// The built-in multi-speaker corpus (`sailctl corpus synth`), made with the
// espeak-ng program, and the corpus file-name convention LABEL_SPEAKER_REP.wav.
//
// A synthetic speaker is an espeak-ng voice + variant + base pitch + base
// speed. Repetition r of a word jitters pitch and speed around the speaker's
// base (seeded; no two repetitions of a speaker are equal). Each utterance is
// resampled to 11025 Hz, trimmed to kKeepSilenceMs of silence at each end and
// written as 16-bit PCM mono WAV. Two runs with equal options give
// byte-identical files (espeak-ng itself is deterministic; the RNG is
// std::mt19937_64 with distributions written out here, not libstdc++'s).
// See docs/audio.md ("Corpus").
//
// Thread-safety: functions are reentrant (each call uses its own temp dir).
#ifndef SAIL_AUDIO_CORPUS_H_
#define SAIL_AUDIO_CORPUS_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "util/status.h"

namespace sail::audio {

struct SpeakerSpec {
  std::string name;     // "s01", "s02", ... (never contains '_')
  std::string voice;    // espeak-ng voice, e.g. "en-us"
  std::string variant;  // espeak-ng variant, e.g. "m3"
  int base_pitch = 50;  // espeak-ng -p, 0..99
  int base_speed = 160; // espeak-ng -s, words per minute
};

struct VoiceParams {
  std::string voice;
  std::string variant;
  int pitch = 50;
  int speed = 160;
};

struct CorpusOptions {
  std::string out_dir;
  int speakers = 10;
  int reps = 5;
  std::vector<std::string> words;  // empty = DefaultCorpusWords()
  uint64_t seed = 1;
  std::string espeak = "espeak-ng";  // program name or path
};

struct CorpusUtterance {
  std::string file;     // file name inside out_dir
  std::string label;
  std::string speaker;
  int rep = 0;
  int pitch = 0;
  int speed = 0;
  int64_t samples = 0;  // at 11025 Hz
};

inline constexpr int kKeepSilenceMs = 50;
// At most this many repetitions per (speaker, word): the smallest jitter box
// (base speed 135) holds 17 x 27 = 459 distinct (pitch, speed) pairs.
inline constexpr int kMaxCorpusReps = 400;

// one two three four start upper lower left right ten
std::vector<std::string> DefaultCorpusWords();

// How many distinct speakers MakeSpeakers can make (voices x variants).
int MaxSpeakers();

// The first n speakers (fixed voice/variant assignment; base pitch and speed
// drawn from seed). kInvalidArgument unless 1 <= n <= MaxSpeakers().
StatusOr<std::vector<SpeakerSpec>> MakeSpeakers(int n, uint64_t seed);

// The (pitch, speed) of repetitions 0..reps-1 of one speaker for one word:
// distinct pairs (for reps <= kMaxCorpusReps), each within the documented
// jitter of the base.
std::vector<std::pair<int, int>> RepetitionJitter(const SpeakerSpec& s, int reps, uint64_t seed,
                                                  const std::string& word);

// A label is usable in a file name: 1..32 chars of [A-Za-z0-9'-], starting
// with a letter or digit (no '_', no '/').
bool IsValidLabel(const std::string& label);

// Runs espeak-ng for one word; returns mono 11025 Hz samples, silence trimmed
// to kKeepSilenceMs at each end (zero-padded if espeak gave less).
// kNotFound if the program is missing, kInternal if it fails or outputs silence.
StatusOr<std::vector<float>> SynthesizeWord(const std::string& word, const VoiceParams& voice,
                                            const std::string& espeak = "espeak-ng");

// Trims leading/trailing silence (below 1% of the peak) to keep_samples at
// each end, zero-padding when there is less.
std::vector<float> TrimSilence(const std::vector<float>& x, int keep_samples);

// Makes the whole corpus: out_dir (created if absent) gets one WAV per
// (word, speaker, rep), speakers.tsv and utterances.tsv. Returns the list.
StatusOr<std::vector<CorpusUtterance>> SynthesizeCorpus(const CorpusOptions& options);

// Splits "LABEL_SPEAKER_REP.wav" (any audio extension); nullopt if the name
// does not fit (exactly two '_', non-empty parts, REP a non-negative integer).
struct CorpusName {
  std::string label;
  std::string speaker;
  int rep = 0;
};
std::optional<CorpusName> ParseCorpusFileName(const std::string& file_name);

}  // namespace sail::audio

#endif  // SAIL_AUDIO_CORPUS_H_
