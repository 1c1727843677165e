#include "engine/ihdr/brute_force.h"

#include <cmath>

#include "engine/ihdr/kernels.h"

namespace sail::engine::ihdr {

BruteForceRegressor::BruteForceRegressor(const ModelConfig& config, std::unique_ptr<PrototypeStore> store)
    : config_(config), store_(std::move(store)) {}

BruteForceRegressor::~BruteForceRegressor() { (void)Flush(); }

std::pair<uint32_t, float> BruteForceRegressor::Nearest(std::span<const float> x) const {
  uint32_t best = kNoPrototype;
  float best_d = std::numeric_limits<float>::infinity();
  const uint64_t n = store_->size();
  const uint32_t dim = config_.shape.x_dim;
  for (uint64_t i = 0; i < n; ++i) {
    const float d = SquaredDistance(store_->x(i), x.data(), dim);
    if (d < best_d) {
      best_d = d;
      best = static_cast<uint32_t>(i);
    }
  }
  return {best, best_d};
}

Retrieval BruteForceRegressor::Retrieve(std::span<const float> x) {
  Retrieval r;
  auto [id, d2] = Nearest(x);
  if (id == kNoPrototype) return r;
  r.prototype = id;
  r.distance = std::sqrt(d2);
  r.x_mean = XMean(id);
  r.y_mean = YMean(id);
  r.payload = store_->payload(id);
  return r;
}

StatusOr<LearnResult> BruteForceRegressor::Learn(std::span<const float> x, std::span<const float> y) {
  SAIL_RETURN_IF_ERROR(PrepareLearn());
  auto [id, d2] = Nearest(x);
  LearnResult out;
  const float d = std::sqrt(d2);
  if (id == kNoPrototype || d > config_.params.delta_x) {
    SAIL_ASSIGN_OR_RETURN(out.prototype, store_->Create(x, y, 0));
    out.created = true;
    out.distance = id == kNoPrototype ? 0.0f : d;
    return out;
  }
  store_->Update(id, x, y, config_.params.leaf_amnesic);
  out.prototype = id;
  out.distance = d;
  return out;
}

void BruteForceRegressor::HashState(Hasher& h) const {
  HashConfig(config_, h);
  store_->HashState(h);
}

TreeStats BruteForceRegressor::Stats() const {
  TreeStats s;
  s.prototypes = store_->size();
  s.nodes = 1;
  s.depth = 1;
  s.nodes_per_depth = {1};
  s.prototypes_per_depth = {s.prototypes};
  s.memory_bytes = store_->arena().mapped_bytes();
  return s;
}

Status BruteForceRegressor::Flush() { return store_->arena().Flush(); }

}  // namespace sail::engine::ihdr
