// ihdr_bench: learn+retrieve cost, memory and quality of IHDR against its peers
// (brute-force nearest prototype, hnswlib HNSW, FAISS IndexHNSWFlat), at 1e4,
// 1e5 and 1e6 prototypes, on
//   (a) "speech": 540-d contexts of real speech (FSDD through audio/'s front
//       end; the recordings numbered *9 held out for the queries; the training stream is the
//       other speakers' recordings replayed in passes with a different start
//       offset and a little noise per pass, to reach 1e6 distinct contexts);
//   (b) "synthetic": 540-d points around 10,000 Gaussian cluster centres.
// Outputs y: on speech, what the agent stores as primed sensation: the 13
// MFCCs of the newest frame kAhead ticks later (next-context regression); on
// synthetic, the one-hot code of the label (cluster id mod 10).
// Quality, on held-out queries, prequential (retrieve, score, then learn):
//   speech:    NMSE of the retrieved prototype's ȳ against the true future
//              frame (MSE / variance of that frame over the queries; 1 = the
//              mean predictor), and the accuracy of the matched prototype's
//              digit label (the label of the utterance that created it);
//   synthetic: accuracy of the matched prototype's label. Every memory is grown by its own insert (IHDR by Learn with δx = 0,
// so every sample is a prototype); at each checkpoint the timed phase runs, per
// query, retrieve then learn (prequential), on ONE thread. Brute force at large
// N is timed on as many queries as fit in --bf-seconds.
// Output: a JSON document (--json) and two markdown tables on stdout: the
// results, and their paired comparison with exact_nn ("vs_exact_nn").
#include <faiss/IndexHNSW.h>
#include <omp.h>
#include <hnswlib/hnswlib.h>

#include <CLI/CLI.hpp>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <unistd.h>
#include <vector>

#include "audio/audio_file.h"
#include "audio/front_end.h"
#include "bench/ihdr/region_env.h"
#include "engine/ihdr/brute_force.h"
#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/open_regressor.h"

