#include "sim/arm.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

namespace sail::sim {
namespace {

// Petal direction angles: up, down, left, right, then the diagonals and the
// half-diagonals for K > 4 (16 at most).
constexpr std::array<double, 16> kPetalDegrees = {90,   270,  180,  0,    45,   135,  225,  315,
                                                  67.5, 112.5, 157.5, 202.5, 247.5, 292.5, 337.5, 22.5};

}  // namespace

Status Arm::Validate(const ArmConfig& c) {
  if (c.effectors < 1 || c.effectors > 16) {
    return Status::OutOfRange("arm: effectors must be in [1, 16], got " + std::to_string(c.effectors));
  }
  for (double l : c.links) {
    if (!(l > 0)) return Status::InvalidArgument("arm: link lengths must be positive");
  }
  if (c.steps_per_petal < 2) return Status::InvalidArgument("arm: steps_per_petal must be >= 2");
  if (!(c.max_joint_step > 0)) return Status::InvalidArgument("arm: max_joint_step must be positive");
  return Status::Ok();
}

Arm::Arm(const ArmConfig& config)
    : config_(config),
      phase_step_(static_cast<size_t>(config.effectors), 0),
      executed_(static_cast<size_t>(config.effectors), 0.0f) {
  // A comfortable elbow-up posture, then converge onto the flower centre.
  q_ = {1.9, -1.2, -0.6};
  for (int i = 0; i < 200; ++i) MoveToward(config_.flower_center, 1);
}

Point Arm::Forward(const std::array<double, 3>& q) const noexcept {
  double a = 0;
  Point p = config_.base;
  for (int i = 0; i < 3; ++i) {
    a += q[static_cast<size_t>(i)];
    p.x += config_.links[static_cast<size_t>(i)] * std::cos(a);
    p.y += config_.links[static_cast<size_t>(i)] * std::sin(a);
  }
  return p;
}

std::array<Point, 4> Arm::JointPositions() const noexcept {
  std::array<Point, 4> out;
  out[0] = config_.base;
  double a = 0;
  for (size_t i = 0; i < 3; ++i) {
    a += q_[i];
    out[i + 1] = {out[i].x + config_.links[i] * std::cos(a), out[i].y + config_.links[i] * std::sin(a)};
  }
  return out;
}

Point Arm::PetalPoint(int action, double phase) const noexcept {
  const double ang = kPetalDegrees[static_cast<size_t>(std::clamp(action, 1, 16) - 1)] *
                     std::numbers::pi / 180.0;
  const double w = 2 * std::numbers::pi * phase;
  // An ellipse through the centre: out along the petal axis and back.
  const double u = config_.petal_length * (1 - std::cos(w)) / 2;
  const double v = config_.petal_width * std::sin(w);
  return {config_.flower_center.x + u * std::cos(ang) - v * std::sin(ang),
          config_.flower_center.y + u * std::sin(ang) + v * std::cos(ang)};
}

void Arm::MoveToward(Point target, int iterations) {
  constexpr double kDamping = 0.05;
  std::array<double, 3> step_left = {config_.max_joint_step, config_.max_joint_step,
                                     config_.max_joint_step};
  for (int it = 0; it < iterations; ++it) {
    const Point p = Forward(q_);
    const double ex = target.x - p.x;
    const double ey = target.y - p.y;
    // Jacobian of the tip: column j sums the links from joint j outward.
    std::array<double, 3> jx{}, jy{};
    double a = 0;
    std::array<double, 3> cx{}, cy{};
    for (size_t i = 0; i < 3; ++i) {
      a += q_[i];
      cx[i] = config_.links[i] * std::cos(a);
      cy[i] = config_.links[i] * std::sin(a);
    }
    for (size_t j = 0; j < 3; ++j) {
      for (size_t i = j; i < 3; ++i) {
        jx[j] -= cy[i];
        jy[j] += cx[i];
      }
    }
    // dq = J^T (J J^T + λ² I)^-1 e   (2x2 solve)
    double a11 = kDamping * kDamping, a12 = 0, a22 = kDamping * kDamping;
    for (size_t j = 0; j < 3; ++j) {
      a11 += jx[j] * jx[j];
      a12 += jx[j] * jy[j];
      a22 += jy[j] * jy[j];
    }
    const double det = a11 * a22 - a12 * a12;
    if (!(std::fabs(det) > 1e-12)) return;
    const double fx = (a22 * ex - a12 * ey) / det;
    const double fy = (-a12 * ex + a11 * ey) / det;
    for (size_t j = 0; j < 3; ++j) {
      double dq = jx[j] * fx + jy[j] * fy;
      dq = std::clamp(dq, -step_left[j], step_left[j]);
      step_left[j] -= std::fabs(dq);
      q_[j] += dq;
    }
  }
}

int Arm::Step(int action) {
  if (action < 1 || action > config_.effectors) action = 0;
  std::fill(executed_.begin(), executed_.end(), 0.0f);
  if (action != 0) {
    if (last_primitive_ != action) {
      phase_step_[static_cast<size_t>(action - 1)] = 0;  // a new petal starts at the centre
    }
    int& s = phase_step_[static_cast<size_t>(action - 1)];
    s = (s + 1) % config_.steps_per_petal;
    MoveToward(PetalPoint(action, static_cast<double>(s) / config_.steps_per_petal), 3);
    executed_[static_cast<size_t>(action - 1)] = 1.0f;
    last_primitive_ = action;
  }
  last_action_ = action;
  return action;
}

}  // namespace sail::sim
