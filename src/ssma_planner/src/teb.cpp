#include "ssma_planner/teb.h"

#include <ceres/ceres.h>
#include <ceres/cubic_interpolation.h>

#include <algorithm>
#include <cmath>
#include <memory>

namespace ssma_planner {

namespace {

using Grid = ceres::Grid2D<double, 1>;
using Interp = ceres::BiCubicInterpolator<Grid>;

template <typename T>
T hinge(const T& x) {
  return x > T(0) ? x : T(0);
}

template <typename T>
T segmentLength(const T* a, const T* b) {
  const T dx = b[0] - a[0], dy = b[1] - a[1];
  return ceres::sqrt(dx * dx + dy * dy + T(1e-9));
}

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }

/// Distance of a pose to its point of the global path: across the path (weight w) and, more
/// weakly, along it (w_along: keeps the poses spread, as teb_local_planner's resizing does).
struct PathTerm {
  double qx, qy, nx, ny, w, w_along;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    const T dx = p[0] - T(qx), dy = p[1] - T(qy);
    r[0] = T(w) * (T(nx) * dx + T(ny) * dy);
    r[1] = T(w_along) * (T(ny) * dx - T(nx) * dy);
    return true;
  }
};

/// Clearance of each footprint circle below radius + clearance.
struct ObstacleTerm {
  const Interp* field;
  double origin_x, origin_y, res;
  std::vector<FootprintCircle> fp;
  double clearance, w;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    const T c = ceres::cos(p[2]), s = ceres::sin(p[2]);
    for (size_t k = 0; k < fp.size(); ++k) {
      const T x = p[0] + T(fp[k].offset) * c, y = p[1] + T(fp[k].offset) * s;
      T d;
      field->Evaluate((y - T(origin_y)) / T(res) - T(0.5), (x - T(origin_x)) / T(res) - T(0.5), &d);
      r[k] = T(w) * hinge(T(fp[k].radius + clearance) - d);
    }
    return true;
  }
};

/// The mobility cost along a segment: its length times the mean of the field at its
/// quarter points (squared, the residual is that line integral). Along the segment rather
/// than at the poses, or the band would skip over a patch with one long segment.
struct MobilityTerm {
  const Interp* field;
  double origin_x, origin_y, res, w;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    T sum(0);
    for (int k = 1; k <= 3; ++k) {
      const T t(0.25 * k);
      const T x = a[0] + t * (b[0] - a[0]), y = a[1] + t * (b[1] - a[1]);
      T v;
      field->Evaluate((y - T(origin_y)) / T(res) - T(0.5), (x - T(origin_x)) / T(res) - T(0.5), &v);
      sum += hinge(v);
    }
    r[0] = T(w) * ceres::sqrt(segmentLength(a, b) * sum / T(3) + T(1e-6));
    return true;
  }
};

/// Car-like kinematics between two poses: the non-holonomic constraint (both headings tangent
/// to the arc between them), the turning radius, forward motion.
struct KinematicsTerm {
  double w_nh, w_turn, w_fwd, min_radius;
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    const T dx = b[0] - a[0], dy = b[1] - a[1];
    r[0] = T(w_nh) * ((ceres::cos(a[2]) + ceres::cos(b[2])) * dy - (ceres::sin(a[2]) + ceres::sin(b[2])) * dx);
    T dth = b[2] - a[2];
    dth = ceres::atan2(ceres::sin(dth), ceres::cos(dth));
    const T adth = dth < T(0) ? -dth : dth;
    r[1] = T(w_turn) * hinge(T(min_radius) * adth - segmentLength(a, b));
    r[2] = T(w_fwd) * hinge(-(ceres::cos(a[2]) * dx + ceres::sin(a[2]) * dy));
    return true;
  }
};

/// Speed of a segment above the limit of its ground.
struct SpeedTerm {
  double vmax, w;
  template <typename T>
  bool operator()(const T* a, const T* b, const T* dt, T* r) const {
    r[0] = T(w) * hinge(segmentLength(a, b) / dt[0] - T(vmax));
    return true;
  }
};

