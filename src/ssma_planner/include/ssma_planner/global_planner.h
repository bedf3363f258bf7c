// Car-like global planner: Hybrid A* over (x, y, heading) on the planning map. Motion
// primitives are arcs no tighter than the minimum turning radius, forward only; a primitive's
// cost is its length times (1 + the mobility penalty of the cells it sweeps), a little more
// when it turns; the footprint (three circles) keeps a clearance from lethal cells. The
// heuristic is a Dijkstra from the goal over the same per-metre costs (8-connected, lethal
// cells and cells narrower than the vehicle's half-width left out). Deterministic: nothing
// depends on a clock.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "ssma_planner/planner_config.h"
#include "ssma_planner/planning_map.h"

namespace ssma_planner {

/// A pose in the map frame; yaw in rad (REP 103: counter-clockwise from x).
struct Pose2 {
  double x = 0.0, y = 0.0, yaw = 0.0;
};

/// One circle of the footprint: `offset` m ahead of base_link, radius `radius`.
struct FootprintCircle {
  double offset = 0.0, radius = 0.0;
};
/// Three circles covering the vehicle's length x width rectangle.
std::vector<FootprintCircle> footprintCircles(const VehicleParams& v);
/// The smallest margin (m) between the footprint at `p` and a lethal cell (negative: inside).
double footprintClearance(const PlanningMap& map, const std::vector<FootprintCircle>& fp, const Pose2& p);

struct GlobalPlan {
  bool ok = false;
  std::string reason;        //!< why there is no plan (when !ok)
  std::vector<Pose2> poses;  //!< every ~0.25 m, start to (within goal_tolerance of) the goal
  double cost = 0.0;         //!< the search's cost (m of high-mobility ground equivalent)
  double length = 0.0;       //!< m
  int expansions = 0;        //!< nodes expanded
};

class GlobalPlanner {
 public:
  GlobalPlanner(const GlobalConfig& config, const VehicleParams& vehicle);

  /// Why a goal is refused ("" when it is not): not finite, outside the map, inside (or too
  /// near for the footprint to reach) an obstacle or steep ground.
  std::string checkGoal(const PlanningMap& map, double goal_x, double goal_y) const;

  /// A path from `start` to within goal_tolerance of the goal, or the reason there is none.
  GlobalPlan plan(const PlanningMap& map, const Pose2& start, double goal_x, double goal_y);

  /// The cost of `path` from index `from` to its end on `map` (the search's per-metre costs);
  /// +inf when its footprint meets a lethal cell there.
  double pathCost(const PlanningMap& map, const std::vector<Pose2>& path, size_t from) const;
  /// The first index at or after `from`, within `length` m, where the footprint keeps less
  /// than the clearance; npos when none.
  size_t firstBlocked(const PlanningMap& map, const std::vector<Pose2>& path, size_t from, double length) const;

  /// How to back off `distance` m from `pose` (a stop before ground the vehicle cannot take, or
  /// no forward way from here): the curvature (1/m; its sign is the steering's) of the reverse
  /// arc, straight or at the minimum turning radius either way, whose swept footprint stays off
  /// lethal cells (a turning one also over seen ground that is not low) and that costs least: its own per-metre cost plus the heuristic to the goal
  /// from `look_ahead` m ahead of where it ends (a forward lattice then finds the way it faces).
  /// Straight when no arc is clear or none leads anywhere (the way the vehicle came is).
  double backoffCurvature(const PlanningMap& map, const Pose2& pose, double distance, double goal_x, double goal_y,
                          double look_ahead = 2.0);

  const GlobalConfig& config() const { return config_; }
  static constexpr size_t npos = std::numeric_limits<size_t>::max();

 private:
  struct Node {
    double x, y, yaw, g;
    int parent;
    int curvature;  //!< index into curvatures_ of the primitive that led here (-1: start)
  };
  void heuristic(const PlanningMap& map, double goal_x, double goal_y);
  double h(const PlanningMap& map, double x, double y) const;
  bool sweep(const PlanningMap& map, const Node& from, int k, bool escaping, Node* to, double* penalty) const;
  std::vector<Pose2> trace(const std::vector<Node>& nodes, int last) const;

  GlobalConfig config_;
  VehicleParams vehicle_;
  std::vector<FootprintCircle> footprint_;
  std::vector<double> curvatures_;
  std::vector<float> h_;              //!< heuristic per map cell (inf: cannot reach the goal)
  std::vector<float> best_g_;         //!< per closed-set bin
  std::vector<uint32_t> generation_;  //!< best_g_ valid where this equals generation
  std::vector<uint8_t> closed_;
  uint32_t gen_ = 0;
  GridGeometry bins_;
};

}  // namespace ssma_planner
