#include "sim/teacher.h"

#include <algorithm>
#include <filesystem>
#include <random>
#include <set>
#include <sstream>
#include <tuple>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace sail::sim {
namespace {

namespace fs = std::filesystem;

bool IsAudioExtension(const std::string& ext) {
  static const std::set<std::string> kExt = {".wav", ".flac", ".ogg", ".aiff", ".aif", ".au"};
  std::string e = ext;
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return kExt.count(e) > 0;
}

std::vector<std::string> Split(const std::string& s, char sep) {
  std::vector<std::string> out;
  if (s.empty()) return out;
  std::stringstream ss(s);
  std::string item;
  while (std::getline(ss, item, sep)) out.push_back(item);
  if (!s.empty() && s.back() == sep) out.push_back("");
  return out;
}

bool ParseNonNegative(const std::string& s, int* out) {
  if (s.empty() || s.size() > 9) return false;
  for (char c : s) {
    if (c < '0' || c > '9') return false;
  }
  *out = std::stoi(s);
  return true;
}

}  // namespace

StatusOr<std::vector<CorpusEntry>> ScanCorpus(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return Status::NotFound("corpus directory " + dir + " does not exist");
  std::vector<CorpusEntry> out;
  for (const auto& de : fs::directory_iterator(dir, ec)) {
    if (!de.is_regular_file(ec)) continue;
    const fs::path p = de.path();
    if (!IsAudioExtension(p.extension().string())) continue;
    const std::vector<std::string> parts = Split(p.stem().string(), '_');
    if (parts.size() != 3 || parts[0].empty() || parts[1].empty()) continue;
    int rep = 0;
    if (!ParseNonNegative(parts[2], &rep)) continue;
    out.push_back({p.string(), parts[0], parts[1], rep});
  }
  if (ec) return Status::IOError("cannot list corpus directory " + dir + ": " + ec.message());
  if (out.empty()) return Status::NotFound("corpus directory " + dir + " holds no LABEL_SPEAKER_REP audio file");
  std::sort(out.begin(), out.end(), [](const CorpusEntry& a, const CorpusEntry& b) {
    return std::tie(a.label, a.speaker, a.rep, a.path) < std::tie(b.label, b.speaker, b.rep, b.path);
  });
  return out;
}

StatusOr<std::vector<BasicSkill>> ParseBasicSpec(const std::string& spec, int effectors) {
  std::vector<BasicSkill> out;
  std::set<std::string> seen;
  for (const std::string& item : Split(spec, ',')) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0) {
      return Status::InvalidArgument("--basic: '" + item + "' is not LABEL=ACTION");
    }
    BasicSkill b;
    b.label = item.substr(0, eq);
    if (!ParseNonNegative(item.substr(eq + 1), &b.action) || b.action < 1 || b.action > effectors) {
      return Status::InvalidArgument("--basic: action of '" + item + "' must be an integer 1.." +
                                     std::to_string(effectors));
    }
    if (!seen.insert(b.label).second) return Status::InvalidArgument("--basic: label '" + b.label + "' given twice");
    out.push_back(b);
  }
  if (out.empty()) return Status::InvalidArgument("--basic: no LABEL=ACTION given");
  return out;
}

StatusOr<std::vector<Composite>> ParseCompositeSpec(const std::string& spec, std::span<const BasicSkill> basic) {
  std::vector<Composite> out;
  for (const std::string& item : Split(spec, ',')) {
    const size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 >= item.size()) {
      return Status::InvalidArgument("--composite: '" + item + "' is not LABEL=LABEL+LABEL+...");
    }
    Composite c;
    c.label = item.substr(0, eq);
    for (const std::string& h : Split(item.substr(eq + 1), '+')) {
      auto it = std::find_if(basic.begin(), basic.end(), [&](const BasicSkill& b) { return b.label == h; });
      if (it == basic.end()) {
        return Status::InvalidArgument("--composite: hint '" + h + "' of '" + item + "' is not a --basic label");
      }
      c.hints.push_back(h);
      c.chain.push_back(it->action);
    }
    for (const BasicSkill& b : basic) {
      if (b.label == c.label) return Status::InvalidArgument("--composite: '" + c.label + "' is also a basic label");
    }
    out.push_back(c);
  }
  return out;
}

StatusOr<std::vector<int>> ParseIntList(const std::string& list) {
  std::vector<int> out;
  for (const std::string& s : Split(list, ',')) {
    int v = 0;
    if (!ParseNonNegative(s, &v)) return Status::InvalidArgument("'" + s + "' is not a non-negative integer");
    out.push_back(v);
  }
  return out;
}

std::vector<std::string> ParseStringList(const std::string& list) {
  std::vector<std::string> out;
  for (std::string& s : Split(list, ',')) {
    if (!s.empty()) out.push_back(std::move(s));
  }
  return out;
}

void SeededShuffle(std::vector<size_t>& order, uint64_t& rng_state) {
  std::mt19937_64 rng(rng_state);
  for (size_t i = order.size(); i > 1; --i) {
    const size_t j = static_cast<size_t>(rng() % i);
    std::swap(order[i - 1], order[j]);
  }
  rng_state = rng();
}

const CorpusEntry* FindEntry(std::span<const CorpusEntry> corpus, const std::string& label,
                             const std::string& speaker, int rep) {
  for (const CorpusEntry& e : corpus) {
    if (e.label == label && e.speaker == speaker && e.rep == rep) return &e;
  }
  return nullptr;
}

std::vector<Onset> Onsets(std::span<const int> executed, int before) {
  std::vector<Onset> out;
  int prev = before;
  for (size_t i = 0; i < executed.size(); ++i) {
    if (executed[i] != 0 && executed[i] != prev) out.push_back({i, executed[i]});
    prev = executed[i];
  }
  return out;
}