namespace {

using Clock = std::chrono::steady_clock;
constexpr uint32_t kDim = 540, kLabels = 10;

struct Dataset {
  std::string name;
  uint32_t y_dim = 0;
  std::vector<float> train;   // n_train × kDim
  std::vector<float> train_y;  // n_train × y_dim
  std::vector<uint8_t> train_label;
  std::vector<float> query;   // n_query × kDim
  std::vector<float> query_y;
  std::vector<uint8_t> query_label;
  // Speech: the query contexts of the first pass over the held-out
  // recordings, at most the queries needed (then there are no replays). Past
  // it the queries are replays of the same utterances (another start offset,
  // added noise), whose earlier passes every method has learned by then.
  // 0: synthetic (no replays).
  size_t query_per_pass = 0;
  const float* ty(size_t i) const { return train_y.data() + i * y_dim; }
  const float* qy(size_t i) const { return query_y.data() + i * y_dim; }
  size_t n_train() const { return train_label.size(); }
  size_t n_query() const { return query_label.size(); }
};

std::string LoadAverage() {
  std::ifstream f("/proc/loadavg");
  std::string a, b, c;
  f >> a >> b >> c;
  return a + " " + b + " " + c;
}

uint64_t RssBytes() {
  std::ifstream f("/proc/self/statm");
  uint64_t size = 0, rss = 0;
  f >> size >> rss;
  return rss * static_cast<uint64_t>(sysconf(_SC_PAGESIZE));
}

// ---- datasets ----------------------------------------------------------------

Dataset Synthetic(size_t n_train, size_t n_query, uint64_t seed) {
  Dataset d;
  d.name = "synthetic";
  d.y_dim = kLabels;
  const int clusters = 10000;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> centres(size_t{clusters} * kDim);
  for (float& v : centres) v = g(rng);
  std::uniform_int_distribution<int> pick(0, clusters - 1);
  const float spread = 0.8f;
  auto make = [&](size_t n, std::vector<float>& x, std::vector<uint8_t>& lab, std::vector<float>& y) {
    x.resize(n * kDim);
    lab.resize(n);
    y.assign(n * kLabels, 0.0f);
    for (size_t i = 0; i < n; ++i) {
      const int c = pick(rng);
      lab[i] = static_cast<uint8_t>(c % kLabels);
      y[i * kLabels + lab[i]] = 1.0f;
      for (uint32_t k = 0; k < kDim; ++k) x[i * kDim + k] = centres[size_t(c) * kDim + k] + spread * g(rng);
    }
  };
  make(n_train, d.train, d.train_label, d.train_y);
  make(n_query, d.query, d.query_label, d.query_y);
  return d;
}

struct Recording {
  std::vector<float> samples;
  uint8_t digit;
  std::string speaker;
  int index;
};

// Runs each recording through the front end (K = 3 effectors: 30 frames × 18
// = 540-d contexts); emits, from the 5th tick of each recording on, the
// context of tick t with y = the MFCCs of tick t + kAhead's newest frame.
constexpr int kAhead = 5;
constexpr uint32_t kSpeechY = sail::audio::ContextLayout::kMfcc;
void SpeechContexts(const std::vector<const Recording*>& recs, int pass, uint64_t seed, size_t limit,
                    std::vector<float>& x, std::vector<float>& y, std::vector<uint8_t>& lab) {
  std::mt19937_64 rng(seed * 1000003 + static_cast<uint64_t>(pass));
  std::normal_distribution<float> g(0.0f, 1.0f);
  const float noise = 0.001f * static_cast<float>(pass % 4);
  const size_t offset = static_cast<size_t>(pass * 37) % 200;
  const std::vector<float> eff(3, 0.0f);
  std::vector<float> hop(200), ctx;
  for (const Recording* r : recs) {
    // A fresh front end per recording: a 30-frame context (0.54 s) is longer
    // than most FSDD recordings, so back-to-back streaming would label
    // contexts mostly made of the previous digit.
    const sail::audio::ContextLayout layout{3};
    sail::audio::AudioFrontEnd fe(layout);
    if (static_cast<uint32_t>(layout.dim()) != kDim) {
      std::fprintf(stderr, "ihdr_bench: context dim %d != %u\n", layout.dim(), kDim);
      std::exit(2);
    }
    ctx.clear();
    int tick = 0;
    for (size_t at = offset; at + 200 <= r->samples.size(); at += 200, ++tick) {
      for (size_t k = 0; k < 200; ++k) hop[k] = r->samples[at + k] + (noise > 0 ? noise * g(rng) : 0.0f);
      fe.Tick(hop, 0.0f, eff, 0.0f);
      if (tick < 5) continue;
      const auto c = fe.context();
      ctx.insert(ctx.end(), c.begin(), c.end());
    }
    const size_t t_n = ctx.size() / kDim;
    const size_t fd = static_cast<size_t>(layout.frame_dim());
    for (size_t t = 0; t + kAhead < t_n; ++t) {
      x.insert(x.end(), ctx.begin() + static_cast<std::ptrdiff_t>(t * kDim),
               ctx.begin() + static_cast<std::ptrdiff_t>((t + 1) * kDim));
      // The newest frame is the last one of the context (oldest first).
      const size_t newest = (t + kAhead) * kDim + (sail::audio::ContextLayout::kFrames - 1) * fd;
      y.insert(y.end(), ctx.begin() + static_cast<std::ptrdiff_t>(newest),
               ctx.begin() + static_cast<std::ptrdiff_t>(newest + kSpeechY));
      lab.push_back(r->digit);
      if (lab.size() >= limit) return;
    }
  }
}

// held_out: the last digits of the recording indices held out as queries.
Dataset Speech(const std::string& dir, size_t n_train, size_t n_query, uint64_t seed,
               const std::vector<int>& held_out) {
  Dataset d;
  d.name = "speech";
  d.y_dim = kSpeechY;
  std::vector<std::string> files;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    if (e.path().extension() == ".wav") files.push_back(e.path().string());
  }
  std::sort(files.begin(), files.end());
  std::vector<Recording> recs;
  for (const std::string& f : files) {
    auto a = sail::audio::ReadAudioFile(f);
    if (!a.ok()) continue;
    const std::string base = std::filesystem::path(f).stem().string();  // digit_speaker_index
    const size_t u1 = base.find('_'), u2 = base.rfind('_');
    recs.push_back({std::move(a->samples), static_cast<uint8_t>(base[0] - '0'), base.substr(u1 + 1, u2 - u1 - 1),
                    std::atoi(base.c_str() + u2 + 1)});
  }
  std::vector<std::string> speakers;
  for (const auto& r : recs) speakers.push_back(r.speaker);
  std::sort(speakers.begin(), speakers.end());
  speakers.erase(std::unique(speakers.begin(), speakers.end()), speakers.end());
  // Held out: every recording whose index ends in a --held-out digit (9; unseen utterances of the
  // same speakers, as the agent hears new utterances of its teachers).
  std::vector<const Recording*> train, query;
  for (const auto& r : recs) {
    const bool q = std::find(held_out.begin(), held_out.end(), r.index % 10) != held_out.end();
    (q ? query : train).push_back(&r);
  }
  std::mt19937_64 rng(seed);
  std::shuffle(train.begin(), train.end(), rng);
  std::shuffle(query.begin(), query.end(), rng);
  std::fprintf(stderr, "speech: %zu recordings, %zu speakers, %zu held out\n", recs.size(), speakers.size(),
               query.size());
  d.train.reserve(n_train * kDim);
  for (int pass = 0; d.n_train() < n_train; ++pass) {
    SpeechContexts(train, pass, seed, n_train, d.train, d.train_y, d.train_label);
  }
  for (int pass = 0; d.n_query() < n_query; ++pass) {
    SpeechContexts(query, pass, seed + 1, n_query, d.query, d.query_y, d.query_label);
    if (pass == 0) d.query_per_pass = d.n_query();
  }
  std::fprintf(stderr, "speech: %zu query contexts per pass over the held-out recordings\n", d.query_per_pass);
  return d;
}

// ---- methods -----------------------------------------------------------------

// Every method keeps, per stored item id, the label of the sample that made it;
// Retrieve writes the prediction ŷ (y_dim floats) and the matched label.
class Method {
 public:
  explicit Method(uint32_t y_dim) : y_dim_(y_dim) {}
  virtual ~Method() = default;
  virtual std::string name() const = 0;
  virtual void Load(const float* x, const float* y, uint8_t label) { Learn(x, y, label); }  // grow (untimed)
  virtual bool Retrieve(const float* x, float* yhat, uint8_t* label) = 0;
  virtual void Learn(const float* x, const float* y, uint8_t label) = 0;
  virtual nlohmann::json Extra() const { return nlohmann::json::object(); }
  // Cumulative work counters (IHDR only; empty elsewhere). RunMethod reports
  // their growth over the timed phase, per query.
  virtual std::vector<std::pair<std::string, uint64_t>> Work() const { return {}; }

 protected:
  void Label(uint32_t id, uint8_t label) {
    if (id >= labels_.size()) labels_.resize(id + 1, 255);
    labels_[id] = label;
  }
  uint8_t LabelOf(uint32_t id) const { return id < labels_.size() ? labels_[id] : 255; }
  uint32_t y_dim_;
  std::vector<uint8_t> labels_;
};

using sail::bench::ApplyBacktrackEnv;
using sail::bench::ApplyParamsEnv;
using sail::bench::ApplySketchEnv;
using sail::bench::ApplyTemporalEnv;
using sail::bench::ApplyRegionEnv;

