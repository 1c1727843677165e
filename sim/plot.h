// Pictures of the agent's life, drawn with OpenCV and encoded as PNG:
//  - DrawTimelinePng: a timeline like the paper's Figs. 16-20 (audio energy;
//    R-tree, P-tree and executed actions; both confidences on a log axis;
//    attention and reward), one column per tick.
//  - DrawArmPng: the gripper tip's recent trajectory over the flower's ideal
//    petals and the arm's current pose, like the paper's Fig. 5(II).
//
// Thread-safety: pure functions (any thread). Failure: kInvalidArgument for
// bad sizes, kInternal if PNG encoding fails.
#ifndef SAIL_SIM_PLOT_H_
#define SAIL_SIM_PLOT_H_

#include <span>
#include <string>

#include "sim/arm.h"
#include "util/status.h"

namespace sail::sim {

struct TimelineSample {
  double seconds = 0;   // time of the tick (tick * 200 / 11025)
  float energy = 0;     // audio RMS of the hop
  int r_action = 0;
  double r_confidence = 0;
  int p_action = 0;
  double p_confidence = 0;
  int executed = 0;
  int imposed = 0;
  int attention = 0;    // 0 audition, 1 action
  int reward = 0;
  bool gated = false;
};

StatusOr<std::string> DrawTimelinePng(std::span<const TimelineSample> samples, int effectors,
                                      int width, int height);

struct TipSample {
  Point tip;
  int action = 0;  // executed action at that tick
};

// The arm's geometry and current pose come from `arm`.
StatusOr<std::string> DrawArmPng(const Arm& arm, std::span<const TipSample> trajectory, int width,
                                 int height);

}  // namespace sail::sim

#endif  // SAIL_SIM_PLOT_H_
