// ihdr_bench: learn+retrieve cost, memory and quality of IHDR against its peers
// (brute-force nearest prototype, hnswlib HNSW, FAISS IndexHNSWFlat), at 1e4,
// 1e5 and 1e6 prototypes, on
//   (a) "speech": 540-d contexts of real speech (FSDD through audio/'s front
//       end; the recordings numbered *9 held out for the queries; the training stream is the
//       other speakers' recordings replayed in passes with a different start
//       offset and a little noise per pass, to reach 1e6 distinct contexts);
//   (b) "synthetic": 540-d points around 10,000 Gaussian cluster centres.
// Labels: the spoken digit / the cluster id mod 10; y is their one-hot code.
// Quality = accuracy of the retrieved prototype's label (argmax of ȳ) on held-out
// queries. Every memory is grown by its own insert (IHDR by Learn with δx = 0,
// so every sample is a prototype); at each checkpoint the timed phase runs, per
// query, retrieve then learn (prequential), on ONE thread. Brute force at large
// N is timed on as many queries as fit in --bf-seconds.
// Output: a JSON document (--json) and a markdown table on stdout.
#include <faiss/IndexHNSW.h>
#include <omp.h>
#include <hnswlib/hnswlib.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <unistd.h>
#include <vector>

#include "audio/audio_file.h"
#include "audio/front_end.h"
#include "engine/ihdr/brute_force.h"
#include "engine/ihdr/open_regressor.h"

namespace {

using Clock = std::chrono::steady_clock;
constexpr uint32_t kDim = 540, kLabels = 10;

struct Dataset {
  std::string name;
  std::vector<float> train;   // n_train × kDim
  std::vector<uint8_t> train_label;
  std::vector<float> query;   // n_query × kDim
  std::vector<uint8_t> query_label;
  size_t n_train() const { return train_label.size(); }
  size_t n_query() const { return query_label.size(); }
};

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
  const int clusters = 10000;
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> g(0.0f, 1.0f);
  std::vector<float> centres(size_t{clusters} * kDim);
  for (float& v : centres) v = g(rng);
  std::uniform_int_distribution<int> pick(0, clusters - 1);
  const float spread = 0.8f;
  auto make = [&](size_t n, std::vector<float>& x, std::vector<uint8_t>& lab) {
    x.resize(n * kDim);
    lab.resize(n);
    for (size_t i = 0; i < n; ++i) {
      const int c = pick(rng);
      lab[i] = static_cast<uint8_t>(c % kLabels);
      for (uint32_t k = 0; k < kDim; ++k) x[i * kDim + k] = centres[size_t(c) * kDim + k] + spread * g(rng);
    }
  };
  make(n_train, d.train, d.train_label);
  make(n_query, d.query, d.query_label);
  return d;
}

struct Recording {
  std::vector<float> samples;
  uint8_t digit;
  std::string speaker;
  int index;
};

// Runs each recording through the front end; emits a context per tick from
// the 5th tick of each recording on.
void SpeechContexts(const std::vector<const Recording*>& recs, int pass, uint64_t seed, size_t limit,
                    std::vector<float>& x, std::vector<uint8_t>& lab) {
  std::mt19937_64 rng(seed * 1000003 + static_cast<uint64_t>(pass));
  std::normal_distribution<float> g(0.0f, 1.0f);
  const float noise = 0.001f * static_cast<float>(pass % 4);
  const size_t offset = static_cast<size_t>(pass * 37) % 200;
  const std::vector<float> eff(4, 0.0f);
  std::vector<float> hop(200);
  for (const Recording* r : recs) {
    // A fresh front end per recording: a 30-frame context (0.54 s) is longer
    // than most FSDD recordings, so back-to-back streaming would label
    // contexts mostly made of the previous digit.
    sail::audio::AudioFrontEnd fe(sail::audio::ContextLayout{4});
    int tick = 0;
    for (size_t at = offset; at + 200 <= r->samples.size(); at += 200, ++tick) {
      for (size_t k = 0; k < 200; ++k) hop[k] = r->samples[at + k] + (noise > 0 ? noise * g(rng) : 0.0f);
      fe.Tick(hop, 0.0f, eff, 0.0f);
      if (tick < 5) continue;
      const auto c = fe.context();
      x.insert(x.end(), c.begin(), c.end());
      lab.push_back(r->digit);
      if (lab.size() >= limit) return;
    }
  }
}