// IHDR or brute force behind the Regressor interface.
class RegressorMethod final : public Method {
 public:
  // IHDR's answer rules, to show what each costs and buys: kDefault (primary
  // region and backtracking, "ihdr"), kRegion (session 4's answer, no
  // backtracking, "ihdr_region") and kLeaf (version 3's answer, the primary
  // leaf alone, "ihdr_leaf").
  enum class Answer { kDefault, kRegion, kLeaf };
  RegressorMethod(sail::engine::RegressorKind kind, uint32_t y_dim, Answer answer = Answer::kDefault)
      : Method(y_dim), kind_(kind), answer_(answer) {
    sail::engine::RegressorOptions o;
    o.kind = kind;
    o.shape = {kDim, y_dim, 0};
    o.params.delta_x = 0.0f;
    if (kind == sail::engine::RegressorKind::kIhdr) ApplyParamsEnv(o.params);
    params_ = o.params;
    r_ = std::move(sail::engine::OpenRegressor(o)).value();
    ApplyRegionEnv(r_.get());
    ApplyBacktrackEnv(r_.get());
    ApplySketchEnv(r_.get());
    if (auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r_.get())) {
      // The older answer rules had no temporal candidates (session 19).
      if (answer_ != Answer::kDefault) t->set_backtrack(0), t->set_temporal(false);
      if (answer_ == Answer::kLeaf) t->set_primary_region(0, 0, 0.0);
    }
    if (answer_ == Answer::kDefault) ApplyTemporalEnv(r_.get());
  }
  std::string name() const override {
    if (kind_ != sail::engine::RegressorKind::kIhdr) return "brute_force";
    return answer_ == Answer::kLeaf ? "ihdr_leaf" : answer_ == Answer::kRegion ? "ihdr_region" : "ihdr";
  }
  void Load(const float* x, const float* y, uint8_t label) override {
    if (kind_ == sail::engine::RegressorKind::kIhdr) return Learn(x, y, label);
    auto id = static_cast<sail::engine::ihdr::BruteForceRegressor*>(r_.get())->Append({x, kDim}, {y, y_dim_});
    if (id.ok()) Label(*id, label);
  }
  bool Retrieve(const float* x, float* yhat, uint8_t* label) override {
    const auto got = r_->Retrieve({x, kDim});
    if (!got.found()) return false;
    std::copy(got.y_mean.begin(), got.y_mean.end(), yhat);
    *label = LabelOf(got.prototype);
    return true;
  }
  void Learn(const float* x, const float* y, uint8_t label) override {
    const auto res = r_->Learn({x, kDim}, {y, y_dim_});
    if (res.ok() && res->created) Label(res->prototype, label);
  }
  std::vector<std::pair<std::string, uint64_t>> Work() const override {
    const auto* t = dynamic_cast<const sail::engine::ihdr::IhdrRegressor*>(r_.get());
    if (t == nullptr) return {};
    const auto& w = t->work();
    return {{"nodes_scored", w.nodes_scored}, {"leaves_scanned", w.leaves_scanned}, {"leaf_reads", w.leaf_reads},
            {"region_nodes", w.region_nodes}, {"region_reads", w.region_reads}, {"backtracks", w.backtracks},
            {"bt_nodes", w.bt_nodes},         {"bt_leaves", w.bt_leaves},         {"bt_reads", w.bt_reads},
            {"sketch_skips", w.sketch_skips}, {"temporal_reads", w.temporal_reads},
            {"chain_reads", w.chain_reads}};
  }
  nlohmann::json Extra() const override {
    if (kind_ != sail::engine::RegressorKind::kIhdr) return nlohmann::json::object();
    const auto st = r_->Stats();
    nlohmann::json e = {{"nodes", st.nodes}, {"depth", st.depth}, {"memory_bytes", st.memory_bytes},
                        {"q", params_.q}, {"leaf_capacity", params_.leaf_capacity}, {"beam", params_.beam}};
    if (const auto* t = dynamic_cast<const sail::engine::ihdr::IhdrRegressor*>(r_.get())) {
      e["row_sketch"] = t->row_sketch_ready();
      e["row_sketch_captured"] = t->row_sketch_captured();
      e["row_sketch_bytes"] = t->row_sketch_bytes();
      e["temporal"] = t->temporal();
      // Arena growths inside a Learn beyond what PrepareLearn reserved: a
      // full disk there would leave the tree half updated (docs/ihdr.md
      // "Storage failures"); 0 means every Learn of the run was covered.
      e["unreserved_growths"] = t->unreserved_growths();
    }
    return e;
  }

 private:
  sail::engine::RegressorKind kind_;
  Answer answer_ = Answer::kDefault;
  sail::engine::IhdrParams params_;
  std::unique_ptr<sail::engine::Regressor> r_;
};

// A store of y per id for the ANN indexes.
class AnnMethod : public Method {
 public:
  using Method::Method;

 protected:
  void Store(uint32_t id, const float* y, uint8_t label) {
    Label(id, label);
    if (ys_.size() < (size_t{id} + 1) * y_dim_) ys_.resize((size_t{id} + 1) * y_dim_);
    std::copy(y, y + y_dim_, ys_.begin() + static_cast<std::ptrdiff_t>(size_t{id} * y_dim_));
  }
  void Answer(uint32_t id, float* yhat, uint8_t* label) const {
    std::copy(ys_.begin() + static_cast<std::ptrdiff_t>(size_t{id} * y_dim_),
              ys_.begin() + static_cast<std::ptrdiff_t>((size_t{id} + 1) * y_dim_), yhat);
    *label = LabelOf(id);
  }
  std::vector<float> ys_;
};

