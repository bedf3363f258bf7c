// Hybrid A* on synthetic maps: straight on open ground, around a tree with its clearance, no
// tighter than its turning radius, around a mud patch when aware of mobility (across it when
// not), and goals refused with a reason.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "ssma_planner/global_planner.h"
#include "test_maps.h"

using namespace ssma_planner;
using namespace ssma_planner::test;

namespace {

int posesOnClass(const PlanningMap& m, const std::vector<Pose2>& path, double cost) {
  int n = 0;
  for (const Pose2& p : path) {
    int c, r;
    if (m.geometry().cellOf(p.x, p.y, &c, &r) && m.cost(static_cast<size_t>(r) * m.geometry().width + c) == cost) ++n;
  }
  return n;
}

}  // namespace

TEST(GlobalPlanner, StraightOnOpenGround) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  GlobalPlanner p(c.global, c.vehicle);
  const GlobalPlan plan = p.plan(m, {-15, 0, 0}, 15, 0);
  ASSERT_TRUE(plan.ok) << plan.reason;
  EXPECT_NEAR(plan.length, 30.0, 1.2);
  EXPECT_LT(std::hypot(plan.poses.back().x - 15, plan.poses.back().y), c.global.goal_tolerance + 1e-6);
  for (const Pose2& q : plan.poses) EXPECT_LT(std::abs(q.y), 0.5);
}

TEST(GlobalPlanner, AroundATreeWithItsClearance) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  addDisc(&m, 0, 0, 1.0);
  GlobalPlanner p(c.global, c.vehicle);
  const GlobalPlan plan = p.plan(m, {-12, 0, 0}, 12, 0);
  ASSERT_TRUE(plan.ok) << plan.reason;
  const auto fp = footprintCircles(c.vehicle);
  for (const Pose2& q : plan.poses) EXPECT_GE(footprintClearance(m, fp, q), c.global.clearance - 1e-6);
  EXPECT_EQ(p.firstBlocked(m, plan.poses, 0, 1e9), GlobalPlanner::npos);
  // The straight line through the tree is blocked.
  EXPECT_NE(p.firstBlocked(m, straightPath(-12, 12, 0), 0, 1e9), GlobalPlanner::npos);
}

TEST(GlobalPlanner, NoTighterThanTheTurningRadius) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  GlobalPlanner p(c.global, c.vehicle);
  // The goal is behind the vehicle: it has to turn round.
  const GlobalPlan plan = p.plan(m, {0, 0, 0}, -8, 0);
  ASSERT_TRUE(plan.ok) << plan.reason;
  double turned = 0.0;
  for (size_t i = 1; i < plan.poses.size(); ++i) {
    const double d = std::hypot(plan.poses[i].x - plan.poses[i - 1].x, plan.poses[i].y - plan.poses[i - 1].y);
    const double dth = std::abs(std::remainder(plan.poses[i].yaw - plan.poses[i - 1].yaw, 2 * M_PI));
    turned += dth;
    if (dth > 1e-9) EXPECT_GE(d / dth, c.global.min_turning_radius * 0.999);
  }
  EXPECT_GT(turned, 2.5);  // about pi
}

TEST(GlobalPlanner, AwareGoesAroundMudUnawareCrossesIt) {
  PlannerConfig aware;
  PlanningMap am = flatMap(aware);
  addPatch(&am, -3, -4, 3, 4, 90);
  GlobalPlanner ap(aware.global, aware.vehicle);
  const GlobalPlan a = ap.plan(am, {-15, 0, 0}, 15, 0);
  ASSERT_TRUE(a.ok) << a.reason;
  EXPECT_EQ(posesOnClass(am, a.poses, 90), 0);

  PlannerConfig unaware;
  unaware.cost.use_mobility = false;
  PlanningMap um = flatMap(unaware);
  addPatch(&um, -3, -4, 3, 4, 90);
  GlobalPlanner up(unaware.global, unaware.vehicle);
  const GlobalPlan u = up.plan(um, {-15, 0, 0}, 15, 0);
  ASSERT_TRUE(u.ok) << u.reason;
  EXPECT_GT(posesOnClass(um, u.poses, 90), 15);  // 6 m of it
  EXPECT_LT(a.length, 1.4 * u.length);
}