/// Acceleration between two consecutive segments beyond the limits.
struct AccelTerm {
  double amax, dmax, w;
  template <typename T>
  bool operator()(const T* a, const T* b, const T* c, const T* dt1, const T* dt2, T* r) const {
    const T v1 = segmentLength(a, b) / dt1[0], v2 = segmentLength(b, c) / dt2[0];
    const T acc = T(2) * (v2 - v1) / (dt1[0] + dt2[0]);
    r[0] = T(w) * hinge(acc - T(amax));
    r[1] = T(w) * hinge(-acc - T(dmax));
    return true;
  }
};

/// Acceleration of the first segment from the speed now (or of the last to a stop).
struct EndAccelTerm {
  double v_fixed, amax, dmax, w;
  bool at_start;
  template <typename T>
  bool operator()(const T* a, const T* b, const T* dt, T* r) const {
    const T v = segmentLength(a, b) / dt[0];
    const T acc = at_start ? (v - T(v_fixed)) / dt[0] : (T(v_fixed) - v) / dt[0];
    r[0] = T(w) * hinge(acc - T(amax));
    r[1] = T(w) * hinge(-acc - T(dmax));
    return true;
  }
};

struct TimeTerm {
  double w;
  template <typename T>
  bool operator()(const T* dt, T* r) const {
    r[0] = T(w) * dt[0];
    return true;
  }
};

}  // namespace

double Band::time() const {
  double t = 0.0;
  for (double d : dt) t += d;
  return t;
}

double Band::length() const {
  double l = 0.0;
  for (size_t i = 1; i < poses.size(); ++i) l += std::hypot(poses[i].x - poses[i - 1].x, poses[i].y - poses[i - 1].y);
  return l;
}

size_t nearestOnPath(const std::vector<Pose2>& path, double x, double y, size_t from) {
  size_t best = std::min(from, path.empty() ? 0 : path.size() - 1);
  double bd = std::numeric_limits<double>::infinity();
  for (size_t i = from; i < path.size(); ++i) {
    const double d = std::hypot(path[i].x - x, path[i].y - y);
    if (d < bd) {
      bd = d;
      best = i;
    }
  }
  return best;
}

TebOptimizer::TebOptimizer(const TebConfig& config, const VehicleParams& vehicle)
    : config_(config), vehicle_(vehicle), footprint_(footprintCircles(vehicle)) {}

Band TebOptimizer::initialBand(const std::vector<Pose2>& path, size_t nearest, const Pose2& pose) const {
  Band band;
  band.poses.push_back(pose);
  if (path.empty()) return band;
  // Points every `spacing` m along the path from its point nearest the vehicle, interpolated,
  // up to the horizon or the path's end; those not ahead of the vehicle are skipped (the
  // nearest point may lie just behind it).
  const double spacing = config_.spacing;
  const size_t first = std::min(nearest, path.size() - 1);
  double along = 0.0, next = spacing;
  auto ahead = [&](const Pose2& q) {
    return (q.x - pose.x) * std::cos(pose.yaw) + (q.y - pose.y) * std::sin(pose.yaw) > 0.5 * spacing;
  };
  for (size_t i = first + 1; i < path.size(); ++i) {
    const Pose2& a = path[i - 1];
    const Pose2& b = path[i];
    const double d = std::hypot(b.x - a.x, b.y - a.y);
    while (d > 1e-9 && next <= along + d + 1e-9 && next <= config_.horizon + 1e-9) {
      const double t = (next - along) / d;
      Pose2 q{a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.yaw + t * wrap(b.yaw - a.yaw)};
      if (ahead(q)) band.poses.push_back(q);
      next += spacing;
    }
    along += d;
    if (next > config_.horizon + 1e-9) break;
  }
  // The band ends at the path's end when that is nearer than the horizon.
  const Pose2& end = path.back();
  if (along < config_.horizon &&
      std::hypot(end.x - band.poses.back().x, end.y - band.poses.back().y) > 0.25 * spacing && ahead(end))
    band.poses.push_back(end);
  if (band.poses.size() == 1) band.poses.push_back(end);
  // Headings continuous with the start's (no 2 pi jumps inside the band).
  for (size_t i = 1; i < band.poses.size(); ++i)
    band.poses[i].yaw = band.poses[i - 1].yaw + wrap(band.poses[i].yaw - band.poses[i - 1].yaw);
  const double v = std::max(0.1, config_.max_speed);
  for (size_t i = 1; i < band.poses.size(); ++i) {
    const double d = std::hypot(band.poses[i].x - band.poses[i - 1].x, band.poses[i].y - band.poses[i - 1].y);
    band.dt.push_back(std::max(config_.min_dt, d / v));
  }
  return band;
}