class HnswMethod final : public AnnMethod {
 public:
  HnswMethod(size_t max_elements, uint32_t y_dim)
      : AnnMethod(y_dim), space_(kDim), index_(&space_, max_elements, 16, 40) {
    index_.setEf(32);
  }
  std::string name() const override { return "hnswlib"; }
  bool Retrieve(const float* x, float* yhat, uint8_t* label) override {
    if (n_ == 0) return false;
    auto res = index_.searchKnn(x, 1);
    Answer(static_cast<uint32_t>(res.top().second), yhat, label);
    return true;
  }
  void Learn(const float* x, const float* y, uint8_t label) override {
    index_.addPoint(x, n_);
    Store(n_++, y, label);
  }
  nlohmann::json Extra() const override { return {{"M", 16}, {"ef_construction", 40}, {"ef_search", 32}}; }

 private:
  hnswlib::L2Space space_;
  hnswlib::HierarchicalNSW<float> index_;
  uint32_t n_ = 0;
};

class FaissMethod final : public AnnMethod {
 public:
  explicit FaissMethod(uint32_t y_dim) : AnnMethod(y_dim), index_(kDim, 16) {
    index_.hnsw.efConstruction = 40;
    index_.hnsw.efSearch = 32;
  }
  std::string name() const override { return "faiss_hnswflat"; }
  void Load(const float* x, const float* y, uint8_t label) override {
    pending_.insert(pending_.end(), x, x + kDim);
    Store(n_++, y, label);
    if (pending_.size() == 1000 * kDim) Drain();
  }
  bool Retrieve(const float* x, float* yhat, uint8_t* label) override {
    Drain();
    if (n_ == 0) return false;
    faiss::Index::idx_t id = -1;
    float dist = 0;
    index_.search(1, x, 1, &dist, &id);
    if (id < 0) return false;
    Answer(static_cast<uint32_t>(id), yhat, label);
    return true;
  }
  void Learn(const float* x, const float* y, uint8_t label) override {
    Drain();
    index_.add(1, x);
    Store(n_++, y, label);
  }
  nlohmann::json Extra() const override { return {{"M", 16}, {"ef_construction", 40}, {"ef_search", 32}}; }

 private:
  void Drain() {
    if (pending_.empty()) return;
    index_.add(static_cast<faiss::Index::idx_t>(pending_.size() / kDim), pending_.data());
    pending_.clear();
  }
  faiss::IndexHNSWFlat index_;
  std::vector<float> pending_;
  uint32_t n_ = 0;
};

// Total variance of the true y over the query block [from, from + n): the MSE
// of predicting that block's mean (the NMSE denominator).
double YVariance(const Dataset& d, size_t from, size_t n) {
  n = std::min(n, d.n_query() - std::min(from, d.n_query()));
  if (n == 0) return 1.0;
  std::vector<double> mean(d.y_dim, 0.0);
  for (size_t i = from; i < from + n; ++i)
    for (uint32_t k = 0; k < d.y_dim; ++k) mean[k] += d.qy(i)[k];
  for (double& v : mean) v /= static_cast<double>(n);
  double var = 0;
  for (size_t i = from; i < from + n; ++i)
    for (uint32_t k = 0; k < d.y_dim; ++k) var += (d.qy(i)[k] - mean[k]) * (d.qy(i)[k] - mean[k]);
  var /= static_cast<double>(n);
  return var > 0 ? var : 1.0;
}

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t i = std::min(v.size() - 1, static_cast<size_t>(p * static_cast<double>(v.size() - 1) + 0.5));
  return v[i];
}

