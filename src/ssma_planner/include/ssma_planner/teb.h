// A timed elastic band (after Rösmann et al., teb_local_planner): the poses of the next few
// metres of the global path and the time between them, optimised together in Ceres for
// following the path, clearance from lethal cells, the mobility cost under the band (a term
// teb_local_planner does not have: it treats graded costs as free, its issue #106), car-like
// kinematics (non-holonomic constraint, turning radius, forward driving), the speed and
// acceleration the vehicle model allows on each pose's ground, and the total time.
#pragma once

#include <string>
#include <vector>

#include "ssma_planner/global_planner.h"
#include "ssma_planner/planner_config.h"
#include "ssma_planner/vehicle_model.h"

namespace ssma_planner {

/// Poses and the time intervals between them.
struct Band {
  std::vector<Pose2> poses;
  std::vector<double> dt;  //!< s from pose i to pose i + 1
  double time() const;
  double length() const;
};

/// The fields the band is optimised over: a window of the planning map around it, cell
/// centres at (origin_x + (col + 0.5) res, origin_y + (row + 0.5) res), row-major.
struct BandField {
  double resolution = 0.25, origin_x = 0.0, origin_y = 0.0;
  int rows = 0, cols = 0;
  std::vector<double> clearance;  //!< m to the nearest lethal cell's edge
  std::vector<double> penalty;    //!< mobility cost per metre, 1 at cost 100, smoothed (TiltPlanner::window)
};

/// A band after optimisation and its checks.
struct BandResult {
  Band band;
  bool feasible = false;
  std::string reason;             //!< the first failed check ("" when feasible)
  bool collides = false;          //!< the footprint meets a lethal cell within the feasibility horizon
  bool torque_limited = false;    //!< the vehicle model stalls the motor on a pose within it
  bool traction_limited = false;  //!< the vehicle model spins the wheels on a pose within it
  bool modelLimited() const { return torque_limited || traction_limited; }
  double speed = 0.0;             //!< m/s to command now (the band's first segments)
  double steering = 0.0;          //!< rad, front-axle angle of the band's first metre
  double min_clearance = 0.0;     //!< m, footprint to lethal cells over the band
  double min_turning_radius = 0.0;  //!< m over the band
  double mobility_cost = 0.0;     //!< sum of penalty x segment length (m at cost 100)
  double solve_cost = 0.0;        //!< Ceres' final cost
  int iterations = 0;
};

class TebOptimizer {
 public:
  TebOptimizer(const TebConfig& config, const VehicleParams& vehicle);

  /// The band from `pose` along `path` (from its point `nearest` on), over the horizon, every
  /// `spacing` m; the first pose is `pose`, the intervals those of the cruise speed.
  Band initialBand(const std::vector<Pose2>& path, size_t nearest, const Pose2& pose) const;

  /// The band of the previous cycle carried on (teb_local_planner's warm start): the poses
  /// the vehicle has passed dropped, the first replaced by `pose`, extended along `path` to the
  /// horizon, resized so that its poses stay about `spacing` apart. Empty (a cold start is
  /// needed) when `previous` does not end on `path` or the vehicle is no longer on it.
  Band warmBand(const Band& previous, const std::vector<Pose2>& path, size_t nearest, const Pose2& pose) const;

  /// Optimises `init` (first pose fixed, last pose fixed) over `field`, each pose drawn to
  /// its nearest point of `path`; `limits[i]` is the vehicle model at pose i's ground and the
  /// pass's tilt; `start_speed` m/s now; with `end_is_goal` the band stops at its last pose.
  /// Deterministic.
  BandResult optimise(const Band& init, const std::vector<Pose2>& path, const BandField& field,
                      const std::vector<SlopeLimits>& limits, double start_speed, bool end_is_goal) const;

  /// The smallest margin between the footprint at `p` and a lethal cell, read from `field`.
  double clearance(const BandField& field, const Pose2& p) const;
  /// The field's penalty at (x, y) (bilinear).
  static double penaltyAt(const BandField& field, double x, double y);

  const TebConfig& config() const { return config_; }

 private:
  TebConfig config_;
  VehicleParams vehicle_;
  std::vector<FootprintCircle> footprint_;
};

/// Index of the point of `path` nearest to (x, y), searched from `from` on (the whole path
/// when from is 0).
size_t nearestOnPath(const std::vector<Pose2>& path, double x, double y, size_t from = 0);

}  // namespace ssma_planner