TEST(GlobalPlanner, SteepGroundIsAnObstacle) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  // A mound of 30 deg flanks in the way.
  const GridGeometry& g = m.geometry();
  std::vector<float> h(g.size(), 0.0f);
  forCells(g, [](double x, double y) { return std::hypot(x, y) < 4.0; },
           [&](size_t i) {
             const double x = g.centreX(static_cast<int>(i % g.width)), y = g.centreY(static_cast<int>(i / g.width));
             h[i] = static_cast<float>(std::tan(30 * M_PI / 180) * (4.0 - std::hypot(x, y)));
           });
  m.pasteHeights(g, h);
  m.rebuild();
  EXPECT_GT(m.steepCells(), 100);
  GlobalPlanner p(c.global, c.vehicle);
  const GlobalPlan plan = p.plan(m, {-12, 0, 0}, 12, 0);
  ASSERT_TRUE(plan.ok) << plan.reason;
  for (const Pose2& q : plan.poses) EXPECT_GT(std::hypot(q.x, q.y), 4.0);
}

TEST(GlobalPlanner, RefusesBadGoalsWithAReason) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  addDisc(&m, 5, 5, 1.0);
  GlobalPlanner p(c.global, c.vehicle);
  EXPECT_NE(p.plan(m, {0, 0, 0}, NAN, 0).reason.find("not a finite"), std::string::npos);
  EXPECT_NE(p.plan(m, {0, 0, 0}, 50, 0).reason.find("outside the map"), std::string::npos);
  EXPECT_NE(p.plan(m, {0, 0, 0}, 5, 5).reason.find("inside an obstacle"), std::string::npos);
  EXPECT_FALSE(p.plan(m, {0, 0, 0}, 5, 5).ok);
}

TEST(GlobalPlanner, WalledOffGoalFailsFast) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  const GridGeometry& g = m.geometry();
  forCells(g, [](double x, double y) { const double r = std::hypot(x - 10, y); return r > 2.5 && r < 3.0; },
           [&](size_t i) { m.markObstacle(g.centreX(static_cast<int>(i % g.width)), g.centreY(static_cast<int>(i / g.width))); });
  m.rebuild();
  GlobalPlanner p(c.global, c.vehicle);
  const GlobalPlan plan = p.plan(m, {-10, 0, 0}, 10, 0);
  EXPECT_FALSE(plan.ok);
  EXPECT_NE(plan.reason.find("cannot be reached"), std::string::npos) << plan.reason;
  EXPECT_EQ(plan.expansions, 0);
}

TEST(GlobalPlanner, SameInputSamePath) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  addDisc(&m, 0, 0.5, 1.0);
  addPatch(&m, 4, -3, 8, 1, 90);
  GlobalPlanner p(c.global, c.vehicle);
  const GlobalPlan a = p.plan(m, {-12, 0, 0.3}, 12, 2);
  const GlobalPlan b = p.plan(m, {-12, 0, 0.3}, 12, 2);
  ASSERT_TRUE(a.ok);
  ASSERT_EQ(a.poses.size(), b.poses.size());
  for (size_t i = 0; i < a.poses.size(); ++i) {
    EXPECT_EQ(a.poses[i].x, b.poses[i].x);
    EXPECT_EQ(a.poses[i].y, b.poses[i].y);
  }
}

TEST(PlanningMap, PenaltyIsTheClassesPenaltiesMeanBetweenTheirCosts) {
  // The map's cost is the classes' costs weighted by their probabilities: between two classes
  // the penalty is the same mean of theirs (linear in the cost); at a class's cost, the power law.
  PlannerConfig c;
  PlanningMap m = flatMap(c, 4.0);
  const auto power = [&c](double v) { return c.cost.weight * std::pow(v / 100.0, c.cost.exponent); };
  EXPECT_NEAR(m.penaltyOfCost(90), power(90), 1e-3);
  EXPECT_NEAR(m.penaltyOfCost(40), power(40), 1e-4);
  EXPECT_NEAR(m.penaltyOfCost(65), 0.5 * (power(40) + power(90)), 1e-3);  // halfway: half mud
  EXPECT_NEAR(m.penaltyOfCost(76), power(40) + 0.72 * (power(90) - power(40)), 1e-3);
  EXPECT_GT(m.penaltyOfCost(76), 1.9 * power(76));  // the learned map's mud: twice the power law
  EXPECT_NEAR(m.penaltyOfCost(100), power(100), 1e-3);  // beyond the low class's cost: the power law
  EXPECT_NEAR(m.penaltyOfCost(-1), power(5) + (20.0 - 5.0) / 35.0 * (power(40) - power(5)), 1e-4);  // unexplored: 20
}