Band TebOptimizer::warmBand(const Band& previous, const std::vector<Pose2>& path, size_t nearest,
                            const Pose2& pose) const {
  Band band;
  if (previous.poses.size() < 2 || path.empty()) return band;
  const Pose2& end = previous.poses.back();
  const size_t end_on_path = nearestOnPath(path, end.x, end.y, std::min(nearest, path.size() - 1));
  if (std::hypot(path[end_on_path].x - end.x, path[end_on_path].y - end.y) > 0.3) return band;  // a new path
  // Drop the poses not ahead of the vehicle.
  const double c = std::cos(pose.yaw), s = std::sin(pose.yaw);
  size_t first = 1;
  while (first < previous.poses.size() - 1 &&
         (previous.poses[first].x - pose.x) * c + (previous.poses[first].y - pose.y) * s < 0.5 * config_.spacing)
    ++first;
  if (std::hypot(previous.poses[first].x - pose.x, previous.poses[first].y - pose.y) > 3.0 * config_.spacing)
    return band;  // the vehicle is not where the band went
  band.poses.push_back(pose);
  for (size_t i = first; i < previous.poses.size(); ++i) {
    band.poses.push_back(previous.poses[i]);
    if (i > first) band.dt.push_back(previous.dt[i - 1]);
  }
  band.dt.insert(band.dt.begin(), 0.0);  // the first segment's, set below
  // Extend along the path from the old end to the horizon, or to the path's end.
  const double length = band.length();
  double along = 0.0, next = config_.spacing;
  bool reached_end = true;
  for (size_t i = end_on_path + 1; i < path.size(); ++i) {
    if (length + next > config_.horizon + 1e-9) {
      reached_end = false;
      break;
    }
    const Pose2& a = path[i - 1];
    const Pose2& b = path[i];
    const double d = std::hypot(b.x - a.x, b.y - a.y);
    while (d > 1e-9 && next <= along + d + 1e-9 && length + next <= config_.horizon + 1e-9) {
      const double t = (next - along) / d;
      band.poses.push_back({a.x + t * (b.x - a.x), a.y + t * (b.y - a.y), a.yaw + t * wrap(b.yaw - a.yaw)});
      band.dt.push_back(config_.spacing / std::max(0.1, config_.max_speed));
      next += config_.spacing;
    }
    along += d;
  }
  if (reached_end) {
    const Pose2& last = path.back();
    const double d = std::hypot(last.x - band.poses.back().x, last.y - band.poses.back().y);
    if (d > 0.25 * config_.spacing) {
      band.dt.push_back(d / std::max(0.1, config_.max_speed));
      band.poses.push_back(last);
    }
  }
  // Resize: split segments longer than 1.5 spacings, merge those shorter than half of one
  // (never the first or the last pose).
  for (size_t i = 1; i < band.poses.size();) {
    const Pose2& a = band.poses[i - 1];
    const Pose2& b = band.poses[i];
    const double d = std::hypot(b.x - a.x, b.y - a.y);
    if (d > 1.5 * config_.spacing) {
      const Pose2 m{0.5 * (a.x + b.x), 0.5 * (a.y + b.y), a.yaw + 0.5 * wrap(b.yaw - a.yaw)};
      const double half = 0.5 * band.dt[i - 1];
      band.dt[i - 1] = half;
      band.dt.insert(band.dt.begin() + static_cast<long>(i), half);
      band.poses.insert(band.poses.begin() + static_cast<long>(i), m);
      continue;
    }
    if (d < 0.5 * config_.spacing && i + 1 < band.poses.size() && band.poses.size() > 2) {
      band.dt[i - 1] += band.dt[i];
      band.dt.erase(band.dt.begin() + static_cast<long>(i));
      band.poses.erase(band.poses.begin() + static_cast<long>(i));
      continue;
    }
    ++i;
  }
  for (size_t i = 1; i < band.poses.size(); ++i)
    band.poses[i].yaw = band.poses[i - 1].yaw + wrap(band.poses[i].yaw - band.poses[i - 1].yaw);
  const double d0 = std::hypot(band.poses[1].x - pose.x, band.poses[1].y - pose.y);
  band.dt[0] = std::max(config_.min_dt, d0 / std::max(0.1, config_.max_speed));
  for (double& t : band.dt) t = std::max(t, config_.min_dt);
  return band;
}

