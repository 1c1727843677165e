// BruteForceRegressor: nearest prototype by an exact scan over all prototypes
// (the paper's "nearest neighbour" baseline, `--regressor nn`). Same leaf rule
// as IHDR: a sample farther than delta_x from its nearest prototype creates a
// new one; otherwise it amnesic-updates x̄ and ȳ of the nearest (leaf_amnesic).
// Cost: O(N · x_dim) per call. Ties go to the lowest id.
//
// Storage: one prototypes.arena (PrototypeStore) in the model directory, or
// anonymous memory. Create/open through OpenRegressor (engine/ihdr/open_regressor.h).
// Thread-safety: none (see engine/regressor.h).
#ifndef SAIL_ENGINE_IHDR_BRUTE_FORCE_H_
#define SAIL_ENGINE_IHDR_BRUTE_FORCE_H_

#include <memory>

#include "engine/ihdr/model_config.h"
#include "engine/ihdr/prototype_store.h"
#include "engine/regressor.h"

namespace sail::engine::ihdr {

class BruteForceRegressor final : public Regressor {
 public:
  // Takes ownership of the store. REQUIRES: ValidateConfig(config).ok(),
  // config.kind == "nn".
  BruteForceRegressor(const ModelConfig& config, std::unique_ptr<PrototypeStore> store);
  ~BruteForceRegressor() override;

  const RegressorShape& shape() const noexcept override { return config_.shape; }
  std::string_view kind() const noexcept override { return "nn"; }
  Retrieval Retrieve(std::span<const float> x) override;
  StatusOr<LearnResult> Learn(std::span<const float> x, std::span<const float> y) override;
  // Room for one more prototype.
  Status PrepareLearn() override { return store_->arena().ReserveAhead(1); }
  std::span<std::byte> Payload(uint32_t prototype) override { return store_->payload(prototype); }
  std::span<const float> XMean(uint32_t prototype) const override {
    return {store_->x(prototype), config_.shape.x_dim};
  }
  std::span<const float> YMean(uint32_t prototype) const override {
    return {store_->y(prototype), config_.shape.y_dim};
  }
  uint64_t prototype_count() const noexcept override { return store_->size(); }
  void HashState(Hasher& h) const override;
  TreeStats Stats() const override;
  Status Flush() override;

  const IhdrParams& params() const noexcept { return config_.params; }
  // Bulk loading: creates a prototype (x̄ = x, ȳ = y) without searching, as if
  // x were farther than delta_x from every prototype. For benchmarks that
  // grow a baseline memory to 1e6 prototypes without O(N²) scans.
  StatusOr<uint32_t> Append(std::span<const float> x, std::span<const float> y) {
    return store_->Create(x, y, 0);
  }

 private:
  // Nearest prototype and its squared distance (kNoPrototype when empty).
  std::pair<uint32_t, float> Nearest(std::span<const float> x) const;

  ModelConfig config_;
  std::unique_ptr<PrototypeStore> store_;
};

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_BRUTE_FORCE_H_