Dataset Speech(const std::string& dir, size_t n_train, size_t n_query, uint64_t seed) {
  Dataset d;
  d.name = "speech";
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
  // Held out: every recording whose index ends in 9 (unseen utterances of the
  // same speakers, as the agent hears new utterances of its teachers).
  std::vector<const Recording*> train, query;
  for (const auto& r : recs) (r.index % 10 == 9 ? query : train).push_back(&r);
  std::mt19937_64 rng(seed);
  std::shuffle(train.begin(), train.end(), rng);
  std::shuffle(query.begin(), query.end(), rng);
  std::fprintf(stderr, "speech: %zu recordings, %zu speakers, %zu held out\n", recs.size(), speakers.size(),
               query.size());
  d.train.reserve(n_train * kDim);
  for (int pass = 0; d.n_train() < n_train; ++pass) {
    SpeechContexts(train, pass, seed, n_train, d.train, d.train_label);
  }
  for (int pass = 0; d.n_query() < n_query; ++pass) {
    SpeechContexts(query, pass, seed + 1, n_query, d.query, d.query_label);
  }
  return d;
}

// ---- methods -----------------------------------------------------------------

uint8_t Argmax(std::span<const float> y) {
  return static_cast<uint8_t>(std::max_element(y.begin(), y.end()) - y.begin());
}

class Method {
 public:
  virtual ~Method() = default;
  virtual std::string name() const = 0;
  virtual void Load(const float* x, uint8_t label) = 0;       // grow (untimed)
  virtual uint8_t Retrieve(const float* x) = 0;               // label of the match
  virtual void Learn(const float* x, uint8_t label) = 0;
  virtual nlohmann::json Extra() const { return nlohmann::json::object(); }
};

std::vector<float> OneHot(uint8_t label) {
  std::vector<float> y(kLabels, 0.0f);
  y[label] = 1.0f;
  return y;
}

class IhdrMethod final : public Method {
 public:
  IhdrMethod() {
    sail::engine::RegressorOptions o;
    o.kind = sail::engine::RegressorKind::kIhdr;
    o.shape = {kDim, kLabels, 0};
    o.params.delta_x = 0.0f;
    // Parameter experiments (docs/ihdr.md): IHDR_Q, IHDR_LEAF, IHDR_BEAM override the defaults.
    if (const char* v = std::getenv("IHDR_Q")) o.params.q = static_cast<uint32_t>(std::atoi(v));
    if (const char* v = std::getenv("IHDR_LEAF")) o.params.leaf_capacity = static_cast<uint32_t>(std::atoi(v));
    if (const char* v = std::getenv("IHDR_BEAM")) o.params.beam = static_cast<uint32_t>(std::atoi(v));
    params_ = o.params;
    r_ = std::move(sail::engine::OpenRegressor(o)).value();
  }
  std::string name() const override { return "ihdr"; }
  void Load(const float* x, uint8_t label) override { Learn(x, label); }
  uint8_t Retrieve(const float* x) override {
    const auto got = r_->Retrieve({x, kDim});
    return got.found() ? Argmax(got.y_mean) : 255;
  }
  void Learn(const float* x, uint8_t label) override {
    const auto y = OneHot(label);
    (void)r_->Learn({x, kDim}, y);
  }
  nlohmann::json Extra() const override {
    const auto st = r_->Stats();
    return {{"nodes", st.nodes}, {"depth", st.depth}, {"memory_bytes", st.memory_bytes},
            {"q", params_.q}, {"leaf_capacity", params_.leaf_capacity}, {"beam", params_.beam}};
  }

 private:
  sail::engine::IhdrParams params_;
  std::unique_ptr<sail::engine::Regressor> r_;
};

class BruteMethod final : public Method {
 public:
  BruteMethod() {
    sail::engine::RegressorOptions o;
    o.kind = sail::engine::RegressorKind::kNearestNeighbor;
    o.shape = {kDim, kLabels, 0};
    o.params.delta_x = 0.0f;
    r_ = std::move(sail::engine::OpenRegressor(o)).value();
  }
  std::string name() const override { return "brute_force"; }
  void Load(const float* x, uint8_t label) override {
    const auto y = OneHot(label);
    (void)static_cast<sail::engine::ihdr::BruteForceRegressor*>(r_.get())->Append({x, kDim}, y);
  }
  uint8_t Retrieve(const float* x) override {
    const auto got = r_->Retrieve({x, kDim});
    return got.found() ? Argmax(got.y_mean) : 255;
  }
  void Learn(const float* x, uint8_t label) override {
    const auto y = OneHot(label);
    (void)r_->Learn({x, kDim}, y);
  }

 private:
  std::unique_ptr<sail::engine::Regressor> r_;
};

