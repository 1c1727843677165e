// Parameters of the IHDR and brute-force regressors, with their defaults.
// Every default is chosen by an experiment named in docs/ihdr.md ("Parameters").
#ifndef SAIL_ENGINE_IHDR_PARAMS_H_
#define SAIL_ENGINE_IHDR_PARAMS_H_

#include <cstdint>

#include "engine/amnesic.h"

namespace sail::engine::ihdr {

struct IhdrParams {
  // Leaf rule (both kinds): a sample whose nearest prototype is farther than
  // delta_x (Euclidean, in input units) creates a new prototype; otherwise it
  // amnesic-updates x̄ and ȳ of the nearest. 0 = every distinct input is a
  // prototype (pure one-instance memory).
  float delta_x = 1.0f;
  // Internal nodes: a sample whose output is farther than delta_y from every
  // y-cluster adds a new x/y-cluster pair (while the node has fewer than q).
  float delta_y = 0.5f;
  // Maximum x/y-cluster pairs (children) per internal node; the MDF subspace
  // has at most q − 1 dimensions. 2 ≤ q ≤ kMaxQ.
  uint32_t q = 6;
  // b_l: most microclusters a leaf holds; a full leaf that must create one
  // spawns. 256 since session 21 (docs/ihdr.md "Session 21"; 64 before):
  // with the row sketch a large leaf is cheap to scan, and the shallower tree
  // has fewer boundaries between a query and its nearest prototype. The
  // agent sets its own (64).
  uint32_t leaf_capacity = 256;
  // b_s: a leaf spawns when its samples per parameter NSPP = 2(n − n_mc)/n_mc²
  // exceeds this (and it holds at least q microclusters).
  double spawn_nspp = 2.0;
  // k of the k-best (beam) descent at retrieval and learning.
  uint32_t beam = 3;
  // ρ²: the isotropic (Euclidean) variance term of the SDNLL metric W.
  double rho2 = 1.0;
  // n_s: the cap of the Euclidean and Mahalanobis weights b_e, b_m.
  double n_s = 100.0;
  // Amnesic averaging of prototypes (leaf microclusters): S3's schedule.
  AmnesicParams leaf_amnesic{20, 200, 2, 2000};
  // Amnesic averaging of the x/y-clusters of internal nodes. These are the
  // discriminant statistics of a whole region; forgetting them costs accuracy
  // (docs/ihdr.md, experiment E2), so c = 0 and a slow m: nearly a plain mean.
  AmnesicParams node_amnesic{20, 200, 0, 1e6};
  // An internal node re-fits its routing (at n = 2^k) and adds new cluster
  // pairs only while its sample count n ≤ refit_cap; beyond it the routing is
  // frozen (its statistics still average). Every re-fit re-homes the node's
  // subtree, so this bounds the largest re-homing, the p99 of Learn. 0 = no
  // cap. Chosen by experiment (docs/ihdr.md, E4).
  uint64_t refit_cap = 16384;
  // How S_w (the within-class scatter of the SDNLL's Mahalanobis term) is
  // weighted between routing refits. 0 (v3 default): by the cluster counts at
  // the refit, so a node's routing is a pure function of its snapshot and
  // fixed until the next refit. 1 (the v1/v2 behaviour, and what files of
  // those versions read as): by the live counts, the factors refitted after
  // every count change; the beam then carries drift bounds that widen it
  // (docs/ihdr.md, "What changed in version 3"). Chosen by experiment there.
  uint32_t sw_live = 0;
};

inline constexpr uint32_t kMaxQ = 16;

}  // namespace sail::engine::ihdr

#endif  // SAIL_ENGINE_IHDR_PARAMS_H_
