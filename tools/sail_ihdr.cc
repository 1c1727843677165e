// sail-ihdr: the regressor on its own (docs/contract.md "sail-ihdr").
//   sail-ihdr train   --x X.npy --y Y.npy --model DIR [--regressor ihdr|nn] [params]
//   sail-ihdr predict --model DIR --x X.npy --out Y.npy [--backtrack N] [--temporal on|off]
//   sail-ihdr stream  --x X.npy --y Y.npy --out Y.npy [--model DIR] [--regressor ihdr|nn] [--backtrack N]
//                     [--temporal on|off]
// Each prints one JSON summary line {"samples","seconds","prototypes","nodes","depth"}
// (stream adds "mse" and "argmax_error", the prequential errors). Any error is
// one line on stderr ("sail-ihdr: error: ...") and exit status 1.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "engine/ihdr/ihdr.h"
#include "engine/ihdr/model_config.h"
#include "engine/ihdr/open_regressor.h"
#include "tools/npy.h"

namespace {

using sail::Status;
using sail::StatusOr;
using sail::engine::Regressor;
using sail::engine::RegressorKind;
using sail::engine::RegressorOptions;
using sail::tools::Matrix;

struct Args {
  std::string x, y, out, model, regressor;
  sail::engine::IhdrParams params;
  int backtrack = -1;  // IHDR's retrieval backtracking (leaves); -1: its default
  std::string temporal;  // "on" | "off" | "" (its default, on)
};

int Fail(const Status& s) {
  std::fprintf(stderr, "sail-ihdr: error: %s\n", s.ToString().c_str());
  return 1;
}

StatusOr<std::unique_ptr<Regressor>> Open(const Args& a, uint32_t x_dim, uint32_t y_dim, bool create) {
  RegressorOptions o;
  o.directory = a.model;
  o.params = a.params;
  if (a.regressor.empty()) {
    o.kind = RegressorKind::kAny;
  } else {
    SAIL_ASSIGN_OR_RETURN(o.kind, sail::engine::ParseRegressorKind(a.regressor));
  }
  if (create) {
    o.shape = {x_dim, y_dim, 0};
    const bool exists = !a.model.empty() && sail::engine::ihdr::DefaultFileSystem()->Exists(
                                                a.model + "/" + sail::engine::ihdr::kPrototypeFile);
    if (!exists && o.kind == RegressorKind::kAny) o.kind = RegressorKind::kIhdr;
  }
  auto r = sail::engine::OpenRegressor(o);
  if (!r.ok()) return r.status();
  if ((*r)->shape().x_dim != x_dim) {
    return Status::InvalidArgument("X has " + std::to_string(x_dim) + " columns but the model's x_dim is " +
                                   std::to_string((*r)->shape().x_dim));
  }
  if (y_dim != 0 && (*r)->shape().y_dim != y_dim) {
    return Status::InvalidArgument("Y has " + std::to_string(y_dim) + " columns but the model's y_dim is " +
                                   std::to_string((*r)->shape().y_dim));
  }
  if (a.backtrack >= 0) {
    // Retrieval only, not stored in the model: it applies to this run.
    auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r->get());
    if (t == nullptr) return Status::InvalidArgument("--backtrack applies to ihdr models only, this one is nn");
    t->set_backtrack(static_cast<uint32_t>(a.backtrack));
  }
  if (!a.temporal.empty()) {
    auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r->get());
    if (t == nullptr) return Status::InvalidArgument("--temporal applies to ihdr models only, this one is nn");
    t->set_temporal(a.temporal == "on");
  }
  return r;
}

StatusOr<std::pair<Matrix, Matrix>> ReadXY(const Args& a) {
  SAIL_ASSIGN_OR_RETURN(Matrix x, sail::tools::ReadNpy(a.x));
  SAIL_ASSIGN_OR_RETURN(Matrix y, sail::tools::ReadNpy(a.y));
  if (x.rows != y.rows) {
    return Status::InvalidArgument("row counts differ: " + a.x + " has " + std::to_string(x.rows) + ", " + a.y +
                                   " has " + std::to_string(y.rows));
  }
  if (x.cols > (1u << 20) || y.cols > (1u << 20)) return Status::InvalidArgument("too many columns");
  return std::make_pair(std::move(x), std::move(y));
}

