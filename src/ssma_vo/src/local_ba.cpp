#include "local_ba.h"

#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include <algorithm>
#include <cmath>

namespace ssma_vo::detail {

PoseParams toParams(const Eigen::Isometry3d& odom_to_camera) {
  const Eigen::Isometry3d w2c = odom_to_camera.inverse();
  PoseParams p;
  const Eigen::AngleAxisd aa(w2c.linear());
  const Eigen::Vector3d r = aa.angle() * aa.axis();
  for (int i = 0; i < 3; ++i) {
    p.v[i] = r[i];
    p.v[3 + i] = w2c.translation()[i];
  }
  return p;
}

Eigen::Isometry3d fromParams(const PoseParams& p) {
  const Eigen::Vector3d r(p.v[0], p.v[1], p.v[2]);
  Eigen::Isometry3d w2c = Eigen::Isometry3d::Identity();
  const double angle = r.norm();
  if (angle > 1e-12) w2c.linear() = Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
  w2c.translation() = Eigen::Vector3d(p.v[3], p.v[4], p.v[5]);
  return w2c.inverse();
}

double rotationAngle(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle(); }

namespace {

template <typename T>
void toCamera(const T* pose, const T* X, T* p) {
  ceres::AngleAxisRotatePoint(pose, X, p);
  p[0] += pose[3];
  p[1] += pose[4];
  p[2] += pose[5];
}

struct Reprojection {
  Reprojection(const PinholeCamera& c, const Eigen::Vector2d& uv) : fx(c.fx), fy(c.fy), cx(c.cx), cy(c.cy), u(uv.x()), v(uv.y()) {}
  template <typename T>
  bool operator()(const T* pose, const T* X, T* r) const {
    T p[3];
    toCamera(pose, X, p);
    if (p[2] < T(1e-3)) p[2] = T(1e-3);  // behind the camera: a large, finite residual
    r[0] = T(fx) * p[0] / p[2] + T(cx) - T(u);
    r[1] = T(fy) * p[1] / p[2] + T(cy) - T(v);
    return true;
  }
  double fx, fy, cx, cy, u, v;
};

/// A ground point's distance below the camera, along the keyframe's fitted plane normal,
/// is the camera height.
struct GroundHeight {
  GroundHeight(const Eigen::Vector3d& down, double height, double sigma) : down(down), height(height), sigma(sigma) {}
  template <typename T>
  bool operator()(const T* pose, const T* X, T* r) const {
    T p[3];
    toCamera(pose, X, p);
    r[0] = (T(down.x()) * p[0] + T(down.y()) * p[1] + T(down.z()) * p[2] - T(height)) / T(sigma);
    return true;
  }
  Eigen::Vector3d down;
  double height, sigma;
};

/// The distance between two keyframes' optical centres is the wheels' distance.
struct WheelDistance {
  WheelDistance(double distance, double sigma) : distance(distance), sigma(sigma) {}
  template <typename T>
  bool operator()(const T* a, const T* b, T* r) const {
    // Centre c = -R^T t.
    T ca[3], cb[3], ta[3] = {-a[3], -a[4], -a[5]}, tb[3] = {-b[3], -b[4], -b[5]};
    T ra[3] = {-a[0], -a[1], -a[2]}, rb[3] = {-b[0], -b[1], -b[2]};
    ceres::AngleAxisRotatePoint(ra, ta, ca);
    ceres::AngleAxisRotatePoint(rb, tb, cb);
    const T d = ceres::sqrt((ca[0] - cb[0]) * (ca[0] - cb[0]) + (ca[1] - cb[1]) * (ca[1] - cb[1]) +
                            (ca[2] - cb[2]) * (ca[2] - cb[2]) + T(1e-12));
    r[0] = (d - T(distance)) / T(sigma);
    return true;
  }
  double distance, sigma;
};

double meanStep(const std::deque<Keyframe>& window) {
  double sum = 0;
  for (size_t i = 1; i < window.size(); ++i)
    sum += (window[i].odom_to_camera.translation() - window[i - 1].odom_to_camera.translation()).norm();
  return window.size() > 1 ? sum / static_cast<double>(window.size() - 1) : 0;
}

}  // namespace

BaSummary adjustWindow(std::deque<Keyframe>& window, std::unordered_map<int, MapPoint>& points,
                       const PinholeCamera& camera, const VoConfig& config) {
  BaSummary out;
  out.scale_before = meanStep(window);
  if (window.size() < 2 || config.ba_iterations == 0) {
    out.scale_after = out.scale_before;
    return out;
  }
  std::vector<PoseParams> poses(window.size());
  for (size_t k = 0; k < window.size(); ++k) poses[k] = toParams(window[k].odom_to_camera);
  std::unordered_map<int, Eigen::Vector3d> X;
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  ceres::HuberLoss pixel_loss(config.huber_px);
  ceres::HuberLoss height_loss(2.0);
  const bool use_ground =
      config.ground_residuals && (config.scale_source == ScaleSource::kGround || config.scale_source == ScaleSource::kBoth);
  const bool use_wheel = config.scale_source == ScaleSource::kWheel || config.scale_source == ScaleSource::kBoth;
  for (size_t k = 0; k < window.size(); ++k) {
    for (const auto& obs : window[k].observations) {
      auto it = points.find(obs.point);
      if (it == points.end()) continue;
      auto [xit, fresh] = X.emplace(obs.point, it->second.X);
      (void)fresh;
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<Reprojection, 2, 6, 3>(new Reprojection(camera, obs.uv)),
                               &pixel_loss, poses[k].v, xit->second.data());
      ++out.residuals;
      const MapPoint& mp = it->second;
      if (use_ground && mp.ground && mp.ground_kf == window[k].id && window[k].has_ground) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<GroundHeight, 1, 6, 3>(
                                     new GroundHeight(window[k].ground_down, config.camera_height, config.ground_sigma)),
                                 &height_loss, poses[k].v, xit->second.data());
        ++out.ground_residuals;
      }
    }
    if (use_wheel && k > 0 && std::isfinite(window[k].odometer) && std::isfinite(window[k - 1].odometer)) {
      const double d = window[k].odometer - window[k - 1].odometer;
      if (d > 0.05) {
        problem.AddResidualBlock(new ceres::AutoDiffCostFunction<WheelDistance, 1, 6, 6>(
                                     new WheelDistance(d, config.wheel_sigma * d)),
                                 nullptr, poses[k - 1].v, poses[k].v);
        ++out.wheel_residuals;
      }
    }
  }
  if (out.residuals == 0) return out;
  const bool scale_held = out.ground_residuals >= config.ground_min_points || out.wheel_residuals > 0;
  for (size_t k = 0; k < window.size(); ++k) {
    if (!problem.HasParameterBlock(poses[k].v)) continue;
    if (k == 0 || (k == 1 && !scale_held)) problem.SetParameterBlockConstant(poses[k].v);
  }
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::DENSE_SCHUR;
  options.max_num_iterations = config.ba_iterations;
  options.num_threads = 1;
  options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  for (size_t k = 0; k < window.size(); ++k) window[k].odom_to_camera = fromParams(poses[k]);
  for (auto& [id, x] : X) points[id].X = x;
  // Observations that stay far off after the solve are outliers: drop them.
  const double max_px = 3.0 * config.huber_px;
  for (size_t k = 0; k < window.size(); ++k) {
    const Eigen::Isometry3d c2w = window[k].odom_to_camera.inverse();
    auto& obs = window[k].observations;
    const size_t before = obs.size();
    obs.erase(std::remove_if(obs.begin(), obs.end(),
                             [&](const Keyframe::Observation& o) {
                               auto it = points.find(o.point);
                               if (it == points.end()) return true;
                               const Eigen::Vector3d p = c2w * it->second.X;
                               return p.z() <= 0 || (Eigen::Vector2d(camera.fx * p.x() / p.z() + camera.cx,
                                                                     camera.fy * p.y() / p.z() + camera.cy) -
                                                     o.uv)
                                                            .norm() > max_px;
                             }),
              obs.end());
    out.outliers_removed += static_cast<int>(before - obs.size());
  }
  out.scale_after = meanStep(window);
  return out;
}

}  // namespace ssma_vo::detail
