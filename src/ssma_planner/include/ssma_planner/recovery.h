// A stuck vehicle frees itself the way the collection driver does (ssma_sim.driver, the
// paper's Fig. 8): commanded to move but not moving for stuck_time -> sawtooth accelerator
// ramps in RAW mode, teeth_per_direction of them forward, then as many in reverse, and so on;
// moving freely for free_time ends it (keeping the pedal and direction that got it moving
// meanwhile); recovery_timeout s without that gives up. The keys and defaults are
// config/driver.yaml's (the same rule for the planner as for the data-collection driver).
#pragma once

namespace ssma_planner {

struct RecoveryConfig {
  double stuck_min_command = 0.3;   //!< m/s commanded that should move it...
  double stuck_max_speed = 0.1;     //!< ...with |speed| below this...
  double stuck_time = 1.5;          //!< ...for this long: stuck
  double tooth_period = 1.0;        //!< s, one accelerator ramp from 0 to the top
  int teeth_per_direction = 3;      //!< ramps before the direction changes
  double recovery_accelerator = 1.0;  //!< accelerator at the top of a ramp
  double free_speed = 0.3;          //!< m/s: |speed| above this...
  double free_time = 1.0;           //!< ...for this long: free again
  double recovery_timeout = 12.0;   //!< s of recovery before giving up
};

/// RAW drive command of a recovery.
struct RawCommand {
  double accelerator = 0.0;
  int direction = 1;
};

class StuckRecovery {
 public:
  enum class State { kDriving, kRecovering, kGaveUp };
  explicit StuckRecovery(const RecoveryConfig& config) : config_(config) {}

  /// One control tick at time `t` (s, not decreasing): `commanded` the speed the planner asks
  /// for (m/s), `speed` the vehicle's (signed). Returns the state after it; while recovering,
  /// `raw` is the command to send instead of the planner's.
  State update(double t, double commanded, double speed, RawCommand* raw);
  /// Back to driving (a new goal).
  void reset();

  State state() const { return state_; }
  int stuckEvents() const { return stuck_events_; }
  int recoveries() const { return recoveries_; }
  int giveUps() const { return give_ups_; }

 private:
  RawCommand sawtooth(double elapsed) const;
  RecoveryConfig config_;
  State state_ = State::kDriving;
  bool slow_ = false;
  double slow_since_ = 0.0;
  double since_ = 0.0;
  bool moving_ = false;
  double moving_since_ = 0.0;
  RawCommand held_;
  int stuck_events_ = 0, recoveries_ = 0, give_ups_ = 0;
};

}  // namespace ssma_planner