void Summary(const Regressor& r, uint64_t samples, double seconds, nlohmann::json extra = {}) {
  const sail::engine::TreeStats st = r.Stats();
  nlohmann::json j = {{"samples", samples}, {"seconds", seconds}, {"prototypes", st.prototypes},
                      {"nodes", st.nodes}, {"depth", st.depth}, {"regressor", std::string(r.kind())}};
  for (auto& [k, v] : extra.items()) j[k] = v;
  std::printf("%s\n", j.dump().c_str());
}

int Train(const Args& a) {
  auto xy = ReadXY(a);
  if (!xy.ok()) return Fail(xy.status());
  const auto& [x, y] = *xy;
  auto r = Open(a, static_cast<uint32_t>(x.cols), static_cast<uint32_t>(y.cols), true);
  if (!r.ok()) return Fail(r.status());
  const auto t0 = std::chrono::steady_clock::now();
  for (uint64_t i = 0; i < x.rows; ++i) {
    auto l = (*r)->Learn({x.row(i), x.cols}, {y.row(i), y.cols});
    if (!l.ok()) return Fail(l.status().WithContext("row " + std::to_string(i)));
  }
  Status s = (*r)->Flush();
  if (!s.ok()) return Fail(s);
  Summary(**r, x.rows, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return 0;
}

int Predict(const Args& a) {
  auto xm = sail::tools::ReadNpy(a.x);
  if (!xm.ok()) return Fail(xm.status());
  auto r = Open(a, static_cast<uint32_t>(xm->cols), 0, false);
  if (!r.ok()) return Fail(r.status());
  Matrix out;
  out.rows = xm->rows;
  out.cols = (*r)->shape().y_dim;
  out.data.assign(out.rows * out.cols, 0.0f);
  const auto t0 = std::chrono::steady_clock::now();
  for (uint64_t i = 0; i < xm->rows; ++i) {
    const sail::engine::Retrieval got = (*r)->Retrieve({xm->row(i), xm->cols});
    if (got.found()) std::copy(got.y_mean.begin(), got.y_mean.end(), out.data.begin() + i * out.cols);
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Status s = sail::tools::WriteNpy(a.out, out);
  if (!s.ok()) return Fail(s);
  Summary(**r, xm->rows, secs);
  return 0;
}

int Stream(const Args& a) {
  auto xy = ReadXY(a);
  if (!xy.ok()) return Fail(xy.status());
  const auto& [x, y] = *xy;
  auto r = Open(a, static_cast<uint32_t>(x.cols), static_cast<uint32_t>(y.cols), true);
  if (!r.ok()) return Fail(r.status());
  Matrix out;
  out.rows = x.rows;
  out.cols = y.cols;
  out.data.assign(out.rows * out.cols, 0.0f);
  double sq = 0;
  uint64_t wrong = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (uint64_t i = 0; i < x.rows; ++i) {
    const sail::engine::Retrieval got = (*r)->Retrieve({x.row(i), x.cols});
    float* o = out.data.data() + i * out.cols;
    if (got.found()) std::copy(got.y_mean.begin(), got.y_mean.end(), o);
    uint64_t ap = 0, at = 0;
    for (uint64_t c = 0; c < y.cols; ++c) {
      const double d = o[c] - y.row(i)[c];
      sq += d * d;
      if (o[c] > o[ap]) ap = c;
      if (y.row(i)[c] > y.row(i)[at]) at = c;
    }
    if (!got.found() || ap != at) ++wrong;
    auto l = (*r)->Learn({x.row(i), x.cols}, {y.row(i), y.cols});
    if (!l.ok()) return Fail(l.status().WithContext("row " + std::to_string(i)));
  }
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  Status s = (*r)->Flush();
  if (s.ok()) s = sail::tools::WriteNpy(a.out, out);
  if (!s.ok()) return Fail(s);
  const double n = std::max<double>(1, static_cast<double>(x.rows));
  Summary(**r, x.rows, secs, {{"mse", sq / n}, {"argmax_error", static_cast<double>(wrong) / n}});
  return 0;
}

void AddParams(CLI::App* c, Args& a) {
  auto& p = a.params;
  c->add_option("--regressor", a.regressor, "ihdr|nn (default: the model's kind, or ihdr for a new model)")
      ->check(CLI::IsMember({"ihdr", "nn"}));
  c->add_option("--delta-x", p.delta_x, "create a prototype when the nearest is farther than this")->capture_default_str();
  c->add_option("--delta-y", p.delta_y, "new y-cluster when y is farther than this")->capture_default_str();
  c->add_option("--q", p.q, "max cluster pairs per internal node")->capture_default_str();
  c->add_option("--leaf-capacity", p.leaf_capacity, "max microclusters per leaf (b_l)")->capture_default_str();
  c->add_option("--refit-cap", p.refit_cap, "a node re-fits its routing only while n <= this (0 = always)")->capture_default_str();
  c->add_option("--spawn-nspp", p.spawn_nspp, "spawn when samples per parameter exceed this (b_s)")->capture_default_str();
  c->add_option("--beam", p.beam, "k of the k-best descent")->capture_default_str();
  c->add_option("--rho2", p.rho2, "Euclidean variance term of the SDNLL metric")->capture_default_str();
  c->add_option("--n-s", p.n_s, "cap of the Euclidean/Mahalanobis weights")->capture_default_str();
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"sail-ihdr: the incremental hierarchical discriminant regressor on its own"};
  app.require_subcommand(1);
  Args a;
  auto* train = app.add_subcommand("train", "learn the rows of X/Y in order, incrementally, into DIR");
  train->add_option("--x", a.x, "inputs, .npy float32 2-D")->required();
  train->add_option("--y", a.y, "outputs, .npy float32 2-D")->required();
  train->add_option("--model", a.model, "model directory (created if missing)")->required();
  AddParams(train, a);
  auto* predict = app.add_subcommand("predict", "write the retrieved output of every row of X");
  predict->add_option("--model", a.model, "model directory")->required();
  predict->add_option("--x", a.x, "inputs, .npy float32 2-D")->required();
  predict->add_option("--out", a.out, "outputs to write (.npy)")->required();
  predict->add_option("--regressor", a.regressor, "ihdr|nn (must match the model)")->check(CLI::IsMember({"ihdr", "nn"}));
  const char* backtrack_help = "ihdr: leaves of retrieval's priority backtracking, 0 = off (default 2; not stored)";
  predict->add_option("--backtrack", a.backtrack, backtrack_help)->check(CLI::Range(0, 4096));
  const char* temporal_help = "ihdr: retrieval's temporal candidates, on|off (default on; not stored)";
  predict->add_option("--temporal", a.temporal, temporal_help)->check(CLI::IsMember({"on", "off"}));
  auto* stream = app.add_subcommand("stream", "prequential: predict each row, then learn it");
  stream->add_option("--x", a.x, "inputs, .npy float32 2-D")->required();
  stream->add_option("--y", a.y, "outputs, .npy float32 2-D")->required();
  stream->add_option("--out", a.out, "predictions to write (.npy)")->required();
  stream->add_option("--model", a.model, "model directory (default: anonymous memory)");
  stream->add_option("--backtrack", a.backtrack, backtrack_help)->check(CLI::Range(0, 4096));
  stream->add_option("--temporal", a.temporal, temporal_help)->check(CLI::IsMember({"on", "off"}));
  AddParams(stream, a);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::fprintf(stderr, "sail-ihdr: error: %s\n", e.what());
    return 2;
  }
  if (*train) return Train(a);
  if (*predict) return Predict(a);
  return Stream(a);
}
