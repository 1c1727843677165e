// A Regressor decorator for the agent benchmarks (agent_bench, stress_probe):
// forwards every call to the tree it owns and adds the wall time of each
// Retrieve and Learn to a caller-owned RegressorTimes, so a tick can be split
// into the trees' share and the rest.
//
// Thread-safety: none (as the wrapped tree). The RegressorTimes must outlive
// the decorator.
#ifndef SAIL_BENCH_AGENT_TIMED_REGRESSOR_H_
#define SAIL_BENCH_AGENT_TIMED_REGRESSOR_H_

#include <chrono>
#include <memory>

#include "engine/regressor.h"

namespace sail::engine {

struct RegressorTimes {
  double retrieve_ns = 0, learn_ns = 0;
  double total_ns() const { return retrieve_ns + learn_ns; }
};

class TimedRegressor final : public Regressor {
 public:
  TimedRegressor(std::unique_ptr<Regressor> r, RegressorTimes* t) : r_(std::move(r)), t_(t) {}
  const RegressorShape& shape() const noexcept override { return r_->shape(); }
  std::string_view kind() const noexcept override { return r_->kind(); }
  Retrieval Retrieve(std::span<const float> x) override {
    const auto t0 = Clock::now();
    Retrieval r = r_->Retrieve(x);
    t_->retrieve_ns += std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    return r;
  }
  StatusOr<LearnResult> Learn(std::span<const float> x, std::span<const float> y) override {
    const auto t0 = Clock::now();
    auto r = r_->Learn(x, y);
    t_->learn_ns += std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    return r;
  }
  // Counted as learning time: the agent prepares every tree before it learns.
  Status PrepareLearn() override {
    const auto t0 = Clock::now();
    Status s = r_->PrepareLearn();
    t_->learn_ns += std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
    return s;
  }
  std::span<std::byte> Payload(uint32_t p) override { return r_->Payload(p); }
  std::span<const float> XMean(uint32_t p) const override { return r_->XMean(p); }
  std::span<const float> YMean(uint32_t p) const override { return r_->YMean(p); }
  uint64_t prototype_count() const noexcept override { return r_->prototype_count(); }
  void HashState(Hasher& h) const override { r_->HashState(h); }
  TreeStats Stats() const override { return r_->Stats(); }
  Status Flush() override { return r_->Flush(); }
  // The wrapped tree: the agent sets its retrieval settings there, and
  // stress_probe reads its diagnostics (IhdrRegressor::work()).
  Regressor* underlying() noexcept override { return r_->underlying(); }

 private:
  using Clock = std::chrono::steady_clock;
  std::unique_ptr<Regressor> r_;
  RegressorTimes* t_;
};

}  // namespace sail::engine

#endif  // SAIL_BENCH_AGENT_TIMED_REGRESSOR_H_