TEST(PlanningMap, UnexploredCellsNextToExploredOnesTakeTheNearestCost) {
  // Mud explored from x 0 to 2, high ground from x -2 to 0, the rest unexplored: 1 m past the
  // mud the cell is mud, 1 m past the high ground high, 5 m away unexplored (unknown_cost).
  PlannerConfig c;
  c.vehicle.wheelbase = c.vehicle.track = 0.0;  // no wheel reach: each cell alone
  PlanningMap m = flatMap(c, 20.0, -1);
  addPatch(&m, 0.0, -1.0, 2.0, 1.0, 90);
  addPatch(&m, -2.0, -1.0, -0.01, 1.0, 5);
  EXPECT_NEAR(m.penaltyAt(3.0, 0.0), m.penaltyOfCost(90), 1e-3);
  EXPECT_EQ(m.classAt(3.0, 0.0), kLow);
  EXPECT_NEAR(m.penaltyAt(-3.0, 0.0), m.penaltyOfCost(5), 1e-4);
  EXPECT_NEAR(m.penaltyAt(7.0, 0.0), m.penaltyOfCost(-1), 1e-4);
  EXPECT_EQ(m.classAt(7.0, 0.0), c.cost.unknown_class);
  EXPECT_EQ(m.cost(m.geometry().width * 40 + 52), -1);  // the map's own cost stays unexplored
  c.cost.unknown_fill = 0.0;
  PlanningMap off = flatMap(c, 20.0, -1);
  addPatch(&off, 0.0, -1.0, 2.0, 1.0, 90);
  EXPECT_NEAR(off.penaltyAt(3.0, 0.0), off.penaltyOfCost(-1), 1e-4);
}

TEST(PlanningMap, EveryCostIsPricedAsPenaltyOfCost) {
  // rebuild reads the class and penalty of a cell's cost from a table made once: each of the
  // 102 costs a cell can hold (-1 unexplored, 0..100; beyond 100 as 100) must read as computed.
  PlannerConfig c;
  c.vehicle.wheelbase = c.vehicle.track = 0.0;  // no wheel reach: each cell alone
  c.cost.unknown_fill = 0.0;
  PlanningMap m = flatMap(c, 40.0, -1);
  GridGeometry w;
  w.resolution = 0.25;
  w.origin_x = -10.0;
  w.origin_y = 0.0;
  w.width = 103;
  w.height = 1;
  std::vector<int8_t> costs(103);
  for (int i = 0; i < 103; ++i) costs[i] = static_cast<int8_t>(i - 1);  // -1 .. 101
  m.pasteCosts(w, costs);
  m.rebuild();
  for (int i = 0; i < 103; ++i) {
    const double x = w.origin_x + (i + 0.5) * w.resolution, y = 0.125;
    const int cost = std::min(i - 1, 100);
    EXPECT_EQ(m.penaltyAt(x, y), m.penaltyOfCost(cost)) << "cost " << i - 1;
    EXPECT_EQ(m.classAt(x, y), m.classOfCost(cost)) << "cost " << i - 1;
  }
}

TEST(PlanningMap, MarksClearedNearAPointOnly) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  for (double x = -6.0; x <= 6.0; x += 0.25) m.markSteep(x, 0.0);
  m.clearMarksNear(4.0, 0.0, 1.0);
  m.rebuild();
  EXPECT_EQ(m.clearanceAt(-4.0, 0.0), 0.0);  // still marked
  EXPECT_EQ(m.clearanceAt(2.5, 0.0), 0.0);
  EXPECT_GT(m.clearanceAt(4.0, 0.0), 0.5);  // cleared within 1 m
  EXPECT_GT(m.clearanceAt(4.8, 0.0), 0.0);
  m.clearMarks();
  m.rebuild();
  EXPECT_GT(m.clearanceAt(-4.0, 0.0), 1.0);
}

