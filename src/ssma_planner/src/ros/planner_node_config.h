// planner_node's own parameters (ROS-free, so that the config test reads config/planner.yaml
// knowing every key).
#pragma once

#include <yaml-cpp/yaml.h>

#include <set>
#include <string>
#include <vector>

#include "ssma_config/yaml_reader.h"
#include "ssma_planner/planning_map.h"

namespace ssma_planner {

/// Where the mobility costs come from: the online map (the mobility-aware planner), the
/// simulator's ground-truth classes (the oracle) or nowhere (the mobility-unaware planner).
enum class CostSource { kCostmap, kGroundTruth, kNone };
std::string toString(CostSource s);

struct PlannerNodeConfig {
  std::string map_frame = "map";
  std::string odom_topic = "ground_truth/odom";  //!< pose and speed of base_link
  double control_rate = 10.0;      //!< Hz of sim time of /cmd_drive (the sim's lockstep period wins)
  CostSource costs = CostSource::kCostmap;
  std::string obstacles = "ground_truth";  //!< obstacle cells from /ground_truth/terrain
  double goal_tolerance = 1.5;     //!< m: the goal is reached
  double replan_period = 1.0;      //!< s between global replans
  double blocked_lookahead = 8.0;  //!< m of the path checked every cycle; blocked there: replan now
  double max_path_deviation = 1.0;  //!< m from the path's nearest point: a new path from here
  double costmap_timeout = 10.0;   //!< s without a costmap (costs: costmap): stale, the vehicle stops
  double goal_timeout = 300.0;     //!< s on one goal before it is aborted
  double unreachable_timeout = 10.0;  //!< s without a global plan before the goal is aborted
  bool publish_passes = true;      //!< planner/tilt_paths/* (one Path per pass)
  /// After a stop at a slope beyond the vehicle, or when no forward path leaves the pose, the
  /// vehicle backs off this far (m) at backoff_speed (m/s) before it replans.
  double backoff_distance = 2.0;
  /// The back-off turns (GlobalPlanner::backoffCurvature: straight or at the minimum turning
  /// radius, the clear arc that ends facing the cheapest way to the goal); false: straight (on
  /// the navigate stage's 20 goals turning was no better: docs/experiments.md).
  bool backoff_turns = false;
  /// Ground found too steep or too soft while driving (marked lethal) stays marked over the
  /// goals that follow, but within keep_marks_clear m of each new goal; false: every goal
  /// learns it afresh. For a vehicle sent on one errand after another over the same world.
  /// (With 5 x 6 m slope marks, the aware arm reached 13/20 goals against 10/20 with neither:
  /// docs/experiments.md.)
  bool keep_marks = true;
  double keep_marks_clear = 3.0;
  /// After a stop at a slope beyond the vehicle: the ground this long (m) ahead of the
  /// footprint's clearance, slope_mark_width wide, is marked lethal (2.5 x 4 m before: the
  /// planner went up the same mound's flank again a few metres over).
  double slope_mark_length = 5.0;
  double slope_mark_width = 6.0;
  /// A simulator ground-truth folder (its terrain.yaml and terrain_height.png) whose ground
  /// heights the planner knows in advance: the oracle's; "" none (slopes are found by the
  /// pitch while driving). Read once it exists (the simulator writes it as it starts).
  std::string heights_dir;
  double backoff_speed = 0.5;
  /// s of sim time the vehicle is held at rest after a goal is accepted (it settles after a
  /// reset) before it drives; the goal's time and timeouts count from its end.
  double goal_settle = 1.0;
  /// s of wall time that, with the simulator in lockstep, the planner holds the sim while it
  /// has no goal: the first tick after start-up or a goal's end is answered only when the next
  /// goal arrives (then the goal starts at that tick + goal_settle, whatever the machine's
  /// speed: an experiment's resets and goals happen at the same ticks every run), or when this
  /// time is up (then the sim runs on). 0: no hold.
  double idle_hold = 0.0;
  /// s of sim time before the first idle hold (the perception chain's first window is full by then).
  double idle_hold_from = 0.0;
  /// costs: costmap, with the simulator in lockstep and map_node `ordered`: a tick t is served
  /// only once a costmap stamped at or after t - costmap_sync has been pasted (map_node stamps
  /// each with the period boundary it holds every input up to), so that the plan at a tick
  /// sees the same map every run, however long the camera chain takes; after
  /// costmap_sync_timeout s of wall time it is served anyway (counted). 0: no wait. At least
  /// a costmap period plus the slower input stream's period.
  double costmap_sync = 0.0;
  double costmap_sync_timeout = 30.0;
  // The planner's lattice: cells centred on multiples of resolution from the centre (the
  // simulator's ground truth and map_node's grid anchor), covering size_x x size_y m.
  double resolution = 0.25;
  double size_x = 100.0, size_y = 100.0;
  double center_x = 0.0, center_y = 0.0;

  /// The lattice as a GridGeometry.
  GridGeometry geometry() const;
};

/// The top-level keys planner_node reads itself (the rest is loadPlannerConfig's).
const std::set<std::string>& plannerNodeKeys();

/// PlannerNodeConfig from the node's parameters; ConfigError names the first bad key.
PlannerNodeConfig loadPlannerNodeConfig(const YAML::Node& root, std::vector<ssma_config::ConfigOverride>* overrides = nullptr);

}  // namespace ssma_planner