nlohmann::json RunMethod(Method& m, const Dataset& d, const std::vector<size_t>& sizes, size_t timed,
                         double bf_seconds) {
  nlohmann::json out = nlohmann::json::array();
  const uint64_t rss0 = RssBytes();
  size_t loaded = 0, total = 0, qat = 0;
  const auto build0 = Clock::now();
  double build_seconds = 0;
  for (size_t si = 0; si < sizes.size(); ++si) {
    const size_t s = sizes[si];
    const auto b0 = Clock::now();
    while (total < s && loaded < d.n_train()) {
      m.Load(d.train.data() + loaded * kDim, d.ty(loaded), d.train_label[loaded]);
      ++loaded, ++total;
    }
    build_seconds += std::chrono::duration<double>(Clock::now() - b0).count();
    const size_t at_size = total;
    const uint64_t rss = RssBytes();
    std::vector<double> step_us, retrieve_us, sq_err;
    std::vector<int> correct;
    std::vector<float> yhat(d.y_dim);
    const auto work0 = m.Work();
    const auto t0 = Clock::now();
    for (size_t i = 0; i < timed && qat < d.n_query(); ++i, ++qat) {
      const float* x = d.query.data() + qat * kDim;
      uint8_t got = 255;
      const auto a = Clock::now();
      const bool found = m.Retrieve(x, yhat.data(), &got);
      const auto b = Clock::now();
      m.Learn(x, d.qy(qat), d.query_label[qat]);
      const auto c = Clock::now();
      ++total;
      step_us.push_back(std::chrono::duration<double, std::micro>(c - a).count());
      retrieve_us.push_back(std::chrono::duration<double, std::micro>(b - a).count());
      correct.push_back(found && got == d.query_label[qat] ? 1 : 0);
      double e = 0;
      for (uint32_t k = 0; k < d.y_dim; ++k) {
        const double t = (found ? yhat[k] : 0.0) - d.qy(qat)[k];
        e += t * t;
      }
      sq_err.push_back(e);
      if (m.name() == "brute_force" && i >= 9 && std::chrono::duration<double>(Clock::now() - t0).count() > bf_seconds) {
        ++qat;
        break;
      }
    }
    // Brute force out of budget: it still stores the rest of this checkpoint's
    // query block (untimed, unscored), so that at every checkpoint every method
    // holds the same prototypes (the training prefix and all earlier queries).
    for (; qat < std::min((si + 1) * timed, d.n_query()); ++qat, ++total) {
      m.Load(d.query.data() + qat * kDim, d.qy(qat), d.query_label[qat]);
    }
    qat = (si + 1) * timed;
    double acc = 0;
    for (int c : correct) acc += c;
    double mse = 0;
    for (double e : sq_err) mse += e;
    mse = sq_err.empty() ? 0.0 : mse / static_cast<double>(sq_err.size());
    const double var = YVariance(d, si * timed, timed);
    nlohmann::json j = {{"method", m.name()},
                        {"dataset", d.name},
                        {"prototypes", at_size},
                        {"first_query", si * timed},
                        {"timed_samples", step_us.size()},
                        {"learn_retrieve_us_p50", Percentile(step_us, 0.5)},
                        {"learn_retrieve_us_p99", Percentile(step_us, 0.99)},
                        {"retrieve_us_p50", Percentile(retrieve_us, 0.5)},
                        {"accuracy", correct.empty() ? 0.0 : acc / static_cast<double>(correct.size())},
                        {"correct", correct},
                        {"sq_err", sq_err},
                        {"mse", mse},
                        {"nmse", mse / var},
                        {"y_variance", var},
                        {"memory_bytes_per_prototype", static_cast<double>(rss - rss0) / static_cast<double>(at_size)},
                        {"build_seconds", build_seconds}};
    const auto work1 = m.Work();
    if (!work1.empty() && !step_us.empty()) {
      // Learn + retrieve of the timed queries (a query's Learn reuses its
      // Retrieve's search, so nodes_scored and leaf_reads are mostly Retrieve's).
      nlohmann::json w = nlohmann::json::object();
      for (size_t k = 0; k < work1.size(); ++k)
        w[work1[k].first] = static_cast<double>(work1[k].second - work0[k].second) / static_cast<double>(step_us.size());
      j["work_per_query"] = w;
    }
    const nlohmann::json extra = m.Extra();
    for (auto& [k, v] : extra.items()) j[k] = v;
    std::fprintf(stderr, "%s %s N=%zu p50=%.1fus p99=%.1fus acc=%.3f nmse=%.3f (%zu) mem/proto=%.0f B build=%.1fs\n",
                 d.name.c_str(), m.name().c_str(), at_size, j["learn_retrieve_us_p50"].get<double>(),
                 j["learn_retrieve_us_p99"].get<double>(), j["accuracy"].get<double>(), j["nmse"].get<double>(),
                 step_us.size(),
                 j["memory_bytes_per_prototype"].get<double>(), build_seconds);
    out.push_back(j);
  }
  (void)build0;
  return out;
}


