// sail::sim::Arm: the simulated body. A planar arm with 3 revolute joints; each
// external action k (1..K) is a motion primitive that traces one petal of a
// flower with the gripper tip (SAIL's upper, lower, left and right petals for
// k = 1..4; more petals in between for K > 4), advancing one step per tick
// while effector k is on. The arm reports what it actually executed: that is
// what the agent's effector sensors read next tick.
//
// Control: each tick the petal's next point is the target; three damped
// least-squares IK iterations move the joints toward it, each joint at most
// max_joint_step rad per tick (so a jump between petals is smoothed, and the
// tip's trajectory is what the joints could do, like a real arm's).
// Switching to a different primitive restarts that petal at the flower centre;
// resuming the same one continues it.
//
// Determinism: plain double arithmetic, no randomness; equal calls give equal
// states. Thread-safety: not thread-safe (owned by the daemon's tick loop).
#ifndef SAIL_SIM_ARM_H_
#define SAIL_SIM_ARM_H_

#include <array>
#include <vector>

#include "util/status.h"

namespace sail::sim {

struct Point {
  double x = 0;
  double y = 0;
};

struct ArmConfig {
  int effectors = 4;                                // K, 1..16
  std::array<double, 3> links = {0.35, 0.30, 0.20};  // link lengths (m)
  Point base = {0.0, 0.0};
  Point flower_center = {0.10, 0.50};
  double petal_length = 0.22;   // centre to petal tip (m)
  double petal_width = 0.08;    // half width of a petal (m)
  int steps_per_petal = 40;     // ticks for one full petal (0.73 s)
  double max_joint_step = 0.25; // rad per tick per joint
};

class Arm {
 public:
  // REQUIRES: a valid config (checked by Validate()).
  explicit Arm(const ArmConfig& config);
  static Status Validate(const ArmConfig& config);

  // Runs one tick of action `action` (0 = hold still, 1..K = primitive k;
  // anything else is treated as 0). Returns the executed action.
  int Step(int action);

  // One value per effector, in [0,1]: 1 for the primitive executed in the last
  // Step() (if any), 0 elsewhere. Feed as TickInput::effector_sensors.
  const std::vector<float>& executed() const noexcept { return executed_; }
  int last_action() const noexcept { return last_action_; }

  const std::array<double, 3>& joints() const noexcept { return q_; }
  // Sets the pose (for drawing a replica of a running arm).
  void set_joints(const std::array<double, 3>& q) noexcept { q_ = q; }
  Point tip() const noexcept { return Forward(q_); }
  // Base, elbow, wrist, tip.
  std::array<Point, 4> JointPositions() const noexcept;
  const ArmConfig& config() const noexcept { return config_; }
  // The ideal petal of action k at phase in [0,1) (for drawing the flower).
  Point PetalPoint(int action, double phase) const noexcept;

 private:
  Point Forward(const std::array<double, 3>& q) const noexcept;
  void MoveToward(Point target, int iterations);

  ArmConfig config_;
  std::array<double, 3> q_{};
  std::vector<int> phase_step_;  // per primitive: steps done in the current petal
  std::vector<float> executed_;
  int last_action_ = 0;
  int last_primitive_ = 0;  // the last non-zero action executed
};

}  // namespace sail::sim

#endif  // SAIL_SIM_ARM_H_