class HnswMethod final : public Method {
 public:
  explicit HnswMethod(size_t max_elements) : space_(kDim), index_(&space_, max_elements, 16, 40) {
    index_.setEf(32);
  }
  std::string name() const override { return "hnswlib"; }
  void Load(const float* x, uint8_t label) override { Learn(x, label); }
  uint8_t Retrieve(const float* x) override {
    if (labels_.empty()) return 255;
    auto res = index_.searchKnn(x, 1);
    return labels_[res.top().second];
  }
  void Learn(const float* x, uint8_t label) override {
    index_.addPoint(x, labels_.size());
    labels_.push_back(label);
  }
  nlohmann::json Extra() const override { return {{"M", 16}, {"ef_construction", 40}, {"ef_search", 32}}; }

 private:
  hnswlib::L2Space space_;
  hnswlib::HierarchicalNSW<float> index_;
  std::vector<uint8_t> labels_;
};

class FaissMethod final : public Method {
 public:
  FaissMethod() : index_(kDim, 16) {
    index_.hnsw.efConstruction = 40;
    index_.hnsw.efSearch = 32;
  }
  std::string name() const override { return "faiss_hnswflat"; }
  void Load(const float* x, uint8_t label) override {
    pending_.insert(pending_.end(), x, x + kDim);
    pending_labels_.push_back(label);
    if (pending_labels_.size() == 1000) Drain();
  }
  uint8_t Retrieve(const float* x) override {
    Drain();
    if (labels_.empty()) return 255;
    faiss::Index::idx_t id = -1;
    float dist = 0;
    index_.search(1, x, 1, &dist, &id);
    return id >= 0 ? labels_[static_cast<size_t>(id)] : 255;
  }
  void Learn(const float* x, uint8_t label) override {
    Drain();
    index_.add(1, x);
    labels_.push_back(label);
  }
  nlohmann::json Extra() const override { return {{"M", 16}, {"ef_construction", 40}, {"ef_search", 32}}; }

