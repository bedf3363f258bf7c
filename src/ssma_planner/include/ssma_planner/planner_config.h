// Configuration of the planner core: the vehicle, the ground of each mobility class, the
// costmap's reading, the global planner (Hybrid A*), the timed elastic band and its tilt
// passes. Every default is the TRACER X of config/vehicle.yaml, the terrain of
// config/terrain.yaml and the costs of config/map.yaml; config/planner.yaml overrides them
// (ssma_planner/config_loader.h), and a test checks that they agree.
#pragma once

#include <array>
#include <string>

namespace ssma_planner {

/// The vehicle (config/vehicle.yaml's keys and defaults). base_link is the body's centre.
struct VehicleParams {
  double length = 1.30;              //!< m, bumper to bumper
  double width = 0.77;               //!< m
  double mass = 140.0;               //!< kg
  double wheelbase = 0.90;           //!< m
  double track = 0.64;               //!< m, wheel centre to wheel centre across
  double wheel_radius = 0.17;        //!< m
  double motor_max_torque = 11.0;    //!< N m at the motor shaft
  double motor_base_speed = 230.0;   //!< rad/s: constant torque below, constant power above
  double motor_max_speed = 460.0;    //!< rad/s
  double gear_ratio = 9.0;           //!< motor turns per wheel turn
  double driveline_efficiency = 0.90;
  double brake_max_torque = 140.0;   //!< N m per wheel
  double max_steering_angle = 0.50;  //!< rad at the front axle
  double max_speed = 3.0;            //!< m/s the speed controller accepts
};

/// Ground of one mobility class, as the vehicle model needs it.
struct GroundParams {
  double friction = 0.5;            //!< tyre-ground mu
  double rolling_resistance = 0.2;  //!< rolling-resistance coefficient
};

/// Mobility classes, in the order of the map's class ids.
enum MobilityClass { kLow = 0, kMedium = 1, kHigh = 2 };
/// "low", "medium", "high".
const char* className(int mobility_class);

/// How a costmap cell (nav_msgs/OccupancyGrid data of /mobility/costmap: 0-100, -1
/// unexplored) becomes a planning cost and a mobility class.
struct CostParams {
  /// The map's cost of each class (config/map.yaml grid/cost); a cell's class is the one whose
  /// cost is nearest to the cell's (the map publishes the probability-weighted mean).
  std::array<double, 3> class_cost{{90.0, 40.0, 5.0}};
  /// Ground of each class for the vehicle model: the mean, over the class's terrain types in
  /// config/terrain.yaml, of the middle of each range.
  std::array<GroundParams, 3> ground{{{0.20, 0.4875}, {0.50, 0.22}, {0.875, 0.019}}};
  /// false: the mobility-unaware planner: every cell costs nothing more than its length and
  /// the vehicle model assumes `unaware_class` everywhere (the paper's navigation).
  bool use_mobility = true;
  int unaware_class = kHigh;
  /// Class assumed on unexplored cells (-1).
  int unknown_class = kMedium;
  /// Cost given to unexplored cells (0-100).
  double unknown_cost = 20.0;
  /// m: an unexplored cell this near an explored one takes the nearest explored cell's cost
  /// (terrain patches are wider than that). The camera sees from 2.65 m ahead: a vehicle that
  /// turns drives onto ground it never saw, and next to mapped mud that ground is mostly mud.
  /// 0: unexplored cells cost unknown_cost.
  double unknown_fill = 2.0;
  /// Extra cost per metre over a cell of a class's cost: weight x (cost / 100) ^ exponent;
  /// between two classes' costs, linear (the map's cost is the classes' costs weighted by their
  /// probabilities: the penalty is the expected one; the learned map's mud, 74-77, costs 70-80
  /// a metre, where the power law gave it 30-39, less than many a way round). A metre of low
  /// mobility ground (90) costs 1 + 106, of medium (40) 1 + 0.8, of unexplored (20) and high
  /// ~1. Low ground is all but lethal (the vehicle does not get out of it: the recovery gives
  /// up), medium nearly free: at 20 and 3 (14.6 and 1.3) the oracle crossed mud a way round
  /// avoided and reached 4-5 of 10 goals of world 32, here 10 (docs/experiments.md).
  double weight = 200.0;
  double exponent = 6.0;
};

/// Hybrid A* over (x, y, heading).
struct GlobalConfig {
  double step = 0.75;                  //!< m of one motion primitive (longer than a bin's diagonal)
  double bin_size = 0.5;               //!< m of the closed set's cells
  int headings = 72;                   //!< heading bins
  int steering_samples = 5;            //!< primitive curvatures, evenly from -1/R to +1/R
  double min_turning_radius = 2.0;     //!< m (the TRACER X's tightest is 1.65 m at base_link)
  double clearance = 0.25;             //!< m between the footprint and an obstacle cell
  double goal_tolerance = 1.0;         //!< m: a node this near the goal reaches it
  double steering_penalty = 0.05;      //!< fraction of a primitive's cost added when it turns
  double steering_change_penalty = 0.1;  //!< ... when its curvature differs from its parent's
  double heuristic_weight = 1.2;       //!< > 1: faster, at most this much above the best cost
  int max_expansions = 300000;         //!< nodes expanded before the search gives up
  /// Cells whose ground slope (from the height grid, where known) is steeper than the vehicle
  /// model allows for their class are obstacles.
  bool slope_obstacles = true;
  /// A replanned path replaces the current one when it costs less than this fraction of
  /// the current one's remainder (on the new map).
  double replace_ratio = 0.9;
};

/// The timed elastic band: poses and time intervals optimised in Ceres.
struct TebConfig {
  double horizon = 6.0;            //!< m of the global path in the band
  double spacing = 0.3;            //!< m between the band's poses at the start
  double max_speed = 1.5;          //!< m/s: the cruise speed (at most the vehicle's max_speed)
  double creep_speed = 0.5;        //!< m/s on a pose the vehicle model says does not hold it (above recovery stuck_min_command, so that a creep that does not move is noticed)
  double min_dt = 0.02;            //!< s, the shortest time interval
  double min_turning_radius = 1.8; //!< m at base_link
  double clearance = 0.25;         //!< m between the footprint and an obstacle cell
  int iterations = 8;             //!< Ceres iterations per pass
  double mobility_blur = 0.75;     //!< m, Gaussian sigma of the cost under the band (its gradient)
  /// Inside a costly patch (per metre 0.2 or more of the cost at 100: low mobility, or a class
  /// the pass's tilt rules out) the cost grows by this fraction per metre from its edge, up to
  /// mobility_depth_cap m, so that the band has a way out even where the blur is flat.
  double mobility_depth = 1.0;
  double mobility_depth_cap = 2.0;
  double feasibility_horizon = 3.0;  //!< m of the band checked against the vehicle model
  /// m of the band checked for ground the vehicle model says does not hold it even on the flat
  /// (low mobility: the wheels spin) while the ground under the vehicle does: the mobility-aware
  /// planner stops there, backs off and plans round it instead of creeping in (a vehicle in mud
  /// does not get out). 0: it creeps in at creep_speed.
  double low_stop_horizon = 3.0;
  /// m/s at most while the band's first unexplored_horizon m cross unexplored ground (the
  /// mobility-aware planner: the camera sees from 2.65 m ahead, the costmap comes 0.5 s later;
  /// a vehicle turning onto ground it has not seen slows down until it has). 0: no limit (the
  /// default: 0.75 did not help, docs/experiments.md).
  double unexplored_speed = 0.0;
  double unexplored_horizon = 3.0;
  double tolerance = 0.1;          //!< relative slack of the kinematic checks of a pass
  // Weights of the cost terms (teb_local_planner's names where it has them).
  double weight_path = 1.0;         //!< distance across the global path
  double weight_path_along = 0.3;   //!< distance along it (keeps the poses spread)
  double weight_obstacle = 100.0;   //!< m of clearance missing
  double weight_mobility = 3.0;     //!< mobility cost under a pose (0: the unaware band)
  double weight_infeasible = 3.0;   //!< extra cost on classes the vehicle model cannot hold at the pass's tilt
  double weight_kinematics = 200.0; //!< non-holonomic constraint
  double weight_turning = 50.0;     //!< turning radius below the minimum
  double weight_forward = 50.0;     //!< driving backwards
  double weight_speed = 20.0;       //!< speed above the pass's limit
  double weight_acceleration = 5.0; //!< acceleration beyond the pass's limits
  double weight_time = 1.0;         //!< total time
};

/// The passes: the band optimised at tilts 0, step, ..., (passes - 1) x step degrees.
struct TiltConfig {
  int passes = 9;
  double step_deg = 5.0;
  int threads = 0;                  //!< 0: one per core, at most `passes`
  double slope_tolerance_deg = 0.5; //!< slope ahead up to this much above a pass still picks it
  double slope_lookahead = 3.0;     //!< m of the band over which the slope ahead is measured
  double min_accel = 0.1;           //!< m/s^2 of margin the vehicle model needs to call ground held
};

/// Everything the core needs.
struct PlannerConfig {
  VehicleParams vehicle;
  CostParams cost;
  GlobalConfig global;
  TebConfig teb;
  TiltConfig tilt;
  /// ConfigError-style message naming the first inconsistent field ("" when valid).
  std::string validate() const;
};

}  // namespace ssma_planner
