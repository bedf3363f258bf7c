// Synthetic planning maps for the planner's tests.
#pragma once

#include <cmath>

#include "ssma_planner/global_planner.h"
#include "ssma_planner/planning_map.h"

namespace ssma_planner {
namespace test {

/// A size x size m map centred on the origin, at 0.25 m, every cell of cost `cost`.
inline PlanningMap flatMap(const PlannerConfig& c, double size = 40.0, int cost = 5) {
  GridGeometry g;
  g.resolution = 0.25;
  g.width = g.height = static_cast<int>(size / g.resolution);
  g.origin_x = g.origin_y = -size / 2;
  PlanningMap m(g, c.cost, c.vehicle, c.tilt, c.global.slope_obstacles);
  m.pasteCosts(g, std::vector<int8_t>(g.size(), static_cast<int8_t>(cost)));
  m.rebuild();
  return m;
}

/// Sets every cell whose centre satisfies `inside(x, y)` with `set(index)`.
template <typename Inside, typename Set>
void forCells(const GridGeometry& g, Inside inside, Set set) {
  for (int r = 0; r < g.height; ++r)
    for (int c = 0; c < g.width; ++c)
      if (inside(g.centreX(c), g.centreY(r))) set(static_cast<size_t>(r) * g.width + c);
}

/// Obstacle cells in a disc.
inline void addDisc(PlanningMap* m, double cx, double cy, double radius) {
  const GridGeometry& g = m->geometry();
  forCells(g, [&](double x, double y) { return std::hypot(x - cx, y - cy) <= radius; },
           [&](size_t i) { m->markObstacle(g.centreX(static_cast<int>(i % g.width)), g.centreY(static_cast<int>(i / g.width))); });
  m->rebuild();
}

/// A rectangle of cost `cost` (e.g. 90: low mobility).
inline void addPatch(PlanningMap* m, double x0, double y0, double x1, double y1, int cost) {
  const GridGeometry& g = m->geometry();
  std::vector<int8_t> costs(g.size());
  for (size_t i = 0; i < g.size(); ++i) costs[i] = m->cost(i);
  forCells(g, [&](double x, double y) { return x >= x0 && x <= x1 && y >= y0 && y <= y1; },
           [&](size_t i) { costs[i] = static_cast<int8_t>(cost); });
  m->pasteCosts(g, costs);
  m->rebuild();
}

/// A straight path along x from (x0, y) to (x1, y), a pose every 0.25 m.
inline std::vector<Pose2> straightPath(double x0, double x1, double y) {
  std::vector<Pose2> p;
  for (double x = x0; x <= x1 + 1e-9; x += 0.25) p.push_back({x, y, 0.0});
  return p;
}

}  // namespace test
}  // namespace ssma_planner