double TebOptimizer::penaltyAt(const BandField& f, double x, double y) {
  const double fc = (x - f.origin_x) / f.resolution - 0.5, fr = (y - f.origin_y) / f.resolution - 0.5;
  const int c0 = std::clamp(static_cast<int>(std::floor(fc)), 0, f.cols - 1);
  const int r0 = std::clamp(static_cast<int>(std::floor(fr)), 0, f.rows - 1);
  const int c1 = std::min(c0 + 1, f.cols - 1), r1 = std::min(r0 + 1, f.rows - 1);
  const double tc = std::clamp(fc - c0, 0.0, 1.0), tr = std::clamp(fr - r0, 0.0, 1.0);
  auto at = [&](int r, int c) { return f.penalty[static_cast<size_t>(r) * f.cols + c]; };
  return (1 - tr) * ((1 - tc) * at(r0, c0) + tc * at(r0, c1)) + tr * ((1 - tc) * at(r1, c0) + tc * at(r1, c1));
}

double TebOptimizer::clearance(const BandField& f, const Pose2& p) const {
  double worst = std::numeric_limits<double>::infinity();
  for (const FootprintCircle& fp : footprint_) {
    const double x = p.x + fp.offset * std::cos(p.yaw), y = p.y + fp.offset * std::sin(p.yaw);
    const int c = static_cast<int>(std::floor((x - f.origin_x) / f.resolution));
    const int r = static_cast<int>(std::floor((y - f.origin_y) / f.resolution));
    const double d = (c < 0 || r < 0 || c >= f.cols || r >= f.rows) ? 0.0 : f.clearance[static_cast<size_t>(r) * f.cols + c];
    worst = std::min(worst, d - fp.radius);
  }
  return worst;
}

