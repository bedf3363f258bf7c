// The vehicle model against config/vehicle.yaml's figures: ~21 deg is the steepest climb,
// mud and snow do not hold the vehicle even on the flat.
#include <gtest/gtest.h>

#include <cmath>

#include "ssma_planner/vehicle_model.h"

using namespace ssma_planner;

namespace {
constexpr double kDeg = M_PI / 180.0;
}

TEST(VehicleModel, SteepestClimbIsAbout21DegOnHighMobilityGround) {
  const PlannerConfig c;
  const double tilt = steepestTilt(c.vehicle, c.cost.ground[kHigh], 0.0) / kDeg;
  EXPECT_GT(tilt, 19.0);
  EXPECT_LT(tilt, 23.0);
  // The margin of min_accel takes a little off.
  EXPECT_LT(steepestTilt(c.vehicle, c.cost.ground[kHigh], 0.1), steepestTilt(c.vehicle, c.cost.ground[kHigh], 0.0));
}

TEST(VehicleModel, TorqueNotTractionLimitsTheClimbOnGoodGround) {
  const PlannerConfig c;
  const SlopeLimits s = slopeLimits(c.vehicle, c.cost.ground[kHigh], 25 * kDeg, 0.1);
  EXPECT_FALSE(s.torque_ok);
  EXPECT_TRUE(s.traction_ok);
  EXPECT_STREQ(s.limitedBy(), "torque");
  EXPECT_FALSE(s.feasible());
  const SlopeLimits f = slopeLimits(c.vehicle, c.cost.ground[kHigh], 15 * kDeg, 0.1);
  EXPECT_TRUE(f.feasible());
  EXPECT_GT(f.max_accel, 0.1);
  EXPECT_NEAR(f.max_speed, c.vehicle.max_speed, 0.06);
  // Steeper: less acceleration left.
  EXPECT_LT(f.max_accel, slopeLimits(c.vehicle, c.cost.ground[kHigh], 0.0, 0.1).max_accel);
}

TEST(VehicleModel, LowMobilityGroundDoesNotHoldTheVehicleOnTheFlat) {
  const PlannerConfig c;
  const SlopeLimits s = slopeLimits(c.vehicle, c.cost.ground[kLow], 0.0, 0.1);
  EXPECT_FALSE(s.traction_ok);
  EXPECT_STREQ(s.limitedBy(), "traction");
  EXPECT_LT(steepestTilt(c.vehicle, c.cost.ground[kLow], 0.1), 0.0);
  // Medium ground holds the flat but not much of a slope.
  const double medium = steepestTilt(c.vehicle, c.cost.ground[kMedium], 0.1) / kDeg;
  EXPECT_GT(medium, 3.0);
  EXPECT_LT(medium, 12.0);
}

TEST(PlannerConfig, DefaultsAreValidAndBadOnesNamed) {
  PlannerConfig c;
  EXPECT_EQ(c.validate(), "");
  c.teb.min_turning_radius = 1.0;
  EXPECT_NE(c.validate().find("teb/min_turning_radius"), std::string::npos);
  c = PlannerConfig();
  c.global.step = 0.5;
  EXPECT_NE(c.validate().find("global/step"), std::string::npos);
}
