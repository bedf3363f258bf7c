// The timed elastic band and its tilt passes on synthetic maps: clearance around a single
// obstacle, the turning radius round a corner, the mobility term moving the band off a mud
// patch the unaware band crosses, and the passes too steep for the motor infeasible.
#include <gtest/gtest.h>

#include <cmath>

#include "ssma_planner/tilt_planner.h"
#include "test_maps.h"

using namespace ssma_planner;
using namespace ssma_planner::test;

namespace {

PlannerConfig onePass(PlannerConfig c = PlannerConfig()) {
  c.tilt.passes = 1;
  return c;
}

int posesOnCost(const PlanningMap& m, const Band& b, int cost) {
  int n = 0;
  for (const Pose2& p : b.poses) {
    int c, r;
    if (m.geometry().cellOf(p.x, p.y, &c, &r) && m.cost(static_cast<size_t>(r) * m.geometry().width + c) == cost) ++n;
  }
  return n;
}

/// The 10 Hz loop on a kinematic bicycle: each cycle plans, then drives the command for 0.1 s
/// (speed and steering taken at once). Returns the poses driven through.
std::vector<Pose2> drive(TiltPlanner* tp, const PlanningMap& m, const std::vector<Pose2>& path, Pose2 pose, int cycles,
                         TiltPlan* last = nullptr) {
  std::vector<Pose2> driven{pose};
  double speed = 0.0;
  const double wheelbase = tp->config().vehicle.wheelbase;
  for (int k = 0; k < cycles; ++k) {
    const TiltPlan plan = tp->plan(m, path, pose, speed, NAN, false);
    if (last) *last = plan;
    speed = plan.speed;
    for (int i = 0; i < 10; ++i) {
      pose.x += speed * 0.01 * std::cos(pose.yaw);
      pose.y += speed * 0.01 * std::sin(pose.yaw);
      pose.yaw += speed * 0.01 * std::tan(plan.steering) / wheelbase;
    }
    driven.push_back(pose);
  }
  return driven;
}

int posesOnCost(const PlanningMap& m, const std::vector<Pose2>& poses, int cost) {
  Band b;
  b.poses = poses;
  return posesOnCost(m, b, cost);
}

}  // namespace

TEST(Teb, KeepsTheClearanceAroundASingleObstacle) {
  const PlannerConfig c = onePass();
  PlanningMap m = flatMap(c);
  addDisc(&m, 3.0, 0.4, 0.5);  // a tree just beside the straight path
  const auto path = straightPath(0, 12, 0);
  TiltPlanner tp(c);
  TiltPlan plan = tp.plan(m, path, {0, 0, 0}, 1.0, NAN, false);
  for (int k = 0; k < 4; ++k) plan = tp.plan(m, path, {0, 0, 0}, 1.0, NAN, false);  // warm cycles
  const BandResult& b = plan.passes[0].band;
  // The initial band runs into the tree; the optimised one clears it by the clearance
  // (less a cell's quantisation of the check).
  const auto fp = footprintCircles(c.vehicle);
  double worst = 1e9;
  for (const Pose2& p : b.band.poses) worst = std::min(worst, footprintClearance(m, fp, p));
  EXPECT_GT(worst, c.teb.clearance - 0.15) << b.reason;
  EXPECT_FALSE(b.collides);
  EXPECT_FALSE(plan.stop) << plan.reason;
  // It went round on the free side (below the tree).
  double min_y = 0;
  for (const Pose2& p : b.band.poses) min_y = std::min(min_y, p.y);
  EXPECT_LT(min_y, -0.3);
}

TEST(Teb, HonoursTheTurningRadiusRoundACorner) {
  const PlannerConfig c = onePass();
  PlanningMap m = flatMap(c);
  std::vector<Pose2> path = straightPath(0, 3, 0);
  for (double y = 0.25; y <= 6.0; y += 0.25) path.push_back({3.0, y, M_PI / 2});  // a right angle
  TiltPlanner tp(c);
  TiltPlan plan = tp.plan(m, path, {0, 0, 0}, 1.0, NAN, false);
  for (int k = 0; k < 4; ++k) plan = tp.plan(m, path, {0, 0, 0}, 1.0, NAN, false);  // warm cycles
  const BandResult& b = plan.passes[0].band;
  EXPECT_GE(b.min_turning_radius, c.teb.min_turning_radius * (1 - c.teb.tolerance)) << b.reason;
  // It did turn: its last pose points along +y.
  EXPECT_NEAR(std::remainder(b.band.poses.back().yaw, 2 * M_PI), M_PI / 2, 0.1);
  // and it follows the second leg once round.
  for (const Pose2& p : b.band.poses)
    if (p.y > 1.5) EXPECT_NEAR(p.x, 3.0, 0.5);
}