 private:
  void Drain() {
    if (pending_labels_.empty()) return;
    index_.add(static_cast<faiss::Index::idx_t>(pending_labels_.size()), pending_.data());
    labels_.insert(labels_.end(), pending_labels_.begin(), pending_labels_.end());
    pending_.clear();
    pending_labels_.clear();
  }
  faiss::IndexHNSWFlat index_;
  std::vector<uint8_t> labels_;
  std::vector<float> pending_;
  std::vector<uint8_t> pending_labels_;
};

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
      m.Load(d.train.data() + loaded * kDim, d.train_label[loaded]);
      ++loaded, ++total;
    }
    build_seconds += std::chrono::duration<double>(Clock::now() - b0).count();
    const size_t at_size = total;
    const uint64_t rss = RssBytes();
    std::vector<double> step_us, retrieve_us;
    std::vector<int> correct;
    const auto t0 = Clock::now();
    for (size_t i = 0; i < timed && qat < d.n_query(); ++i, ++qat) {
      const float* x = d.query.data() + qat * kDim;
      const auto a = Clock::now();
      const uint8_t got = m.Retrieve(x);
      const auto b = Clock::now();
      m.Learn(x, d.query_label[qat]);
      const auto c = Clock::now();
      ++total;
      step_us.push_back(std::chrono::duration<double, std::micro>(c - a).count());
      retrieve_us.push_back(std::chrono::duration<double, std::micro>(b - a).count());
      correct.push_back(got == d.query_label[qat] ? 1 : 0);
      if (m.name() == "brute_force" && i >= 9 && std::chrono::duration<double>(Clock::now() - t0).count() > bf_seconds) {
        ++qat;
        break;
      }
    }
    // Skip the rest of this checkpoint's query block so every method sees the same queries.
    qat = (si + 1) * timed;
    double acc = 0;
    for (int c : correct) acc += c;
    nlohmann::json j = {{"method", m.name()},
                        {"dataset", d.name},
                        {"prototypes", at_size},
                        {"timed_samples", step_us.size()},
                        {"learn_retrieve_us_p50", Percentile(step_us, 0.5)},
                        {"learn_retrieve_us_p99", Percentile(step_us, 0.99)},
                        {"retrieve_us_p50", Percentile(retrieve_us, 0.5)},
                        {"accuracy", correct.empty() ? 0.0 : acc / static_cast<double>(correct.size())},
                        {"correct", correct},
                        {"memory_bytes_per_prototype", static_cast<double>(rss - rss0) / static_cast<double>(at_size)},
                        {"build_seconds", build_seconds}};
    const nlohmann::json extra = m.Extra();
    for (auto& [k, v] : extra.items()) j[k] = v;
    std::fprintf(stderr, "%s %s N=%zu p50=%.1fus p99=%.1fus acc=%.3f (%zu) mem/proto=%.0f B build=%.1fs\n",
                 d.name.c_str(), m.name().c_str(), at_size, j["learn_retrieve_us_p50"].get<double>(),
                 j["learn_retrieve_us_p99"].get<double>(), j["accuracy"].get<double>(), step_us.size(),
                 j["memory_bytes_per_prototype"].get<double>(), build_seconds);
    out.push_back(j);
  }
  (void)build0;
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
  std::vector<std::string> methods{"ihdr", "brute_force", "hnswlib", "faiss_hnswflat"};
  size_t timed = 2000;
  double bf_seconds = 20;
  size_t hnsw_max = 100000;
  app.add_option("--json", json_path, "where to write the JSON results");
  app.add_option("--fsdd", fsdd, "FSDD recordings folder (dataset a)");
  app.add_option("--sizes", sizes, "prototype counts to measure at")->delimiter(',');
  app.add_option("--datasets", datasets, "speech,synthetic")->delimiter(',');
  app.add_option("--methods", methods, "ihdr,brute_force,hnswlib,faiss_hnswflat")->delimiter(',');
  app.add_option("--timed", timed, "timed learn+retrieve queries per checkpoint");
  app.add_option("--bf-seconds", bf_seconds, "time budget of brute force per checkpoint");
  app.add_option("--hnsw-max", hnsw_max, "largest size measured for hnswlib/FAISS (their 1e6 builds take hours on this machine)");
  CLI11_PARSE(app, argc, argv);
  std::sort(sizes.begin(), sizes.end());
  const size_t n_train = sizes.back(), n_query = timed * sizes.size();
  nlohmann::json results = nlohmann::json::array();
  for (const std::string& ds : datasets) {
    const auto g0 = Clock::now();
    Dataset d = ds == "speech" ? Speech(fsdd, n_train, n_query, 7) : Synthetic(n_train, n_query, 7);
    std::fprintf(stderr, "%s: %zu train, %zu query contexts in %.1fs\n", ds.c_str(), d.n_train(), d.n_query(),
                 std::chrono::duration<double>(Clock::now() - g0).count());
    for (const std::string& mn : methods) {
      std::unique_ptr<Method> m;
      if (mn == "ihdr") m = std::make_unique<IhdrMethod>();
      else if (mn == "brute_force") m = std::make_unique<BruteMethod>();
      else if (mn == "hnswlib") m = std::make_unique<HnswMethod>(n_train + n_query + 16);
      else if (mn == "faiss_hnswflat") m = std::make_unique<FaissMethod>();
      else { std::fprintf(stderr, "unknown method %s\n", mn.c_str()); return 2; }
      std::vector<size_t> msizes = sizes;
      if (mn == "hnswlib" || mn == "faiss_hnswflat") {
        msizes.erase(std::remove_if(msizes.begin(), msizes.end(), [&](size_t s) { return s > hnsw_max; }), msizes.end());
      }
      for (auto& r : RunMethod(*m, d, msizes, timed, bf_seconds)) results.push_back(r);
      std::ofstream(json_path + ".partial") << results.dump(2) << "\n";  // survives an interrupted run
    }
  }
  // Accuracy on the queries that brute force was timed on (a common subset).
  for (auto& r : results) {
    for (const auto& b : results) {
      if (b["method"] == "brute_force" && b["dataset"] == r["dataset"] && b["prototypes"] == r["prototypes"]) {
        const size_t n = b["correct"].size();
        double acc = 0;
        for (size_t i = 0; i < n && i < r["correct"].size(); ++i) acc += r["correct"][i].get<int>();
        r["accuracy_on_brute_force_queries"] = n == 0 ? 0.0 : acc / static_cast<double>(n);
      }
    }
  }
  for (auto& r : results) r.erase("correct");
  std::ofstream(json_path) << results.dump(2) << "\n";
  std::printf("| dataset | method | prototypes | learn+retrieve p50 µs | p99 µs | retrieve p50 µs | accuracy | acc. on BF queries | bytes/prototype |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|\n");
  for (const auto& r : results) {
    std::printf("| %s | %s | %zu | %.1f | %.1f | %.1f | %.3f (%zu) | %.3f | %.0f |\n", r["dataset"].get<std::string>().c_str(),
                r["method"].get<std::string>().c_str(), r["prototypes"].get<size_t>(),
                r["learn_retrieve_us_p50"].get<double>(), r["learn_retrieve_us_p99"].get<double>(),
                r["retrieve_us_p50"].get<double>(), r["accuracy"].get<double>(), r["timed_samples"].get<size_t>(),
                r.value("accuracy_on_brute_force_queries", 0.0), r["memory_bytes_per_prototype"].get<double>());
  }
  return 0;
}