TEST(PlanningMap, PastesWindowsOnItsLattice) {
  PlannerConfig c;
  c.cost.unknown_fill = 0.0;  // the patch alone (not the unexplored cells next to it)
  PlanningMap m = flatMap(c, 20.0, -1);
  GridGeometry w;
  w.resolution = 0.25;
  w.origin_x = 2.0;
  w.origin_y = -1.0;
  w.width = 4;
  w.height = 2;
  m.pasteCosts(w, std::vector<int8_t>(8, 90));
  m.rebuild();
  EXPECT_EQ(m.classAt(2.1, -0.9), kLow);
  // The vehicle centred within its wheels' reach (0.55 m) of the patch has a wheel in it.
  EXPECT_EQ(m.classAt(1.6, -0.9), kLow);
  EXPECT_EQ(m.classAt(1.2, -0.9), c.cost.unknown_class);
  EXPECT_GT(m.penaltyAt(2.1, -0.9), 10.0);
  w.origin_x = 2.1;  // off the lattice
  EXPECT_THROW(m.pasteCosts(w, std::vector<int8_t>(8, 90)), std::invalid_argument);
  w.origin_x = 2.0;
  EXPECT_THROW(m.pasteCosts(w, std::vector<int8_t>(7, 90)), std::invalid_argument);
}

TEST(GlobalPlanner, BackOffTurnsToFaceTheWayOnAndStaysClear) {
  PlannerConfig c;
  PlanningMap m = flatMap(c);
  addDisc(&m, 3.0, 0.0, 1.5);  // a tree just ahead of a vehicle facing +x
  GlobalPlanner p(c.global, c.vehicle);
  // Reversing with the wheels to the right turns the nose left (and left, right).
  EXPECT_LT(p.backoffCurvature(m, {0, 0, 0}, 2.0, 0.0, 12.0), 0.0);  // the goal on the left
  EXPECT_GT(p.backoffCurvature(m, {0, 0, 0}, 2.0, 0.0, -12.0), 0.0);  // on the right
  EXPECT_EQ(p.backoffCurvature(m, {0, 0, 0}, 2.0, 12.0, 0.0), 0.0);  // straight on: no turn is better
  // An arc whose rear would swing into a tree is not taken.
  PlanningMap walled = flatMap(c);
  addDisc(&walled, 3.0, 0.0, 1.5);
  addDisc(&walled, -2.0, -2.2, 0.8);  // behind the vehicle on its right: the arc that turns the nose left
  const double k = p.backoffCurvature(walled, {0, 0, 0}, 2.0, 0.0, 12.0);
  EXPECT_GE(k, 0.0);
  // Its swept footprint stays off lethal cells.
  const auto fp = footprintCircles(c.vehicle);
  for (double s = 0.25; s <= 2.0; s += 0.25) {
    const double yaw = k * -s;
    const Pose2 q = std::abs(k) < 1e-9 ? Pose2{-s, 0, 0} : Pose2{std::sin(yaw) / k, -(std::cos(yaw) - 1) / k, yaw};
    EXPECT_GE(footprintClearance(walled, fp, q), 0.0) << s;
  }
  EXPECT_EQ(p.backoffCurvature(m, {0, 0, NAN}, 2.0, 0.0, 12.0), 0.0);  // a bad pose: straight
}

TEST(GlobalPlanner, BackOffTurnsOnlyOverGroundSeenAndNotLow) {
  PlannerConfig c;
  GlobalPlanner p(c.global, c.vehicle);
  PlanningMap m = flatMap(c);
  addDisc(&m, 3.0, 0.0, 1.5);
  addPatch(&m, -4.0, -4.0, 0.5, -1.2, 90);  // mud behind on the right: where turning the nose left swings the rear
  EXPECT_GE(p.backoffCurvature(m, {0, 0, 0}, 2.0, 0.0, 12.0), 0.0);
  PlanningMap unseen = flatMap(c);
  addDisc(&unseen, 3.0, 0.0, 1.5);
  addPatch(&unseen, -4.0, -4.0, 0.5, -1.2, -1);  // unexplored there
  EXPECT_GE(p.backoffCurvature(unseen, {0, 0, 0}, 2.0, 0.0, 12.0), 0.0);
}