TEST(Teb, MobilityTermMovesTheBandOffMudTheUnawareBandCrosses) {
  // Mud from x 3 to 5, y -0.6 to 3: the straight path crosses it 0.6 m from its lower edge.
  // Driven in the 10 Hz loop along the straight path, from 4 m before the patch.
  const auto path = straightPath(-4, 16, 0);
  PlannerConfig aware = onePass();
  aware.teb.low_stop_horizon = 0.0;  // the band's term alone (not the stop before low ground)
  PlanningMap am = flatMap(aware);
  addPatch(&am, 3.0, -0.6, 5.0, 3.0, 90);
  TiltPlanner atp(aware);
  const auto a = drive(&atp, am, path, {-4, 0, 0}, 100);

  PlannerConfig unaware = onePass();
  unaware.cost.use_mobility = false;
  PlanningMap um = flatMap(unaware);
  addPatch(&um, 3.0, -0.6, 5.0, 3.0, 90);
  TiltPlanner utp(unaware);
  const auto u = drive(&utp, um, path, {-4, 0, 0}, 100);

  const int on_mud_unaware = posesOnCost(um, u, 90);
  const int on_mud_aware = posesOnCost(am, a, 90);
  EXPECT_GE(on_mud_unaware, 10);  // 2 m of mud at 1.5 m/s and 10 Hz
  EXPECT_LE(on_mud_aware, on_mud_unaware / 4) << "aware " << on_mud_aware << " unaware " << on_mud_unaware;
  double min_y = 0;
  for (const Pose2& p : a) min_y = std::min(min_y, p.y);
  EXPECT_LT(min_y, -0.6);  // it went below the patch
  EXPECT_GT(a.back().x, 10.0);  // and on
}

TEST(TiltPasses, LowGroundAcrossThePathStopsTheAwareVehicleBeforeIt) {
  // Mud across the whole way from x 3 to 5: the aware vehicle stops before it (its footprint's
  // front short of x 3), the unaware one drives on through it.
  const auto path = straightPath(-4, 16, 0);
  PlannerConfig aware = onePass();
  PlanningMap am = flatMap(aware);
  addPatch(&am, 3.0, -20.0, 5.0, 20.0, 90);
  TiltPlanner atp(aware);
  TiltPlan last;
  const auto a = drive(&atp, am, path, {-4, 0, 0}, 60, &last);
  EXPECT_TRUE(last.stop);
  EXPECT_TRUE(last.low_ahead);
  EXPECT_NE(last.reason.find("low ground ahead"), std::string::npos) << last.reason;
  double max_x = -1e9;
  for (const Pose2& p : a) max_x = std::max(max_x, p.x);
  EXPECT_LT(max_x + 0.5 * aware.vehicle.length, 3.0) << "the front reached x " << max_x + 0.5 * aware.vehicle.length;
  EXPECT_GT(max_x, -2.0);  // it drove up to the mud first

  PlannerConfig unaware = onePass();
  unaware.cost.use_mobility = false;
  PlanningMap um = flatMap(unaware);
  addPatch(&um, 3.0, -20.0, 5.0, 20.0, 90);
  TiltPlanner utp(unaware);
  const auto u = drive(&utp, um, path, {-4, 0, 0}, 90);
  EXPECT_GT(u.back().x, 5.0);
}

TEST(TiltPasses, SlowerOntoUnexploredGround) {
  // Explored (high) ground up to x 6, unexplored past it: once the band's first 3 m reach the
  // unexplored ground the vehicle goes at unexplored_speed; with the ground explored up to x 30
  // it is at cruise speed at the same place.
  const auto path = straightPath(-4, 16, 0);
  PlannerConfig c = onePass();
  c.cost.unknown_fill = 0.0;
  c.teb.unexplored_speed = 0.75;  // off by default
  const auto run = [&](double explored_to, TiltPlan* last) {
    PlanningMap m = flatMap(c, 40.0, -1);
    addPatch(&m, -20.0, -20.0, explored_to, 20.0, 5);
    TiltPlanner tp(c);
    return drive(&tp, m, path, {-4, 0, 0}, 80, last).back();
  };
  TiltPlan near_edge, far_edge;
  const Pose2 a = run(6.0, &near_edge);
  const Pose2 b = run(30.0, &far_edge);
  EXPECT_GT(a.x, 3.0);  // the band's first 3 m past x 6
  EXPECT_LT(a.x, 6.0);
  EXPECT_TRUE(near_edge.slowed_unexplored);
  EXPECT_LE(near_edge.speed, c.teb.unexplored_speed + 1e-9);
  EXPECT_FALSE(far_edge.slowed_unexplored);
  EXPECT_GT(far_edge.speed, 1.2);
  EXPECT_GT(b.x, a.x + 1.0);
}

