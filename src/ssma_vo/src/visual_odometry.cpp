#include "ssma_vo/visual_odometry.h"

#include <chrono>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include "two_view.h"
#include "vo_impl.h"

namespace ssma_vo {

using detail::Track;

VisualOdometry::Impl::Impl(const PinholeCamera& cam, const VoConfig& cfg)
    : camera(cam),
      config(cfg),
      px_scale(cam.width > 0 ? cam.width / 320.0 : 1.0),
      checker(config),
      tracker(camera, config) {
  camera.validate("camera intrinsics");
  clahe = cv::createCLAHE(3.0, cv::Size(8, 8));
  config.validate();
  // The vehicle's down (-z of base_link) seen from the optical frame.
  nominal_down = config.base_to_camera.linear().transpose() * Eigen::Vector3d(0, 0, -1);
  pose = config.base_to_camera;
  reference_pose = pose;
}

Eigen::Isometry3d VisualOdometry::Impl::propagate(double dt, double wheel_speed, const Eigen::Vector3d& gyro) const {
  // In base_link: the last frame-to-frame motion, scaled to dt, where no sensor says better.
  const Eigen::Isometry3d& b2c = config.base_to_camera;
  const bool recent = dt <= 1.0 && motion_dt > 0;
  const Eigen::Isometry3d last = b2c * motion * b2c.inverse();
  const double k = recent ? dt / motion_dt : 0.0;
  const Eigen::AngleAxisd last_turn(last.linear());
  Eigen::Matrix3d turn = Eigen::AngleAxisd(last_turn.angle() * k, last_turn.axis()).toRotationMatrix();
  if (gyro.allFinite()) {
    const Eigen::Vector3d w = gyro * dt;
    turn = w.norm() > 1e-12 ? Eigen::AngleAxisd(w.norm(), w.normalized()).toRotationMatrix() : Eigen::Matrix3d::Identity();
  }
  Eigen::Vector3d shift = last.translation() * k;
  if (std::isfinite(wheel_speed)) {
    // Along base_link's x halfway through the turn.
    const Eigen::AngleAxisd half(turn);
    shift = Eigen::AngleAxisd(0.5 * half.angle(), half.axis()) * Eigen::Vector3d(wheel_speed * dt, 0, 0);
  }
  Eigen::Isometry3d step = Eigen::Isometry3d::Identity();
  step.linear() = turn;
  step.translation() = shift;
  return pose * b2c.inverse() * step * b2c;
}

bool VisualOdometry::Impl::trackPose(const Eigen::Isometry3d& predicted, Eigen::Isometry3d* out, int* inliers) {
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  std::vector<int> which;
  auto& tracks = tracker.tracks();
  for (int i = 0; i < static_cast<int>(tracks.size()); ++i) {
    const Track& t = tracks[i];
    if (t.point < 0) continue;
    auto it = points.find(t.point);
    if (it == points.end()) continue;
    const Eigen::Vector2d uv = tracker.undistort(t.px);
    object.emplace_back(it->second.X.x(), it->second.X.y(), it->second.X.z());
    image.emplace_back(uv.x(), uv.y());
    which.push_back(i);
  }
  *inliers = 0;
  if (static_cast<int>(object.size()) < config.min_inliers) return false;
  const cv::Mat K = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  const Eigen::Isometry3d w2c = predicted.inverse();
  Eigen::AngleAxisd aa(w2c.linear());
  Eigen::Vector3d r = aa.angle() * aa.axis();
  cv::Mat rvec = (cv::Mat_<double>(3, 1) << r.x(), r.y(), r.z());
  cv::Mat tvec = (cv::Mat_<double>(3, 1) << w2c.translation().x(), w2c.translation().y(), w2c.translation().z());
  // From the motion model's prediction first: with a map that is mostly one plane (the
  // ground), minimal-sample PnP flips between the plane's two solutions, while refining
  // from a good prediction does not. RANSAC only when the prediction is far off.
  const double inlier_px = 2.0 * config.ransac_px * px_scale;
  auto inliersAt = [&](const cv::Mat& rv, const cv::Mat& tv, double max_px) {
    std::vector<cv::Point2d> proj;
    cv::projectPoints(object, rv, tv, K, cv::noArray(), proj);
    std::vector<int> in;
    for (int i = 0; i < static_cast<int>(proj.size()); ++i)
      if (cv::norm(proj[i] - image[i]) < max_px) in.push_back(i);
    return in;
  };
  auto refineOn = [&](const std::vector<int>& in, cv::Mat& rv, cv::Mat& tv) {
    std::vector<cv::Point3d> o;
    std::vector<cv::Point2d> m;
    for (int i : in) {
      o.push_back(object[i]);
      m.push_back(image[i]);
    }
    cv::solvePnPRefineLM(o, m, K, cv::noArray(), rv, tv);
  };
  std::vector<int> in = inliersAt(rvec, tvec, 4 * inlier_px);
  if (static_cast<int>(in.size()) >= config.min_inliers) {
    refineOn(in, rvec, tvec);
    in = inliersAt(rvec, tvec, inlier_px);
    if (static_cast<int>(in.size()) >= config.min_inliers) refineOn(in, rvec, tvec);
  }
  if (static_cast<int>(in.size()) < std::max(config.min_inliers, static_cast<int>(0.5 * object.size()))) {
    cv::Mat rr = rvec.clone(), tr = tvec.clone();
    std::vector<int> rin;
    if (cv::solvePnPRansac(object, image, K, cv::noArray(), rr, tr, false, 100, config.ransac_px * px_scale, 0.99, rin,
                           cv::SOLVEPNP_AP3P) &&
        rin.size() > in.size()) {
      refineOn(rin, rr, tr);
      rvec = rr;
      tvec = tr;
      in = inliersAt(rvec, tvec, inlier_px);
    }
  }
  if (static_cast<int>(in.size()) < config.min_inliers) return false;
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  Eigen::Matrix3d Re;
  cv::cv2eigen(R, Re);
  Eigen::Isometry3d w2c_new = Eigen::Isometry3d::Identity();
  w2c_new.linear() = Re;
  w2c_new.translation() = Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  // Outlier tracks leave.
  std::vector<char> keep(tracks.size(), 1);
  for (int i : which) keep[i] = 0;
  for (int i : in) keep[which[i]] = 1;
  std::vector<Track> kept;
  for (size_t i = 0; i < tracks.size(); ++i)
    if (keep[i]) kept.push_back(tracks[i]);
  tracks.swap(kept);
  *inliers = static_cast<int>(in.size());
  *out = w2c_new.inverse();
  return true;
}

void VisualOdometry::Impl::finish(FrameResult* r, const Eigen::Isometry3d& odom_to_camera, double dt, bool visual) {
  const Eigen::Isometry3d base_prev = pose * config.base_to_camera.inverse();
  const Eigen::Isometry3d base_now = odom_to_camera * config.base_to_camera.inverse();
  const Eigen::Isometry3d step = base_prev.inverse() * base_now;
  if (dt > 0) {
    r->velocity = step.translation() / dt;
    const Eigen::AngleAxisd aa(step.linear());
    r->angular_velocity = aa.axis() * aa.angle() / dt;
  }
  // Odometry covariance grows with the distance and the turn: a few per cent of each step
  // while tracking, far more while the pose is only propagated.
  const double d = step.translation().norm(), turn = detail::rotationAngle(step.linear());
  const double rel = visual ? 0.02 : 0.3;
  const double pos_var = std::pow(rel * d, 2) + (visual ? 1e-8 : 1e-4 * dt);
  const double rot_var = std::pow(rel * turn + (visual ? 2e-4 : 5e-3) * d, 2) + (visual ? 1e-10 : 1e-6 * dt);
  for (int i = 0; i < 3; ++i) {
    covariance(i, i) += pos_var;
    covariance(3 + i, 3 + i) += rot_var;
  }
  if (dt > 0 && d < 0.5 && visual) {
    motion = pose.inverse() * odom_to_camera;
    motion_dt = dt;
  }
  pose = odom_to_camera;
  r->odom_to_camera = odom_to_camera;
  r->odom_to_base = base_now;
  r->covariance = covariance;
  r->visual = visual;
  r->ground_points = last_ground_points;
  r->scale_correction = last_scale_correction;
}

FrameResult VisualOdometry::Impl::process(const FrameInput& frame) {
  const auto t0 = std::chrono::steady_clock::now();
  FrameResult r;
  ++stats.frames;
  auto done = [&](TrackStatus status) {
    r.status = status;
    r.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    stats.total_ms += r.ms;
    if (!r.issue.empty()) ++stats.issues[r.issue];
    switch (status) {
      case TrackStatus::kTracking: ++stats.tracking; break;
      case TrackStatus::kStill: ++stats.still; break;
      case TrackStatus::kInitializing: ++stats.initializing; break;
      case TrackStatus::kLost: ++stats.lost; break;
      case TrackStatus::kRejected: ++stats.rejected; break;
    }
    return r;
  };
  auto reject = [&](const std::string& issue) {
    r.issue = issue;
    r.odom_to_camera = pose;
    r.odom_to_base = pose * config.base_to_camera.inverse();
    r.covariance = covariance;
    return done(TrackStatus::kRejected);
  };
  // Inputs that say nothing about motion are refused before they touch the state.
  if (frame.image.empty()) return reject("empty image");
  if (frame.image.type() != CV_8UC1 && frame.image.type() != CV_8UC3) return reject("unsupported image type");
  if (!std::isfinite(frame.stamp)) return reject("stamp not finite");
  if (last_stamp >= 0 && frame.stamp <= last_stamp) return reject("stamp went backwards");
  // A gap is frames that never came, whatever becomes of this one.
  const std::string gap = checker.checkGap(frame.stamp);
  if ((camera.width > 0 && frame.image.cols != camera.width) || (camera.height > 0 && frame.image.rows != camera.height))
    return reject("wrong image size");
  const double dt = last_stamp >= 0 ? frame.stamp - last_stamp : 0;
  cv::Mat grey;
  if (frame.image.channels() == 3) cv::cvtColor(frame.image, grey, frame.bgr ? cv::COLOR_BGR2GRAY : cv::COLOR_RGB2GRAY);
  else grey = frame.image;
  // The wheels run whether or not the frame is usable.
  if (std::isfinite(frame.wheel_speed)) {
    wheel_seen = true;
    odometer += std::abs(frame.wheel_speed) * dt;
  }
  // What carries the pose of a frame not tracked: the wheels, unless faster than the vehicle
  // can go (spinning in mud or snow: the pose is held, its rotation from the gyro).
  const auto untracked = [&]() {
    double wheels = frame.wheel_speed;
    if (config.wheel_max_speed > 0 && std::abs(wheels) > config.wheel_max_speed) {
      ++stats.wheel_spin;
      wheels = 0.0;
    }
    return propagate(dt, wheels, frame.gyro);
  };
  const std::string quality = checker.check(grey);
  if (!quality.empty()) {
    last_stamp = frame.stamp;
    r.issue = quality;
    finish(&r, untracked(), dt, false);
    return done(TrackStatus::kRejected);
  }
  r.issue = gap;
  last_stamp = frame.stamp;
  // Contrast-limited equalisation brings out the faint texture of dark or hazy ground,
  // where the plain image has too little for corners to be found or followed.
  if (config.equalize) {
    cv::Mat eq;
    clahe->apply(grey, eq);
    grey = eq;
  }
  const double flow = tracker.track(grey);
  r.tracked = static_cast<int>(tracker.tracks().size());

  if (first_frame) {
    first_frame = false;
    pose = initial_base * config.base_to_camera;
    resetMap(pose);
    finish(&r, pose, 0, true);
    r.tracked = static_cast<int>(tracker.tracks().size());
    r.reinitialised = r.keyframe = has_map;
    return done(has_map ? TrackStatus::kTracking : TrackStatus::kInitializing);
  }

  const bool still = flow < config.still_px * px_scale;
  if (!has_map) {
    Eigen::Isometry3d now;
    if (tryInitialise(frame.stamp, &now)) {
      r.reinitialised = true;
      r.keyframe = true;
      finish(&r, now, dt, true);
      return done(TrackStatus::kTracking);
    }
    if (still) {
      finish(&r, pose, dt, true);
      return done(TrackStatus::kStill);
    }
    finish(&r, untracked(), dt, false);
    return done(TrackStatus::kInitializing);
  }

  if (still) {
    // Standing: hold the pose rather than let PnP noise walk it.
    int tracked_points = 0;
    for (const Track& t : tracker.tracks()) tracked_points += t.point >= 0;
    if (tracked_points >= config.min_inliers) {
      r.inliers = tracked_points;
      finish(&r, pose, dt, true);
      return done(TrackStatus::kStill);
    }
  }
  Eigen::Isometry3d now;
  if (!trackPose(propagate(dt, std::numeric_limits<double>::quiet_NaN(), frame.gyro), &now, &r.inliers)) {
    ++stats.tracking_losses;
    const Eigen::Isometry3d guess = untracked();
    resetMap(guess);
    if (r.issue.empty()) r.issue = "tracking lost";
    finish(&r, guess, dt, false);
    return done(TrackStatus::kLost);
  }
  int tracked_points = 0;
  for (const Track& t : tracker.tracks()) tracked_points += t.point >= 0;
  if (needKeyframe(frame.stamp, medianFlowSince(false), tracked_points)) {
    addKeyframe(frame.stamp, &now);
    r.keyframe = true;
  }
  r.tracked = static_cast<int>(tracker.tracks().size());
  // Tracked, but the keyframe found few corners to renew its tracks: said, not refused.
  if (r.keyframe && r.issue.empty() && tracker.cornersFound() < config.min_corners) r.issue = "textureless frame";
  finish(&r, now, dt, true);
  return done(TrackStatus::kTracking);
}

VisualOdometry::VisualOdometry(const PinholeCamera& camera, const VoConfig& config)
    : impl_(std::make_unique<Impl>(camera, config)) {}
VisualOdometry::~VisualOdometry() = default;

void VisualOdometry::setInitialPose(const Eigen::Isometry3d& odom_to_base) {
  impl_->initial_base = odom_to_base;
  impl_->pose = odom_to_base * impl_->config.base_to_camera;
}

FrameResult VisualOdometry::process(const FrameInput& frame) { return impl_->process(frame); }

std::vector<Eigen::Vector3d> VisualOdometry::localPoints() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(impl_->points.size());
  for (const auto& [id, p] : impl_->points) out.push_back(p.X);
  return out;
}

const VoStats& VisualOdometry::stats() const { return impl_->stats; }
const PinholeCamera& VisualOdometry::camera() const { return impl_->camera; }
const VoConfig& VisualOdometry::config() const { return impl_->config; }

}  // namespace ssma_vo
