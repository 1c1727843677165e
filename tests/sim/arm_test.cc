// The simulated arm: petals, executed sensors, determinism, pictures.
#include <gtest/gtest.h>

#include <cmath>

#include "sim/arm.h"
#include "sim/plot.h"

namespace sail::sim {
namespace {

double Dist(Point a, Point b) { return std::hypot(a.x - b.x, a.y - b.y); }

TEST(ArmTest, StartsAtTheFlowerCentre) {
  Arm arm(ArmConfig{});
  EXPECT_LT(Dist(arm.tip(), ArmConfig{}.flower_center), 1e-3);
}

TEST(ArmTest, EachActionTracesItsOwnPetal) {
  const ArmConfig c;
  for (int a = 1; a <= 4; ++a) {
    Arm arm(c);
    double farthest = 0;
    Point far_point;
    for (int i = 0; i < c.steps_per_petal; ++i) {
      EXPECT_EQ(arm.Step(a), a);
      const double d = Dist(arm.tip(), c.flower_center);
      if (d > farthest) {
        farthest = d;
        far_point = arm.tip();
      }
      // The tip follows the ideal petal closely.
      EXPECT_LT(Dist(arm.tip(), arm.PetalPoint(a, static_cast<double>((i + 1) % c.steps_per_petal) /
                                                      c.steps_per_petal)),
                0.02)
          << "action " << a << " step " << i;
    }
    EXPECT_GT(farthest, 0.8 * c.petal_length);
    // Up, down, left, right.
    const double dx = far_point.x - c.flower_center.x, dy = far_point.y - c.flower_center.y;
    if (a == 1) {
      EXPECT_GT(dy, 0.15);
    }
    if (a == 2) {
      EXPECT_LT(dy, -0.15);
    }
    if (a == 3) {
      EXPECT_LT(dx, -0.15);
    }
    if (a == 4) {
      EXPECT_GT(dx, 0.15);
    }
    // Back at the centre after a full petal.
    EXPECT_LT(Dist(arm.tip(), c.flower_center), 0.02);
  }
}

TEST(ArmTest, SensorsReportWhatWasExecuted) {
  Arm arm(ArmConfig{});
  arm.Step(2);
  EXPECT_EQ(arm.executed(), (std::vector<float>{0, 1, 0, 0}));
  arm.Step(0);
  EXPECT_EQ(arm.executed(), (std::vector<float>{0, 0, 0, 0}));
  EXPECT_EQ(arm.Step(9), 0);  // not an action of this arm: holds still
  const Point before = arm.tip();
  arm.Step(0);
  EXPECT_EQ(Dist(arm.tip(), before), 0);
}

TEST(ArmTest, JointSpeedIsLimited) {
  ArmConfig c;
  Arm arm(c);
  for (int i = 0; i < 10; ++i) arm.Step(1);
  auto q0 = arm.joints();
  arm.Step(2);  // a jump to the other petal's start is smoothed
  for (size_t j = 0; j < 3; ++j) EXPECT_LE(std::fabs(arm.joints()[j] - q0[j]), c.max_joint_step + 1e-12);
}

TEST(ArmTest, Deterministic) {
  Arm a(ArmConfig{}), b(ArmConfig{});
  for (int i = 0; i < 500; ++i) {
    const int act = (i * 7 / 13) % 5;
    a.Step(act);
    b.Step(act);
  }
  EXPECT_EQ(a.joints(), b.joints());
}

TEST(ArmTest, ValidateRejectsBadConfigs) {
  ArmConfig c;
  c.effectors = 0;
  EXPECT_FALSE(Arm::Validate(c).ok());
  c.effectors = 4;
  c.links[1] = -1;
  EXPECT_FALSE(Arm::Validate(c).ok());
  EXPECT_TRUE(Arm::Validate(ArmConfig{}).ok());
}

TEST(PlotTest, PicturesArePng) {
  Arm arm(ArmConfig{});
  std::vector<TipSample> traj;
  std::vector<TimelineSample> tl;
  for (int i = 0; i < 200; ++i) {
    const int a = (i / 40) % 5;
    arm.Step(a);
    traj.push_back({arm.tip(), a});
    tl.push_back({i * 0.018, static_cast<float>(i % 7) / 7, a, 0.5, a, 0.01, a, 0, i % 2, i == 50 ? 1 : 0, false});
  }
  auto png = DrawArmPng(arm, traj, 600, 500);
  ASSERT_TRUE(png.ok());
  EXPECT_EQ(png->substr(1, 3), "PNG");
  auto tpng = DrawTimelinePng(tl, 4, 1000, 700);
  ASSERT_TRUE(tpng.ok());
  EXPECT_EQ(tpng->substr(1, 3), "PNG");
  EXPECT_TRUE(DrawTimelinePng({}, 4, 1000, 700).ok());
  EXPECT_FALSE(DrawTimelinePng(tl, 4, 10, 10).ok());
}

}  // namespace
}  // namespace sail::sim
