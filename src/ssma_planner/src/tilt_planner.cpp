#include "ssma_planner/tilt_planner.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <thread>

namespace ssma_planner {

TiltPlanner::TiltPlanner(const PlannerConfig& config) : config_(config), teb_(config.teb, config.vehicle) {}

void TiltPlanner::window(const PlanningMap& map, const Band& band, BandField* f,
                         std::vector<std::vector<double>>* classes) const {
  const GridGeometry& g = map.geometry();
  double x0 = band.poses.front().x, x1 = x0, y0 = band.poses.front().y, y1 = y0;
  for (const Pose2& p : band.poses) {
    x0 = std::min(x0, p.x);
    x1 = std::max(x1, p.x);
    y0 = std::min(y0, p.y);
    y1 = std::max(y1, p.y);
  }
  // Room for the band to move, the footprint and the smoothing kernel.
  const double pad = 3.0 + config_.vehicle.length + 3.0 * config_.teb.mobility_blur;
  const int c0 = static_cast<int>(std::floor((x0 - pad - g.origin_x) / g.resolution));
  const int r0 = static_cast<int>(std::floor((y0 - pad - g.origin_y) / g.resolution));
  const int c1 = static_cast<int>(std::ceil((x1 + pad - g.origin_x) / g.resolution));
  const int r1 = static_cast<int>(std::ceil((y1 + pad - g.origin_y) / g.resolution));
  f->resolution = g.resolution;
  f->origin_x = g.origin_x + c0 * g.resolution;
  f->origin_y = g.origin_y + r0 * g.resolution;
  f->cols = c1 - c0;
  f->rows = r1 - r0;
  const size_t n = static_cast<size_t>(f->rows) * f->cols;
  f->clearance.assign(n, 0.0);
  cv::Mat pen(f->rows, f->cols, CV_64F, cv::Scalar(0.0));
  std::vector<cv::Mat> ind(3);
  for (auto& m : ind) m = cv::Mat(f->rows, f->cols, CV_64F, cv::Scalar(0.0));
  const CostParams& cp = map.costParams();
  const double outside_penalty = map.penaltyOfCost(-1) / std::max(1e-9, cp.weight);
  const int outside_class = cp.use_mobility ? cp.unknown_class : cp.unaware_class;
  for (int r = 0; r < f->rows; ++r) {
    for (int c = 0; c < f->cols; ++c) {
      const int gr = r + r0, gc = c + c0;
      const size_t i = static_cast<size_t>(r) * f->cols + c;
      if (gr < 0 || gc < 0 || gr >= g.height || gc >= g.width) {
        pen.at<double>(r, c) = outside_penalty;
        ind[outside_class].at<double>(r, c) = 1.0;
        continue;  // clearance 0: the world's edge
      }
      const size_t j = static_cast<size_t>(gr) * g.width + gc;
      f->clearance[i] = map.clearance(j);
      pen.at<double>(r, c) = map.penalty(j) / std::max(1e-9, cp.weight);
      ind[map.mobilityClass(j)].at<double>(r, c) = 1.0;
    }
  }
  f->penalty.assign(reinterpret_cast<const double*>(pen.data), reinterpret_cast<const double*>(pen.data) + n);
  classes->assign(3, {});
  for (int k = 0; k < 3; ++k)
    (*classes)[k].assign(reinterpret_cast<const double*>(ind[k].data), reinterpret_cast<const double*>(ind[k].data) + n);
}

void TiltPlanner::passField(const BandField& raw, const std::vector<std::vector<double>>& classes,
                            const std::array<bool, 3>& infeasible, BandField* f) const {
  *f = raw;
  const TebConfig& t = config_.teb;
  cv::Mat pen(f->rows, f->cols, CV_64F, f->penalty.data());  // wraps f->penalty
  const double extra = t.weight_infeasible / std::max(1e-9, t.weight_mobility);
  for (int c = 0; c < 3; ++c) {
    if (!infeasible[c] || extra <= 0) continue;
    for (size_t i = 0; i < f->penalty.size(); ++i) f->penalty[i] += extra * classes[c][i];
  }
  if (t.mobility_depth > 0) {
    cv::Mat outside(f->rows, f->cols, CV_8U);
    for (size_t i = 0; i < f->penalty.size(); ++i) outside.data[i] = f->penalty[i] >= 0.2 ? 255 : 0;
    if (cv::countNonZero(outside) > 0) {
      cv::Mat depth;
      cv::distanceTransform(outside, depth, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
      for (int r = 0; r < f->rows; ++r)
        for (int c = 0; c < f->cols; ++c) {
          const double d = std::min<double>(depth.at<float>(r, c) * f->resolution, t.mobility_depth_cap);
          pen.at<double>(r, c) *= 1.0 + t.mobility_depth * d;
        }
    }
  }
  const double sigma = t.mobility_blur / f->resolution;
  if (sigma > 0) cv::GaussianBlur(pen, pen, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
}

TiltPlan TiltPlanner::plan(const PlanningMap& map, const std::vector<Pose2>& path, const Pose2& pose, double speed,
                           double uphill_pitch, bool end_is_goal) {
  TiltPlan out;
  const int passes = std::max(1, config_.tilt.passes);
  out.passes.resize(passes);
  if (path.empty()) {
    out.stop = true;
    out.reason = "no global path";
    return out;
  }
  const size_t nearest = nearestOnPath(path, pose.x, pose.y);
  // Each pass starts from its band of the last cycle where it can (warm start), else from the path.
  const Band cold = teb_.initialBand(path, nearest, pose);
  previous_.resize(passes);
  std::vector<Band> init(passes);
  Band all = cold;  // every pass's poses: the window covers them all
  for (int k = 0; k < passes; ++k) {
    init[k] = teb_.warmBand(previous_[k], path, nearest, pose);
    if (init[k].poses.size() < 2) init[k] = cold;
    all.poses.insert(all.poses.end(), init[k].poses.begin(), init[k].poses.end());
  }
  BandField base;
  std::vector<std::vector<double>> classes;
  window(map, all, &base, &classes);
  const bool aware = map.costParams().use_mobility;

  auto run = [&](int k) {
    const double tilt = tiltDeg(k) * M_PI / 180.0;
    std::array<SlopeLimits, 3> per_class;
    for (int c = 0; c < 3; ++c)
      per_class[c] = slopeLimits(config_.vehicle, map.costParams().ground[c], tilt, config_.tilt.min_accel);
    std::vector<SlopeLimits> limits(init[k].poses.size());
    for (size_t i = 0; i < limits.size(); ++i) limits[i] = per_class[map.classAt(init[k].poses[i].x, init[k].poses[i].y)];
    std::array<bool, 3> infeasible{};
    for (int c = 0; c < 3; ++c) infeasible[c] = aware && !per_class[c].feasible();
    BandField field;
    passField(base, classes, infeasible, &field);
    out.passes[k].tilt_deg = tiltDeg(k);
    out.passes[k].band = teb_.optimise(init[k], path, field, limits, speed, end_is_goal);
    previous_[k] = out.passes[k].band.band;
  };
  int threads = config_.tilt.threads > 0 ? config_.tilt.threads : static_cast<int>(std::thread::hardware_concurrency());
  threads = std::clamp(threads, 1, passes);
  if (threads == 1) {
    for (int k = 0; k < passes; ++k) run(k);
  } else {
    std::atomic<int> next{0};
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t)
      pool.emplace_back([&] {
        for (int k = next++; k < passes; k = next++) run(k);
      });
    for (auto& th : pool) th.join();
  }

  // The slope ahead: the steepest uphill grade between consecutive known heights along the
  // first slope_lookahead m of the tilt-0 band, or the pitch the vehicle already has.
  double grade = 0.0;
  const Band& b0 = out.passes[0].band.band;
  double along = 0.0;
  for (size_t i = 1; i < b0.poses.size() && along < config_.tilt.slope_lookahead; ++i) {
    const double d = std::hypot(b0.poses[i].x - b0.poses[i - 1].x, b0.poses[i].y - b0.poses[i - 1].y);
    along += d;
    const double h0 = map.heightAt(b0.poses[i - 1].x, b0.poses[i - 1].y), h1 = map.heightAt(b0.poses[i].x, b0.poses[i].y);
    if (d > 1e-6 && std::isfinite(h0) && std::isfinite(h1)) grade = std::max(grade, std::atan2(h1 - h0, d));
  }
  if (std::isfinite(uphill_pitch)) grade = std::max(grade, uphill_pitch);
  out.slope_ahead_deg = grade * 180.0 / M_PI;
  const double step = config_.tilt.step_deg;
  const int up = std::clamp(
      static_cast<int>(std::ceil((out.slope_ahead_deg - config_.tilt.slope_tolerance_deg) / step - 1e-9)), 0,
      passes - 1);
  for (int k = 0; k < passes; ++k)
    if (out.passes[k].band.feasible) out.max_feasible_tilt_deg = out.passes[k].tilt_deg;

  // Does the ground ahead hold the vehicle at the slope measured (not rounded up)? The slope,
  // not the ground, is beyond it where a pose's ground holds the flat but not that slope.
  bool beyond = false;
  bool torque = false;
  int beyond_class = -1;
  along = 0.0;
  for (size_t i = 0; i < b0.poses.size(); ++i) {
    if (i > 0) along += std::hypot(b0.poses[i].x - b0.poses[i - 1].x, b0.poses[i].y - b0.poses[i - 1].y);
    if (along > config_.teb.feasibility_horizon) break;
    const int c = map.classAt(b0.poses[i].x, b0.poses[i].y);
    const GroundParams& g = map.costParams().ground[c];
    const SlopeLimits at = slopeLimits(config_.vehicle, g, grade, config_.tilt.min_accel);
    if (!at.feasible() && slopeLimits(config_.vehicle, g, 0.0, config_.tilt.min_accel).feasible()) {
      beyond = true;
      torque = !at.torque_ok;
      beyond_class = c;
      break;
    }
  }
  // The pass: the one rounded up when it is feasible; when only the rounding makes it
  // infeasible (the slope itself is held), the steepest feasible pass below it.
  out.chosen = up;
  if (!out.passes[up].band.feasible && !beyond)
    for (int k = up - 1; k >= 0; --k)
      if (out.passes[k].band.feasible) {
        out.chosen = k;
        break;
      }
  const BandResult& c = out.passes[out.chosen].band;
  out.speed = c.speed;
  out.steering = c.steering;
  // Ground ahead that does not hold the vehicle even on the flat, while the ground under it
  // does: the mobility-aware planner stops before it (the caller plans round it).
  int low_class = -1;
  if (aware && config_.teb.low_stop_horizon > 0 && !beyond) {
    std::array<bool, 3> holds{};
    for (int k = 0; k < 3; ++k)
      holds[k] = slopeLimits(config_.vehicle, map.costParams().ground[k], 0.0, config_.tilt.min_accel).feasible();
    if (holds[map.classAt(pose.x, pose.y)]) {
      along = 0.0;
      for (size_t i = 1; i < b0.poses.size(); ++i) {
        along += std::hypot(b0.poses[i].x - b0.poses[i - 1].x, b0.poses[i].y - b0.poses[i - 1].y);
        if (along > config_.teb.low_stop_horizon) break;
        const int k = map.classAt(b0.poses[i].x, b0.poses[i].y);
        if (!holds[k]) {
          low_class = k;
          break;
        }
      }
    }
  }
  if (beyond) {
    out.stop = true;
    out.reason = "slope ahead " + std::to_string(static_cast<int>(std::lround(out.slope_ahead_deg))) + " deg: the " +
                 (torque ? "motor stalls" : "wheels spin") + " on " + className(beyond_class) + " ground";
  } else if (c.collides) {
    out.stop = true;
    out.reason = c.reason;
  } else if (low_class >= 0) {
    out.stop = true;
    out.low_ahead = true;
    out.reason = std::string(className(low_class)) + " ground ahead does not hold the vehicle";
  } else {
    out.reason = c.reason;
  }
  if (out.stop) {
    out.speed = 0.0;
  } else if (aware && config_.teb.unexplored_speed > 0 && out.speed > config_.teb.unexplored_speed) {
    // Slower onto ground not seen yet (the band's first unexplored_horizon m).
    const Band& b = c.band;
    along = 0.0;
    for (size_t i = 1; i < b.poses.size(); ++i) {
      along += std::hypot(b.poses[i].x - b.poses[i - 1].x, b.poses[i].y - b.poses[i - 1].y);
      if (along > config_.teb.unexplored_horizon) break;
      if (!map.exploredAt(b.poses[i].x, b.poses[i].y)) {
        out.speed = config_.teb.unexplored_speed;
        out.slowed_unexplored = true;
        break;
      }
    }
  }
  return out;
}

}  // namespace ssma_planner
