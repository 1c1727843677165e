// context_nn: how separable the front end makes two words, without the agent.
//
// Each recording LABEL_SPEAKER_REP.wav of the chosen labels, speakers and reps
// is played as the teacher plays it (0.5 s of digital silence, the word, 0.7 s
// of silence) through a fresh MFCC extractor and loudness normaliser. Every
// tick from the recording's first frame the normaliser passes as sound (which
// can be background noise before the word, as in 2_george_1) to 12 ticks after
// its last one gives the audio part of a context (30 frames x 13 normalised
// MFCC, relative to digital silence). The ticks are chosen as heard, so they
// are the same in every mode below. Each test
// context is labelled by its Euclidean nearest training context (exact 1-NN
// over all training contexts), and the tool prints, per test recording, one
// character per tick ('.' right, else the wrong label) and the count of wrong
// ticks. That is what the agent's nearest-prototype recall could at best do
// with these features (docs/agent.md "Session 14").
//
// Two variants of the features, for experiments:
//   --c0-weight W         multiplies c0' (loudness relative to the level) by W
//                         (0..1);
//   --window MODE         how the 29 older frames of the window are rendered:
//                         heard (default: each as the normaliser gave it at its
//                         own tick); now (MfccNormalizer::Render at today's
//                         level); max (Render at the higher of today's level and
//                         the level the frame was heard at); today (as heard,
//                         but silence while its raw c0 <= that higher level -
//                         --depth D, default the normaliser's range); regate
//                         (as today, but against the highest level since the
//                         frame was heard, so a frame once silenced stays so:
//                         the agent's context.regate_depth, through its own
//                         engine::RenderRegated). All but heard
//                         re-gate low noise heard before a word as silence once
//                         the word has come.
//
//   context_nn [--corpus DIR] [--labels 1,2] [--train-reps 5,6,7] [--test-reps 0,1]
//              [--speakers george,...] [--c0-weight W] [--window heard|now|max|today|regate]
//              [--depth D]
// Exit 1 with one stderr line if a recording cannot be read or holds no
// frame the normaliser passes as sound.
#include <algorithm>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "audio/audio_file.h"
#include "audio/context.h"
#include "audio/mfcc.h"
#include "audio/normalizer.h"
#include "engine/agent/regate.h"