TEST(TiltPasses, StepsTooSteepForTheMotorAreInfeasible) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  const auto path = straightPath(0, 10, 0);
  const TiltPlan plan = TiltPlanner(c).plan(m, path, {0, 0, 0}, 1.0, NAN, false);
  ASSERT_EQ(plan.passes.size(), 9u);
  for (const PassResult& p : plan.passes) {
    if (p.tilt_deg <= 20.0) {
      EXPECT_TRUE(p.band.feasible) << p.tilt_deg << " deg: " << p.band.reason;
    } else {
      EXPECT_FALSE(p.band.feasible) << p.tilt_deg;
      EXPECT_TRUE(p.band.torque_limited) << p.tilt_deg;
    }
  }
  EXPECT_DOUBLE_EQ(plan.max_feasible_tilt_deg, 20.0);
  EXPECT_EQ(plan.chosen, 0);
  EXPECT_FALSE(plan.stop);
  EXPECT_GT(plan.speed, 0.3);
  // Steeper passes accelerate less: a start from 0 m/s is slower there.
  const TiltPlan from_rest = TiltPlanner(c).plan(m, path, {0, 0, 0}, 0.0, NAN, false);
  EXPECT_LT(from_rest.passes[4].band.speed, from_rest.passes[0].band.speed);
}

TEST(TiltPasses, ARampBeyondTheMotorStopsTheVehicle) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  const GridGeometry& g = m.geometry();
  std::vector<float> h(g.size(), 0.0f);
  const double grade = std::tan(27 * M_PI / 180);
  forCells(g, [](double x, double) { return x > 1.0; },
           [&](size_t i) { h[i] = static_cast<float>(grade * (g.centreX(static_cast<int>(i % g.width)) - 1.0)); });
  m.pasteHeights(g, h);
  m.rebuild();
  const auto path = straightPath(0, 10, 0);
  const TiltPlan plan = TiltPlanner(c).plan(m, path, {0, 0, 0}, 1.0, NAN, false);
  EXPECT_NEAR(plan.slope_ahead_deg, 27.0, 1.5);
  EXPECT_DOUBLE_EQ(plan.passes[plan.chosen].tilt_deg, 30.0);
  EXPECT_TRUE(plan.stop);
  EXPECT_NE(plan.reason.find("motor stalls"), std::string::npos) << plan.reason;
  EXPECT_NE(plan.reason.find("high ground"), std::string::npos) << plan.reason;
  EXPECT_EQ(plan.speed, 0.0);
  // A gentle pitch from the IMU picks the 5 deg pass and drives.
  PlanningMap flat = flatMap(c);
  const TiltPlan gentle = TiltPlanner(c).plan(flat, path, {0, 0, 0}, 1.0, 4.0 * M_PI / 180, false);
  EXPECT_EQ(gentle.chosen, 1);
  EXPECT_FALSE(gentle.stop);
  // 7 deg on medium ground (which holds ~9 deg): the 10 deg pass is infeasible, the slope is
  // not: the 5 deg pass drives.
  PlanningMap gravel = flatMap(c, 40.0, 40);
  const TiltPlan seven = TiltPlanner(c).plan(gravel, path, {0, 0, 0}, 1.0, 7.0 * M_PI / 180, false);
  EXPECT_FALSE(seven.passes[2].band.feasible);
  EXPECT_EQ(seven.chosen, 1);
  EXPECT_FALSE(seven.stop) << seven.reason;
  EXPECT_GT(seven.speed, 0.2);
  // 12 deg on it: beyond the motor there, a stop.
  const TiltPlan twelve = TiltPlanner(c).plan(gravel, path, {0, 0, 0}, 1.0, 12.0 * M_PI / 180, false);
  EXPECT_TRUE(twelve.stop);
  EXPECT_NE(twelve.reason.find("medium ground"), std::string::npos) << twelve.reason;
}

TEST(TiltPasses, SameResultOnOneThreadOrMany) {
  PlannerConfig one;
  one.tilt.threads = 1;
  PlannerConfig many;
  many.tilt.threads = 4;
  PlanningMap m = flatMap(one);
  addDisc(&m, 3.0, 0.4, 0.5);
  addPatch(&m, 5.0, -2.0, 7.0, 0.5, 40);
  const auto path = straightPath(0, 10, 0);
  const TiltPlan a = TiltPlanner(one).plan(m, path, {0, 0, 0.05}, 1.0, NAN, false);
  const TiltPlan b = TiltPlanner(many).plan(m, path, {0, 0, 0.05}, 1.0, NAN, false);
  for (size_t k = 0; k < a.passes.size(); ++k) {
    ASSERT_EQ(a.passes[k].band.band.poses.size(), b.passes[k].band.band.poses.size());
    for (size_t i = 0; i < a.passes[k].band.band.poses.size(); ++i) {
      EXPECT_EQ(a.passes[k].band.band.poses[i].x, b.passes[k].band.band.poses[i].x);
      EXPECT_EQ(a.passes[k].band.band.poses[i].y, b.passes[k].band.band.poses[i].y);
    }
  }
  EXPECT_EQ(a.speed, b.speed);
  EXPECT_EQ(a.steering, b.steering);
}
