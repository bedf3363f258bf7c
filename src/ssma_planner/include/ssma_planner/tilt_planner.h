// The paper's 9 tilt passes: the timed elastic band optimised in parallel threads with the
// vehicle's frame tilted 0, 5, ..., 40 degrees uphill. Each pass takes its speed and
// acceleration limits from the vehicle model on that slope and each pose's ground (motor
// torque, traction, rolling resistance of its mobility class), and, aware of the mobility
// classes, an extra cost on the classes the vehicle cannot hold at that tilt; so the passes
// differ in their timing and, where a class becomes untenable, in their geometry.
//
// From the passes:
//  - the slope-traversal estimate: the steepest tilt at which the plan stays feasible;
//  - the command: that of the pass matching the slope ahead, i.e. the least tilt at or above
//    the uphill grade measured along the band's first `slope_lookahead` m (map heights where
//    known, and the pitch the vehicle already has), less `slope_tolerance_deg`. Rounding up is
//    the conservative choice: the pass's limits are those of a slope at least as steep as the
//    one ahead. When that pass is infeasible only because of the rounding (the vehicle model
//    holds the ground ahead at the slope measured), the steepest feasible pass below it.
//  - a stop when the slope itself is beyond the vehicle (the vehicle model holds a pose's
//    ground within the feasibility horizon on the flat but not at the slope measured: the
//    node marks the ground ahead and replans), or when the chosen band meets an obstacle. Ground
//    that does not hold even the flat (low mobility) is not a stop: the global planner chose
//    it as the least bad, and stopping on it would not make it better.
#pragma once

#include <array>
#include <limits>
#include <string>
#include <vector>

#include "ssma_planner/global_planner.h"
#include "ssma_planner/planning_map.h"
#include "ssma_planner/teb.h"

namespace ssma_planner {

struct PassResult {
  double tilt_deg = 0.0;
  BandResult band;
};

struct TiltPlan {
  std::vector<PassResult> passes;  //!< one per tilt, tilt 0 first
  int chosen = -1;                 //!< the pass whose command is sent
  double slope_ahead_deg = 0.0;    //!< uphill grade ahead that chose it
  double max_feasible_tilt_deg = std::numeric_limits<double>::quiet_NaN();  //!< NaN: no pass is feasible
  double speed = 0.0;              //!< m/s, command
  double steering = 0.0;           //!< rad, command
  bool stop = false;               //!< hold the vehicle (reason says why)
  bool slowed_unexplored = false;  //!< its speed is TebConfig::unexplored_speed: unexplored ground ahead
  bool low_ahead = false;          //!< it stops before ground that does not hold it (TebConfig::low_stop_horizon)
  std::string reason;              //!< why it stops, or what limits the chosen pass
};

class TiltPlanner {
 public:
  explicit TiltPlanner(const PlannerConfig& config);

  /// The passes from `pose` (speed m/s) along `path`; `uphill_pitch` (rad, NaN unknown) is the
  /// vehicle's nose-up pitch from its IMU or odometry; `end_is_goal` when the band ends at
  /// the global path's end. Each pass starts from its own band of the previous call when that
  /// still fits (TebOptimizer::warmBand), so a sequence of calls is the 10 Hz loop; the same
  /// sequence gives the same results for any number of threads.
  TiltPlan plan(const PlanningMap& map, const std::vector<Pose2>& path, const Pose2& pose, double speed,
                double uphill_pitch, bool end_is_goal);
  /// Forgets the previous bands (a new goal, a reset): the next call starts cold.
  void reset() { previous_.clear(); }

  /// The window of `map` around `band`: `field` with its clearance and, in `field->penalty`,
  /// the raw mobility cost per metre (1 at cost 100; 0 unaware), and the three class
  /// indicators (1 where the cell is of that class).
  void window(const PlanningMap& map, const Band& band, BandField* field, std::vector<std::vector<double>>* classes) const;
  /// The field a pass optimises over: `raw` (window()'s penalty) plus weight_infeasible /
  /// weight_mobility on the classes `infeasible` marks, deepened inside costly patches
  /// (mobility_depth) and smoothed (mobility_blur).
  void passField(const BandField& raw, const std::vector<std::vector<double>>& classes,
                 const std::array<bool, 3>& infeasible, BandField* field) const;

  double tiltDeg(int pass) const { return pass * config_.tilt.step_deg; }
  const PlannerConfig& config() const { return config_; }

 private:
  PlannerConfig config_;
  TebOptimizer teb_;
  std::vector<Band> previous_;  //!< each pass's band of the last call
};

}  // namespace ssma_planner
