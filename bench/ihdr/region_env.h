// Experiments (docs/ihdr.md "Session 4"): IHDR_REGION="levels,budget,margin"
// overrides the primary region of IHDR's answer
// (IhdrRegressor::set_primary_region) in the IHDR benchmarks. A regressor that
// is not IHDR, an unset variable or text that does not parse leaves it as is.
#ifndef SAIL_BENCH_IHDR_REGION_ENV_H_
#define SAIL_BENCH_IHDR_REGION_ENV_H_

#include <cstdio>
#include <cstdlib>

#include "engine/ihdr/ihdr.h"
#include "engine/regressor.h"

namespace sail::bench {

inline void ApplyRegionEnv(sail::engine::Regressor* r) {
  auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r);
  const char* v = std::getenv("IHDR_REGION");
  if (t == nullptr || v == nullptr) return;
  unsigned levels = 0, budget = 0;
  double margin = 0;
  if (std::sscanf(v, "%u,%u,%lf", &levels, &budget, &margin) == 3) t->set_primary_region(levels, budget, margin);
}

// Parameter experiments (docs/ihdr.md, E3 and "Session 21"): IHDR_Q,
// IHDR_LEAF, IHDR_BEAM and IHDR_DELTA_X override q, leaf_capacity, beam and
// delta_x of a tree about to be made (with δx > 0 the benchmark's sizes count
// samples, not prototypes). An unset variable leaves its parameter as is.
inline void ApplyParamsEnv(sail::engine::ihdr::IhdrParams& p) {
  if (const char* v = std::getenv("IHDR_Q")) p.q = static_cast<uint32_t>(std::atoi(v));
  if (const char* v = std::getenv("IHDR_LEAF")) p.leaf_capacity = static_cast<uint32_t>(std::atoi(v));
  if (const char* v = std::getenv("IHDR_BEAM")) p.beam = static_cast<uint32_t>(std::atoi(v));
  if (const char* v = std::getenv("IHDR_DELTA_X")) p.delta_x = static_cast<float>(std::atof(v));
}

// IHDR_BACKTRACK="leaves" sets IhdrRegressor::set_backtrack (session 13).
inline void ApplyBacktrackEnv(sail::engine::Regressor* r) {
  auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r);
  const char* v = std::getenv("IHDR_BACKTRACK");
  if (t == nullptr || v == nullptr) return;
  unsigned leaves = 0;
  if (std::sscanf(v, "%u", &leaves) == 1) t->set_backtrack(leaves);
}

// IHDR_SKETCH=0 switches the row sketch off (IhdrRegressor::set_row_sketch,
// session 18), =1 on; for A/B runs of the same answers.
inline void ApplySketchEnv(sail::engine::Regressor* r) {
  auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r);
  const char* v = std::getenv("IHDR_SKETCH");
  if (t == nullptr || v == nullptr || (v[0] != '0' && v[0] != '1') || v[1] != 0) return;
  t->set_row_sketch(v[0] == '1');
}

// IHDR_TEMPORAL=0|1 switches Retrieve's temporal candidates
// (IhdrRegressor::set_temporal, session 19); anything else leaves them as is.
inline void ApplyTemporalEnv(sail::engine::Regressor* r) {
  auto* t = dynamic_cast<sail::engine::ihdr::IhdrRegressor*>(r);
  const char* v = std::getenv("IHDR_TEMPORAL");
  if (t == nullptr || v == nullptr || (v[0] != '0' && v[0] != '1') || v[1] != 0) return;
  t->set_temporal(v[0] == '1');
}

}  // namespace sail::bench

#endif  // SAIL_BENCH_IHDR_REGION_ENV_H_