BandResult TebOptimizer::optimise(const Band& init, const std::vector<Pose2>& path, const BandField& field,
                                  const std::vector<SlopeLimits>& limits, double start_speed, bool end_is_goal) const {
  const TebConfig& c = config_;
  BandResult out;
  out.band = init;
  Band& b = out.band;
  const size_t n = b.poses.size();
  if (n < 2 || limits.size() != n) {
    out.reason = n < 2 ? "the band has fewer than two poses" : "one vehicle-model limit per pose is needed";
    return out;
  }
  std::vector<std::array<double, 3>> x(n);
  for (size_t i = 0; i < n; ++i) x[i] = {b.poses[i].x, b.poses[i].y, b.poses[i].yaw};
  std::vector<double> dt = b.dt;

  Grid clear_grid(field.clearance.data(), 0, field.rows, 0, field.cols);
  Grid pen_grid(field.penalty.data(), 0, field.rows, 0, field.cols);
  Interp clear_interp(clear_grid), pen_interp(pen_grid);

  ceres::Problem::Options po;
  ceres::Problem problem(po);
  for (size_t i = 0; i < n; ++i) problem.AddParameterBlock(x[i].data(), 3);
  for (size_t i = 0; i + 1 < n; ++i) {
    problem.AddParameterBlock(&dt[i], 1);
    problem.SetParameterLowerBound(&dt[i], 0, c.min_dt);
  }
  problem.SetParameterBlockConstant(x[0].data());
  problem.SetParameterBlockConstant(x[n - 1].data());

  size_t hint = path.empty() ? 0 : nearestOnPath(path, init.poses[0].x, init.poses[0].y);
  for (size_t i = 1; i + 1 < n; ++i) {
    // The path's point nearest the pose (searched forward from the previous pose's).
    Pose2 q = init.poses[i];
    if (!path.empty()) {
      size_t best = hint;
      double bd = std::numeric_limits<double>::infinity();
      for (size_t j = hint; j < path.size() && j < hint + 200; ++j) {
        const double d = std::hypot(path[j].x - q.x, path[j].y - q.y);
        if (d < bd) {
          bd = d;
          best = j;
        }
      }
      hint = best;
      q = path[best];
    }
    const double nx = -std::sin(q.yaw), ny = std::cos(q.yaw);
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<PathTerm, 2, 3>(new PathTerm{
                                 q.x, q.y, nx, ny, c.weight_path, c.weight_path_along}),
                             nullptr, x[i].data());
    problem.AddResidualBlock(
        new ceres::AutoDiffCostFunction<ObstacleTerm, 3, 3>(new ObstacleTerm{
            &clear_interp, field.origin_x, field.origin_y, field.resolution, footprint_, c.clearance, c.weight_obstacle}),
        nullptr, x[i].data());
  }
  for (size_t i = 0; i + 1 < n; ++i) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<KinematicsTerm, 3, 3, 3>(new KinematicsTerm{
                                 c.weight_kinematics, c.weight_turning, c.weight_forward, c.min_turning_radius}),
                             nullptr, x[i].data(), x[i + 1].data());
    const double vmax = limits[i].feasible() ? std::min(c.max_speed, limits[i].max_speed) : c.creep_speed;
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<SpeedTerm, 1, 3, 3, 1>(new SpeedTerm{vmax, c.weight_speed}),
                             nullptr, x[i].data(), x[i + 1].data(), &dt[i]);
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<TimeTerm, 1, 1>(new TimeTerm{std::sqrt(c.weight_time)}),
                             nullptr, &dt[i]);
    if (c.weight_mobility > 0)
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<MobilityTerm, 1, 3, 3>(new MobilityTerm{
                                   &pen_interp, field.origin_x, field.origin_y, field.resolution, c.weight_mobility}),
                               nullptr, x[i].data(), x[i + 1].data());
  }
  // A pose the model says cannot be held still gets a little acceleration: the band creeps.
  auto amax = [&](size_t i) { return std::max(limits[i].max_accel, 0.05); };
  auto dmax = [&](size_t i) { return std::max(limits[i].max_decel, 0.5); };
  for (size_t i = 0; i + 2 < n; ++i)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<AccelTerm, 2, 3, 3, 3, 1, 1>(
                                 new AccelTerm{amax(i + 1), dmax(i + 1), c.weight_acceleration}),
                             nullptr, x[i].data(), x[i + 1].data(), x[i + 2].data(), &dt[i], &dt[i + 1]);
  problem.AddResidualBlock(new ceres::AutoDiffCostFunction<EndAccelTerm, 2, 3, 3, 1>(new EndAccelTerm{
                               std::max(0.0, start_speed), amax(0), dmax(0), c.weight_acceleration, true}),
                           nullptr, x[0].data(), x[1].data(), &dt[0]);
  if (end_is_goal)
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<EndAccelTerm, 2, 3, 3, 1>(
                                 new EndAccelTerm{0.0, amax(n - 1), dmax(n - 1), c.weight_acceleration, false}),
                             nullptr, x[n - 2].data(), x[n - 1].data(), &dt[n - 2]);

  ceres::Solver::Options so;
  // The band's Jacobian is banded: sparse Cholesky is 4x faster than dense QR here
  // (bench_planner; docs/experiments.md).
  so.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  so.sparse_linear_algebra_library_type = ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)
                                              ? ceres::SUITE_SPARSE
                                              : ceres::EIGEN_SPARSE;
  so.max_num_iterations = c.iterations;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  so.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(so, &problem, &summary);
  out.solve_cost = summary.final_cost;
  out.iterations = static_cast<int>(summary.iterations.size());

  for (size_t i = 0; i < n; ++i) b.poses[i] = {x[i][0], x[i][1], x[i][2]};
  b.dt = dt;

  // Checks, and the command.
  out.min_clearance = std::numeric_limits<double>::infinity();
  out.min_turning_radius = std::numeric_limits<double>::infinity();
  double along = 0.0;
  bool kinematics_ok = true, speed_ok = true;
  for (size_t i = 0; i < n; ++i) {
    if (i > 0) {
      const double d = std::hypot(b.poses[i].x - b.poses[i - 1].x, b.poses[i].y - b.poses[i - 1].y);
      along += d;
      const double dth = std::abs(wrap(b.poses[i].yaw - b.poses[i - 1].yaw));
      if (dth > 1e-6) out.min_turning_radius = std::min(out.min_turning_radius, d / dth);
      out.mobility_cost += d * penaltyAt(field, 0.5 * (b.poses[i].x + b.poses[i - 1].x), 0.5 * (b.poses[i].y + b.poses[i - 1].y));
      const double vmax = limits[i - 1].feasible() ? std::min(c.max_speed, limits[i - 1].max_speed) : c.creep_speed;
      if (d / b.dt[i - 1] > vmax * (1 + c.tolerance) + 1e-3) speed_ok = false;
    }
    const double clear = clearance(field, b.poses[i]);
    out.min_clearance = std::min(out.min_clearance, clear);
    if (along <= c.feasibility_horizon) {
      if (i > 0 && clear < 0.0) out.collides = true;
      if (!limits[i].torque_ok) out.torque_limited = true;
      if (!limits[i].traction_ok) out.traction_limited = true;
    }
  }
  if (out.min_turning_radius < c.min_turning_radius * (1 - c.tolerance)) kinematics_ok = false;
  if (out.collides) out.reason = "the band meets an obstacle";
  else if (out.torque_limited) out.reason = "the motor stalls at this tilt on the ground ahead";
  else if (out.traction_limited) out.reason = "the wheels spin at this tilt on the ground ahead";
  else if (!kinematics_ok) out.reason = "the band turns tighter than the minimum turning radius";
  else if (!speed_ok) out.reason = "the band is faster than the vehicle model allows";
  out.feasible = out.reason.empty();

  // Command: the speed of the first two segments, the curvature of the first ~metre.
  const double d0 = std::hypot(b.poses[1].x - b.poses[0].x, b.poses[1].y - b.poses[0].y);
  double v = d0 / b.dt[0];
  if (n > 2) v = 0.5 * (v + std::hypot(b.poses[2].x - b.poses[1].x, b.poses[2].y - b.poses[1].y) / b.dt[1]);
  out.speed = v;
  double s = 0.0;
  size_t k = 1;
  for (; k < n; ++k) {
    s += std::hypot(b.poses[k].x - b.poses[k - 1].x, b.poses[k].y - b.poses[k - 1].y);
    if (s >= 0.9) break;
  }
  k = std::min(k, n - 1);
  const double kappa = s > 1e-6 ? wrap(b.poses[k].yaw - b.poses[0].yaw) / s : 0.0;
  out.steering = std::clamp(std::atan(vehicle_.wheelbase * kappa), -vehicle_.max_steering_angle,
                            vehicle_.max_steering_angle);
  return out;
}

}  // namespace ssma_planner