// The quality reference: the exact nearest neighbour (Euclidean) of every
// query, prequential like the methods (the memory at query i of a checkpoint:
// the training prefix and all earlier queries, which every method holds).
// Untimed. An Eigen GEMM over blocks of the memory ranks by |m|² − 2m·q (float)
// and keeps 8 candidates per query; they are re-ranked by the distance summed
// in double, together with the earlier queries of the block. So its answers
// are brute force's up to float ties. Returns rows like RunMethod's (method
// "exact_nn"), with quality only.
nlohmann::json ExactReference(const Dataset& d, const std::vector<size_t>& sizes, size_t timed) {
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using ConstRows = Eigen::Map<const RowMat>;
  nlohmann::json out = nlohmann::json::array();
  auto y_of = [&](size_t id) { return id < d.n_train() ? d.ty(id) : d.qy(id - d.n_train()); };
  auto x_of = [&](size_t id) {
    return id < d.n_train() ? d.train.data() + id * kDim : d.query.data() + (id - d.n_train()) * kDim;
  };
  auto label_of = [&](size_t id) { return id < d.n_train() ? d.train_label[id] : d.query_label[id - d.n_train()]; };
  auto dist = [&](const float* a, const float* b) {
    double s = 0;
    for (uint32_t k = 0; k < kDim; ++k) s += (double(a[k]) - b[k]) * (double(a[k]) - b[k]);
    return s;
  };
  constexpr int kCand = 8;
  constexpr size_t kBlock = 4096;
  const auto t0 = Clock::now();
  size_t qat = 0;
  for (size_t si = 0; si < sizes.size(); ++si) {
    // The methods' memory at this checkpoint: sizes[si] prototypes in all, of
    // which the queries of the earlier checkpoints (RunMethod counts both).
    const size_t from = qat, n = std::min(timed, d.n_query() - std::min(from, d.n_query()));
    const size_t loaded = std::min(sizes[si] - std::min(sizes[si], from), d.n_train());
    if (n == 0) break;
    const ConstRows Q(d.query.data() + from * kDim, static_cast<Eigen::Index>(n), kDim);
    // Candidates per query: (score, id), ascending, kCand slots.
    std::vector<std::pair<float, size_t>> cand(n * kCand, {std::numeric_limits<float>::infinity(), 0});
    auto scan = [&](const float* rows, size_t count, size_t id0) {
      for (size_t b = 0; b < count; b += kBlock) {
        const size_t m = std::min(kBlock, count - b);
        const ConstRows M(rows + b * kDim, static_cast<Eigen::Index>(m), kDim);
        const Eigen::VectorXf norms = M.rowwise().squaredNorm();
        const Eigen::MatrixXf dots = M * Q.transpose();  // m × n
        for (size_t i = 0; i < n; ++i) {
          auto* c = cand.data() + i * kCand;
          for (size_t r = 0; r < m; ++r) {
            const float sc = norms[static_cast<Eigen::Index>(r)] - 2.0f * dots(static_cast<Eigen::Index>(r), static_cast<Eigen::Index>(i));
            if (!(sc < c[kCand - 1].first)) continue;
            int at = kCand - 1;
            while (at > 0 && c[at - 1].first > sc) c[at] = c[at - 1], --at;
            c[at] = {sc, id0 + b + r};
          }
        }
      }
    };
    scan(d.train.data(), loaded, 0);
    scan(d.query.data(), from, d.n_train());
    std::vector<int> correct;
    std::vector<double> sq_err;
    for (size_t i = 0; i < n; ++i) {
      const float* x = d.query.data() + (from + i) * kDim;
      double best = std::numeric_limits<double>::infinity();
      size_t bid = 0;
      bool found = false;
      for (int c = 0; c < kCand; ++c) {
        const auto& [sc, id] = cand[i * kCand + c];
        if (!(sc < std::numeric_limits<float>::infinity())) continue;
        const double e = dist(x, x_of(id));
        if (e < best) best = e, bid = id, found = true;
      }
      for (size_t j = from; j < from + i; ++j) {
        const double e = dist(x, d.query.data() + j * kDim);
        if (e < best) best = e, bid = d.n_train() + j, found = true;
      }
      double e = 0;
      for (uint32_t k = 0; k < d.y_dim; ++k) {
        const double t = (found ? y_of(bid)[k] : 0.0) - d.qy(from + i)[k];
        e += t * t;
      }
      sq_err.push_back(e);
      correct.push_back(found && label_of(bid) == d.query_label[from + i] ? 1 : 0);
    }
    qat = from + n;
    double acc = 0, mse = 0;
    for (int c : correct) acc += c;
    for (double e : sq_err) mse += e;
    mse = sq_err.empty() ? 0.0 : mse / static_cast<double>(sq_err.size());
    const double var = YVariance(d, from, timed);
    nlohmann::json j = {{"method", "exact_nn"}, {"dataset", d.name}, {"prototypes", loaded + from}, {"first_query", from},
                        {"timed_samples", 0}, {"quality_samples", n},
                        {"accuracy", correct.empty() ? 0.0 : acc / static_cast<double>(correct.size())},
                        {"correct", correct}, {"sq_err", sq_err}, {"mse", mse},
                        {"nmse", mse / var},
                        {"y_variance", var},
                        {"reference_seconds", std::chrono::duration<double>(Clock::now() - t0).count()}};
    std::fprintf(stderr, "%s exact_nn N=%zu acc=%.3f nmse=%.3f (%zu) %.0fs\n", d.name.c_str(), loaded + from,
                 j["accuracy"].get<double>(), j["nmse"].get<double>(), n, j["reference_seconds"].get<double>());
    out.push_back(j);
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  setenv("OMP_NUM_THREADS", "1", 1);
  omp_set_num_threads(1);
  CLI::App app{"ihdr_bench: IHDR vs brute force vs hnswlib vs FAISS"};
  std::string json_path = "ihdr_bench.json", fsdd = "/work/shared/fsdd/recordings";
  std::vector<size_t> sizes{10000, 100000, 1000000};
  std::vector<std::string> datasets{"speech", "synthetic"};
  std::vector<std::string> methods{"ihdr", "ihdr_region", "ihdr_leaf", "brute_force", "hnswlib", "faiss_hnswflat"};
  size_t timed = 2000;
  double bf_seconds = 20;
  size_t hnsw_max = 1000000, hnsw_max_synthetic = 1000000, faiss_max = 0;
  app.add_option("--json", json_path, "where to write the JSON results");
  app.add_option("--fsdd", fsdd, "FSDD recordings folder (dataset a)");
  std::vector<int> held_out{9};
  app.add_option("--held-out", held_out,
                 "last digits of the FSDD recording indices held out as queries (default 9; with 8,9 and --timed 1600 "
                 "every query of three checkpoints is a first pass)")
      ->delimiter(',')
      ->check(CLI::Range(0, 9));
  app.add_option("--sizes", sizes, "prototype counts to measure at")->delimiter(',');
  app.add_option("--datasets", datasets, "speech,synthetic")->delimiter(',');
  app.add_option("--methods", methods, "ihdr,ihdr_region,ihdr_leaf,brute_force,hnswlib,faiss_hnswflat")->delimiter(',');
  app.add_option("--timed", timed, "timed learn+retrieve queries per checkpoint");
  app.add_option("--bf-seconds", bf_seconds, "time budget of brute force per checkpoint");
  app.add_option("--hnsw-max", hnsw_max, "largest size measured for hnswlib/FAISS on speech");
  app.add_option("--hnsw-max-synthetic", hnsw_max_synthetic,
                 "largest size measured for hnswlib/FAISS on synthetic (on its high-intrinsic-dimension data their builds to 1e6 "
                 "take about 8 and 19 minutes here)");
  app.add_option("--faiss-max", faiss_max,
                 "largest size measured for FAISS (both datasets; 0 = as --hnsw-max / --hnsw-max-synthetic)");
  bool exact = true;
  app.add_option("--exact", exact, "also compute the exact nearest neighbour's quality on every query (untimed)");
  CLI11_PARSE(app, argc, argv);
  std::string command;
  for (int i = 0; i < argc; ++i) command += (i ? " " : "") + std::string(argv[i]);
  const std::string load_start = LoadAverage();
  const auto run0 = Clock::now();
  std::sort(sizes.begin(), sizes.end());
  const size_t n_train = sizes.back(), n_query = timed * sizes.size();
  nlohmann::json results = nlohmann::json::array();
  for (const std::string& ds : datasets) {
    const auto g0 = Clock::now();
    Dataset d = ds == "speech" ? Speech(fsdd, n_train, n_query, 7, held_out) : Synthetic(n_train, n_query, 7);
    std::fprintf(stderr, "%s: %zu train, %zu query contexts in %.1fs\n", ds.c_str(), d.n_train(), d.n_query(),
                 std::chrono::duration<double>(Clock::now() - g0).count());
    for (const std::string& mn : methods) {
      std::unique_ptr<Method> m;
      if (mn == "ihdr") m = std::make_unique<RegressorMethod>(sail::engine::RegressorKind::kIhdr, d.y_dim);
      else if (mn == "ihdr_leaf")
        m = std::make_unique<RegressorMethod>(sail::engine::RegressorKind::kIhdr, d.y_dim, RegressorMethod::Answer::kLeaf);
      else if (mn == "ihdr_region")
        m = std::make_unique<RegressorMethod>(sail::engine::RegressorKind::kIhdr, d.y_dim,
                                              RegressorMethod::Answer::kRegion);
      else if (mn == "brute_force")
        m = std::make_unique<RegressorMethod>(sail::engine::RegressorKind::kNearestNeighbor, d.y_dim);
      else if (mn == "hnswlib") m = std::make_unique<HnswMethod>(n_train + n_query + 16, d.y_dim);
      else if (mn == "faiss_hnswflat") m = std::make_unique<FaissMethod>(d.y_dim);
      else { std::fprintf(stderr, "unknown method %s\n", mn.c_str()); return 2; }
      std::vector<size_t> msizes = sizes;
      if (mn == "hnswlib" || mn == "faiss_hnswflat") {
        size_t cap = ds == "synthetic" ? hnsw_max_synthetic : hnsw_max;
        if (mn == "faiss_hnswflat" && faiss_max > 0) cap = std::min(cap, faiss_max);
        msizes.erase(std::remove_if(msizes.begin(), msizes.end(), [&](size_t s) { return s > cap; }), msizes.end());
      }
      for (auto& r : RunMethod(*m, d, msizes, timed, bf_seconds)) {
        r["load_average"] = LoadAverage();
        r["query_contexts_per_pass"] = d.query_per_pass;
        results.push_back(r);
      }
      std::ofstream(json_path + ".partial") << results.dump(2) << "\n";  // survives an interrupted run
    }
    if (exact) {
      for (auto& r : ExactReference(d, sizes, timed)) {
        r["load_average"] = LoadAverage();
        r["query_contexts_per_pass"] = d.query_per_pass;
        results.push_back(r);
      }
      std::ofstream(json_path + ".partial") << results.dump(2) << "\n";
    }
  }
  // Quality on the queries that brute force was timed on (a common subset),
  // and the speed ratio brute force p50 / method p50.
  for (auto& r : results) {
    if (r["method"] == "exact_nn") continue;
    for (const auto& b : results) {
      if (b["method"] == "brute_force" && b["dataset"] == r["dataset"] && b["prototypes"] == r["prototypes"]) {
        const size_t n = b["correct"].size();
        double acc = 0, se = 0;
        for (size_t i = 0; i < n && i < r["correct"].size(); ++i) {
          acc += r["correct"][i].get<int>();
          se += r["sq_err"][i].get<double>();
        }
        const double nm = n == 0 ? 0.0 : static_cast<double>(n);
        r["accuracy_on_brute_force_queries"] = n == 0 ? 0.0 : acc / nm;
        // Normalised like the method's own NMSE (same block variance).
        r["nmse_on_brute_force_queries"] = n == 0 ? 0.0 : se / nm / r["y_variance"].get<double>();
        r["brute_force_p50_over_p50"] =
            b["learn_retrieve_us_p50"].get<double>() / std::max(1e-9, r["learn_retrieve_us_p50"].get<double>());
      }
    }
  }
  // Speech quality split at the first replayed query: NMSE over the queries of
  // the first pass over the held-out recordings (utterances no method has
  // heard) and over the replays (whose earlier passes every method holds),
  // each normalised by the block's variance like "nmse".
  for (auto& r : results) {
    const size_t per_pass = r.value("query_contexts_per_pass", size_t{0});
    if (per_pass == 0 || !r.contains("first_query")) continue;
    const double var = r["y_variance"].get<double>();
    const size_t q0 = r["first_query"].get<size_t>();
    double se[2] = {0, 0};
    size_t n[2] = {0, 0};
    for (size_t i = 0; i < r["sq_err"].size(); ++i) {
      const int replay = q0 + i >= per_pass ? 1 : 0;
      se[replay] += r["sq_err"][i].get<double>();
      ++n[replay];
    }
    r["queries_first_pass"] = n[0];
    r["queries_replayed"] = n[1];
    r["nmse_first_pass"] = n[0] == 0 ? 0.0 : se[0] / static_cast<double>(n[0]) / var;
    r["nmse_replayed"] = n[1] == 0 ? 0.0 : se[1] / static_cast<double>(n[1]) / var;
  }
  // Paired against exact_nn on the same queries (every method but brute force
  // answers all of a checkpoint's queries): per-query differences of the
  // squared error (normalised like "nmse", so their mean is the NMSE
  // difference) and of correctness. The estimates are the means over all
  // queries. Consecutive queries are contexts of the same utterance and not
  // independent, so the 95 % intervals take their standard error from the
  // means of kBatches consecutive batches (batch means, t with kBatches − 1
  // degrees of freedom), not from the per-query spread.
  constexpr size_t kBatches = 40;
  constexpr double kT39 = 2.0227;  // t quantile 0.975, 39 degrees of freedom
  static_assert(kBatches == 40, "kT39 is the quantile for 39 degrees of freedom");
  for (auto& r : results) {
    if (r["method"] == "exact_nn") continue;
    for (const auto& e : results) {
      if (e["method"] != "exact_nn" || e["dataset"] != r["dataset"] || e["prototypes"] != r["prototypes"]) continue;
      const size_t n = r["sq_err"].size();
      const size_t q0 = r.value("first_query", size_t{0}), e0 = e.value("first_query", size_t{0});
      if (n != e["sq_err"].size() || q0 != e0 || n < 10 * kBatches) {
        std::fprintf(stderr,
                     "%s %s N=%zu: not paired with exact_nn (%zu queries from query %zu against %zu from %zu; "
                     "at least %zu needed)\n",
                     r["dataset"].get<std::string>().c_str(), r["method"].get<std::string>().c_str(),
                     r["prototypes"].get<size_t>(), n, q0, e["sq_err"].size(), e0, 10 * kBatches);
        continue;
      }
      const double var = r["y_variance"].get<double>();  // the block's, exact_nn's too
      double bm_se[kBatches] = {}, bm_acc[kBatches] = {}, sum_se = 0, sum_acc = 0;
      size_t bn[kBatches] = {};
      size_t only_method = 0, only_exact = 0;
      for (size_t i = 0; i < n; ++i) {
        const size_t b = i * kBatches / n;
        const int cm = r["correct"][i].get<int>(), ce = e["correct"][i].get<int>();
        const double dse = (r["sq_err"][i].get<double>() - e["sq_err"][i].get<double>()) / var;
        bm_se[b] += dse, sum_se += dse;
        bm_acc[b] += cm - ce, sum_acc += cm - ce;
        ++bn[b];
        only_method += cm > ce;
        only_exact += ce > cm;
      }
      auto interval = [&](double* sum, double total) {
        const double mean = total / static_cast<double>(n);
        double bmean = 0, ss = 0;
        for (size_t b = 0; b < kBatches; ++b) sum[b] /= static_cast<double>(bn[b]);
        for (size_t b = 0; b < kBatches; ++b) bmean += sum[b] / kBatches;
        for (size_t b = 0; b < kBatches; ++b) ss += (sum[b] - bmean) * (sum[b] - bmean);
        const double half = kT39 * std::sqrt(ss / (kBatches - 1) / kBatches);
        return std::array<double, 3>{mean, mean - half, mean + half};
      };
      const auto dn = interval(bm_se, sum_se), da = interval(bm_acc, sum_acc);
      r["vs_exact_nn"] = {{"queries", n},
                          {"batches", kBatches},
                          {"nmse_diff", dn[0]},
                          {"nmse_diff_ci95", {dn[1], dn[2]}},
                          {"accuracy_diff", da[0]},
                          {"accuracy_diff_ci95", {da[1], da[2]}},
                          {"only_method_correct", only_method},
                          {"only_exact_correct", only_exact}};
    }
  }
  for (auto& r : results) {
    r.erase("correct");
    r.erase("sq_err");
    r.erase("y_variance");
  }
  nlohmann::json doc = {{"command", command},
                        {"load_average_start", load_start},
                        {"load_average_end", LoadAverage()},
                        {"run_seconds", std::chrono::duration<double>(Clock::now() - run0).count()},
                        {"y", {{"speech", "13 MFCCs of the newest frame 5 ticks ahead (NMSE)"},
                               {"synthetic", "one-hot label (accuracy)"}}},
                        {"results", results}};
  std::ofstream(json_path) << doc.dump(2) << "\n";
  std::printf("| dataset | method | prototypes | learn+retrieve p50 µs | p99 µs | retrieve p50 µs | BF p50 / p50 | NMSE | accuracy (queries) | NMSE / acc. on BF queries | bytes/prototype | depth |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : results) {
    if (r["method"] == "exact_nn") {
      std::printf("| %s | exact_nn (untimed reference) | %zu | — | — | — | — | %.3f | %.3f (%zu) | — | — | — |\n",
                  r["dataset"].get<std::string>().c_str(), r["prototypes"].get<size_t>(), r["nmse"].get<double>(),
                  r["accuracy"].get<double>(), r["quality_samples"].get<size_t>());
      continue;
    }
    std::printf("| %s | %s | %zu | %.1f | %.1f | %.1f | %.1f | %.3f | %.3f (%zu) | %.3f / %.3f | %.0f | %s |\n",
                r["dataset"].get<std::string>().c_str(), r["method"].get<std::string>().c_str(),
                r["prototypes"].get<size_t>(), r["learn_retrieve_us_p50"].get<double>(),
                r["learn_retrieve_us_p99"].get<double>(), r["retrieve_us_p50"].get<double>(),
                r.value("brute_force_p50_over_p50", 0.0), r["nmse"].get<double>(), r["accuracy"].get<double>(),
                r["timed_samples"].get<size_t>(), r.value("nmse_on_brute_force_queries", 0.0),
                r.value("accuracy_on_brute_force_queries", 0.0), r["memory_bytes_per_prototype"].get<double>(),
                r.contains("depth") ? std::to_string(r["depth"].get<uint32_t>()).c_str() : "");
  }
  std::printf("\n| dataset | method | prototypes | NMSE − exact NN [95 %% CI] | accuracy − exact NN [95 %% CI] | right only here / only by exact NN |\n");
  std::printf("|---|---|---|---|---|---|\n");
  for (const auto& r : results) {
    if (!r.contains("vs_exact_nn")) continue;
    const auto& v = r["vs_exact_nn"];
    std::printf("| %s | %s | %zu | %+.4f [%+.4f, %+.4f] | %+.4f [%+.4f, %+.4f] | %zu / %zu |\n",
                r["dataset"].get<std::string>().c_str(), r["method"].get<std::string>().c_str(),
                r["prototypes"].get<size_t>(), v["nmse_diff"].get<double>(), v["nmse_diff_ci95"][0].get<double>(),
                v["nmse_diff_ci95"][1].get<double>(), v["accuracy_diff"].get<double>(),
                v["accuracy_diff_ci95"][0].get<double>(), v["accuracy_diff_ci95"][1].get<double>(),
                v["only_method_correct"].get<size_t>(), v["only_exact_correct"].get<size_t>());
  }
  return 0;
}