std::vector<int> ActionSequence(std::span<const int> executed, int before) {
  std::vector<int> seq;
  for (const Onset& o : Onsets(executed, before)) {
    if (seq.empty() || seq.back() != o.action) seq.push_back(o.action);
  }
  return seq;
}

int FirstOnsetAction(std::span<const int> executed, int before) {
  const auto on = Onsets(executed, before);
  return on.empty() ? 0 : on.front().action;
}

int ChainPrefix(std::span<const int> sequence, std::span<const int> chain) {
  size_t i = 0;
  while (i < sequence.size() && i < chain.size() && sequence[i] == chain[i]) ++i;
  return static_cast<int>(i);
}

bool HasWrongOnset(std::span<const int> executed, size_t from, int expect, int next) {
  for (size_t i = from; i < executed.size(); ++i) {
    const int a = executed[i];
    const int before = i == 0 ? 0 : executed[i - 1];
    if (a != 0 && a != before && a != expect && a != next) return true;
  }
  return false;
}

size_t FindOnset(std::span<const int> executed, size_t from, int action) {
  for (size_t i = from; i < executed.size(); ++i) {
    const int before = i == 0 ? 0 : executed[i - 1];
    if (executed[i] == action && action != 0 && before != action) return i;
  }
  return kNoOnset;
}

int ExemptNext(std::span<const int> executed, size_t element_from, int expect, int next, bool skip_rule) {
  if (!skip_rule || next == 0 || expect <= 0) return next;
  const size_t from = std::min(element_from, executed.size());
  return FindOnset(executed, from, expect) != kNoOnset ? next : 0;
}

size_t FindAssistOnset(std::span<const int> executed, size_t from, int expect, int next,
                       std::span<const int> held) {
  auto is_held = [&](int a) { return std::find(held.begin(), held.end(), a) != held.end(); };
  for (size_t i = from; i < executed.size(); ++i) {
    const int a = executed[i];
    const int before = i == 0 ? 0 : executed[i - 1];
    if (a == 0 || a == before || is_held(a)) continue;
    if (a != expect && !(next != 0 && a == next && is_held(expect))) continue;
    bool running = true;
    for (size_t k = i; k < executed.size(); ++k) running = running && executed[k] == a;
    if (running) return i;
  }
  return kNoOnset;
}

StatusOr<std::string> DrawRatesPng(const std::string& title, std::span<const RateSeries> series, int width,
                                   int height) {
  if (width < 320 || height < 240 || width > 8192 || height > 8192) {
    return Status::InvalidArgument("rate chart: size must be 320..8192 x 240..8192");
  }
  cv::Mat img(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 70, right = 20, top = 40, bottom = 50;
  const int pw = width - left - right, ph = height - top - bottom;
  size_t epochs = 1;
  for (const auto& s : series) epochs = std::max(epochs, s.rates.size());
  auto x_of = [&](size_t e) {
    return left + (epochs <= 1 ? pw / 2 : static_cast<int>(static_cast<double>(e) * pw / static_cast<double>(epochs - 1)));
  };
  auto y_of = [&](double r) { return top + static_cast<int>((1.0 - std::clamp(r, 0.0, 1.0)) * ph); };
  const auto font = cv::FONT_HERSHEY_SIMPLEX;
  cv::putText(img, title, {left, 25}, font, 0.6, {0, 0, 0}, 1, cv::LINE_AA);
  for (int k = 0; k <= 10; ++k) {
    const double r = k / 10.0;
    cv::line(img, {left, y_of(r)}, {left + pw, y_of(r)}, k % 5 == 0 ? cv::Scalar(180, 180, 180) : cv::Scalar(230, 230, 230));
    if (k % 2 == 0) {
      char buf[16];
      std::snprintf(buf, sizeof buf, "%.1f", r);
      cv::putText(img, buf, {left - 40, y_of(r) + 5}, font, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
    }
  }
  const size_t step = std::max<size_t>(1, epochs / 20);
  for (size_t e = 0; e < epochs; e += step) {
    cv::putText(img, std::to_string(e + 1), {x_of(e) - 5, top + ph + 20}, font, 0.45, {0, 0, 0}, 1, cv::LINE_AA);
  }
  cv::putText(img, "epoch", {left + pw / 2 - 20, height - 10}, font, 0.5, {0, 0, 0}, 1, cv::LINE_AA);
  cv::rectangle(img, {left, top}, {left + pw, top + ph}, {0, 0, 0});
  static const cv::Scalar kColors[] = {{200, 60, 30}, {30, 140, 30}, {30, 30, 200}, {160, 30, 160},
                                       {20, 160, 200}, {90, 90, 90}};
  for (size_t i = 0; i < series.size(); ++i) {
    const cv::Scalar col = kColors[i % std::size(kColors)];
    const auto& rates = series[i].rates;
    for (size_t e = 0; e < rates.size(); ++e) {
      const cv::Point p{x_of(e), y_of(rates[e])};
      cv::circle(img, p, 4, col, cv::FILLED, cv::LINE_AA);
      if (e > 0) cv::line(img, {x_of(e - 1), y_of(rates[e - 1])}, p, col, 2, cv::LINE_AA);
    }
    const int ly = top + 20 + static_cast<int>(i) * 20;
    cv::line(img, {left + pw - 150, ly - 4}, {left + pw - 125, ly - 4}, col, 2);
    cv::putText(img, series[i].name, {left + pw - 118, ly}, font, 0.45, col, 1, cv::LINE_AA);
  }
  std::vector<uchar> png;
  if (!cv::imencode(".png", img, png)) return Status::Internal("rate chart: PNG encoding failed");
  return std::string(png.begin(), png.end());
}

}  // namespace sail::sim
