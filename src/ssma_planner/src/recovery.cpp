#include "ssma_planner/recovery.h"

#include <algorithm>
#include <cmath>

namespace ssma_planner {

namespace {
constexpr double kEps = 1e-9;  // timers compare sums of float steps (as the driver does)
bool elapsed(double t, double since, double duration) { return t - since >= duration - kEps; }
}  // namespace

RawCommand StuckRecovery::sawtooth(double e) const {
  const double phase_length = config_.teeth_per_direction * config_.tooth_period;
  const double phase = std::floor((e + kEps) / phase_length);
  RawCommand r;
  r.direction = static_cast<long>(phase) % 2 == 0 ? 1 : -1;
  const double in_tooth = std::fmod(e - phase * phase_length + kEps, config_.tooth_period);
  r.accelerator = config_.recovery_accelerator * std::min(std::max(in_tooth - kEps, 0.0) / config_.tooth_period, 1.0);
  return r;
}

void StuckRecovery::reset() {
  state_ = State::kDriving;
  slow_ = moving_ = false;
}

StuckRecovery::State StuckRecovery::update(double t, double commanded, double speed, RawCommand* raw) {
  if (state_ == State::kGaveUp) return state_;
  if (state_ == State::kDriving) {
    if (std::abs(commanded) > config_.stuck_min_command && std::abs(speed) < config_.stuck_max_speed) {
      if (!slow_) {
        slow_ = true;
        slow_since_ = t;
      } else if (elapsed(t, slow_since_, config_.stuck_time)) {
        state_ = State::kRecovering;
        ++stuck_events_;
        since_ = t;
        moving_ = false;
      }
    } else {
      slow_ = false;
    }
    if (state_ == State::kDriving) return state_;
  }
  if (elapsed(t, since_, config_.recovery_timeout)) {
    ++give_ups_;
    state_ = State::kGaveUp;
    return state_;
  }
  RawCommand r = sawtooth(t - since_);
  if (std::abs(speed) > config_.free_speed) {
    if (!moving_) {
      moving_ = true;
      moving_since_ = t;
      held_ = {r.accelerator, speed > 0 ? 1 : -1};
    } else if (elapsed(t, moving_since_, config_.free_time)) {
      ++recoveries_;
      state_ = State::kDriving;
      slow_ = moving_ = false;
      return state_;
    }
    r = held_;  // keep what got it moving
  } else {
    moving_ = false;
  }
  *raw = r;
  return state_;
}

}  // namespace ssma_planner