namespace {

using sail::audio::ContextLayout;
using sail::audio::MfccExtractor;
using sail::audio::MfccFrame;
using sail::audio::MfccNormalizer;

constexpr int kFrames = ContextLayout::kFrames;
constexpr int kMfcc = ContextLayout::kMfcc;
constexpr int kTail = 12;  // ticks after the word's last frame that still count

struct Utterance {
  int label = 0;
  std::string speaker;
  int rep = 0;
  std::vector<std::vector<float>> contexts;  // one per tick, kFrames * kMfcc
  int onset = -1, end = -1;                  // first and last non-silent tick
};

enum class Window { kHeard, kNow, kMax, kToday, kRegate };

struct Features {
  double c0_weight = 1.0;
  Window window = Window::kHeard;
  double depth = 0;  // regate: 0 = the normaliser's range
};

// The contexts of one recording, played between stretches of digital silence.
Utterance Play(const std::vector<float>& word, const Features& feat) {
  constexpr int kRate = sail::audio::kSampleRate;
  std::vector<float> s(static_cast<size_t>(kRate / 2), 0.0f);
  s.insert(s.end(), word.begin(), word.end());
  s.resize(s.size() + static_cast<size_t>(kRate * 7 / 10), 0.0f);
  MfccExtractor mfcc;
  MfccNormalizer norm;
  std::vector<MfccFrame> raw, normalized, out;
  std::vector<double> heard_level;
  // regate: the window's frames as the agent keeps them (one per frame here).
  std::vector<sail::engine::HeardFrame> ring(static_cast<size_t>(kFrames));
  Utterance u;
  MfccFrame silence{};
  norm.Render(sail::audio::ComputeMfcc(std::vector<float>(MfccExtractor::kFrameSize, 0.0f)).at(0), norm.level(),
              &silence);
  for (size_t i = 0; i + MfccExtractor::kHop <= s.size(); i += MfccExtractor::kHop) {
    out.clear();
    mfcc.Push(std::span<const float>(s.data() + i, MfccExtractor::kHop), &out);
    for (MfccFrame f : out) {
      raw.push_back(f);
      norm.Apply(f);
      normalized.push_back(f);
      heard_level.push_back(norm.level());
      std::rotate(ring.begin(), ring.begin() + 1, ring.end());
      sail::engine::HeardFrame& h = ring.back();
      h.c0 = raw.back()[0];
      h.level = norm.level();
      for (int c = 0; c < kMfcc; ++c) {
        const auto cu = static_cast<size_t>(c);
        h.scaled[cu] = static_cast<float>((f[cu] - silence[cu]) * (c == 0 ? feat.c0_weight : 1.0));
      }
    }
    const int t = static_cast<int>(u.contexts.size());
    std::vector<float> ctx(static_cast<size_t>(kFrames * kMfcc), 0.0f);
    const int n = static_cast<int>(raw.size());
    const double depth = feat.depth > 0 ? feat.depth : norm.params().range;
    if (feat.window == Window::kRegate) sail::engine::RenderRegated(ring, norm.level(), depth, ctx);
    for (int k = 0; feat.window != Window::kRegate && k < kFrames; ++k) {
      const int j = n - kFrames + k;
      MfccFrame f = silence;
      if (j >= 0) {
        const auto ju = static_cast<size_t>(j);
        const double higher = std::max(norm.level(), heard_level[ju]);
        f = normalized[ju];
        if (j + 1 < n) {
          switch (feat.window) {
            case Window::kHeard: break;
            case Window::kNow: norm.Render(raw[ju], norm.level(), &f); break;
            case Window::kMax: norm.Render(raw[ju], higher, &f); break;
            case Window::kToday:
              if (raw[ju][0] <= higher - depth) f = silence;
              break;
            case Window::kRegate: break;  // above
          }
        }
      }
      for (int c = 0; c < kMfcc; ++c) {
        const double v = (f[static_cast<size_t>(c)] - silence[static_cast<size_t>(c)]) * (c == 0 ? feat.c0_weight : 1.0);
        ctx[static_cast<size_t>(k * kMfcc + c)] = static_cast<float>(v);
      }
    }
    if (n > 0 && normalized.back()[0] > silence[0]) {
      if (u.onset < 0) u.onset = t;
      u.end = t;
    }
    u.contexts.push_back(std::move(ctx));
  }
  return u;
}

double Distance2(const std::vector<float>& a, const std::vector<float>& b) {
  double s = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    const double d = static_cast<double>(a[i]) - b[i];
    s += d * d;
  }
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"context_nn: exact 1-NN separability of the front end's audio contexts"};
  std::string corpus = "../shared/fsdd/recordings";
  std::vector<int> labels{1, 2}, train_reps{5, 6, 7}, test_reps{0, 1};
  std::vector<std::string> speakers{"george", "jackson", "nicolas", "yweweler"};
  Features feat;
  app.add_option("--corpus", corpus, "directory of LABEL_SPEAKER_REP.wav files");
  app.add_option("--labels", labels)->delimiter(',');
  app.add_option("--train-reps", train_reps)->delimiter(',');
  app.add_option("--test-reps", test_reps)->delimiter(',');
  app.add_option("--speakers", speakers)->delimiter(',');
  app.add_option("--c0-weight", feat.c0_weight, "weight of c0' in the distance")->check(CLI::Range(0.0, 1.0));
  const std::map<std::string, Window> modes{
      {"heard", Window::kHeard}, {"now", Window::kNow}, {"max", Window::kMax}, {"today", Window::kToday}, {"regate", Window::kRegate}};
  app.add_option("--window", feat.window, "heard|now|max|today|regate")->transform(CLI::CheckedTransformer(modes));
  app.add_option("--depth", feat.depth, "regate depth in c0 units (0: the normaliser's range)")
      ->check(CLI::Range(0.0, 200.0));
  CLI11_PARSE(app, argc, argv);
  if (feat.window == Window::kRegate && feat.depth > 0 && feat.depth < MfccNormalizer().params().range) {
    std::fprintf(stderr, "context_nn: --depth for regate must be at least the normaliser's range (40)\n");
    return 2;
  }

  std::vector<Utterance> train, test;
  for (int label : labels) {
    for (const std::string& sp : speakers) {
      for (const bool is_test : {false, true}) {
        for (int rep : is_test ? test_reps : train_reps) {
          const std::string path = corpus + "/" + std::to_string(label) + "_" + sp + "_" + std::to_string(rep) + ".wav";
          auto audio = sail::audio::ReadAudioFile(path);
          if (!audio.ok()) {
            std::fprintf(stderr, "context_nn: %s\n", audio.status().ToString().c_str());
            return 1;
          }
          Utterance u = Play(audio->samples, feat);
          if (u.onset < 0) {
            std::fprintf(stderr, "context_nn: %s: no frame above silence\n", path.c_str());
            return 1;
          }
          u.label = label;
          u.speaker = sp;
          u.rep = rep;
          (is_test ? test : train).push_back(std::move(u));
        }
      }
    }
  }
  int wrong = 0, total = 0, wrong_at_end = 0;
  for (const Utterance& q : test) {
    std::printf("%d %-10s %d |", q.label, q.speaker.c_str(), q.rep);
    const int last = std::min<int>(q.end + kTail, static_cast<int>(q.contexts.size()) - 1);
    for (int t = std::max(q.onset, 0); t <= last; ++t) {
      double best = 1e300;
      int best_label = 0;
      for (const Utterance& u : train) {
        const int ulast = std::min<int>(u.end + kTail, static_cast<int>(u.contexts.size()) - 1);
        for (int s = std::max(u.onset, 0); s <= ulast; ++s) {
          const double d = Distance2(q.contexts[static_cast<size_t>(t)], u.contexts[static_cast<size_t>(s)]);
          if (d < best) {
            best = d;
            best_label = u.label;
          }
        }
      }
      const bool right = best_label == q.label;
      std::printf("%c", right ? '.' : static_cast<char>('0' + best_label % 10));
      ++total;
      if (!right) ++wrong;
      if (!right && t == q.end + 1) ++wrong_at_end;
    }
    std::printf("\n");
  }
  std::printf("wrong ticks %d of %d; wrong on the tick after the word's end: %d of %zu recordings\n", wrong, total,
              wrong_at_end, test.size());
  return 0;
}
