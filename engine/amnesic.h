// The amnesic mean of Weng et al. (CCIPCA, IHDR): an incremental average that
// gives recent samples more weight than 1/n once n is large.
//   x̄(n) = w_old·x̄(n−1) + w_new·x_n,  w_old = (n−1−μ(n))/n,  w_new = (1+μ(n))/n
//   μ(n) = 0                      for n < t1
//        = c·(n−t1)/(t2−t1)       for t1 ≤ n < t2
//        = c + (n−t2)/m           for n ≥ t2
// Sources: MDP toolkit CCIPCANode._amnesic; Luciw amnesic.m (see
// ../shared/design/algorithm.md §1.4). w_new is clipped to 1 so the old
// weight is never negative (n = 1 gives x̄ = x_1).
#ifndef SAIL_ENGINE_AMNESIC_H_
#define SAIL_ENGINE_AMNESIC_H_

#include <algorithm>
#include <cstdint>

namespace sail::engine {

struct AmnesicParams {
  double t1 = 20;
  double t2 = 200;
  double c = 2;
  double m = 2000;
};

struct AmnesicWeights {
  double w_old;
  double w_new;
};

// Weights for the n-th sample (n ≥ 1).
inline AmnesicWeights AmnesicWeightsFor(uint64_t n, const AmnesicParams& p) noexcept {
  const double nd = static_cast<double>(n);
  double mu;
  if (nd < p.t1) {
    mu = 0;
  } else if (nd < p.t2) {
    mu = p.c * (nd - p.t1) / (p.t2 - p.t1);
  } else {
    mu = p.c + (nd - p.t2) / p.m;
  }
  const double w_new = std::min(1.0, (1.0 + mu) / nd);
  return {1.0 - w_new, w_new};
}

}  // namespace sail::engine

#endif  // SAIL_ENGINE_AMNESIC_H_
