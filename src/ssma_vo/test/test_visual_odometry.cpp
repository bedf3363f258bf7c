// The visual odometry on a rendered ground plane with known motion: metric scale from the
// camera height, pose error, initialisation without the ground (essential matrix), a start beyond the wheels, bad frames.
#include <gtest/gtest.h>

#include "ssma_vo/visual_odometry.h"
#include "synthetic_scene.h"

using namespace ssma_vo;

namespace {

constexpr double kPitch = 0.0253;  // rad: the simulator's camera mount (config/sensors.yaml)

struct Drive {
  std::vector<Eigen::Isometry3d> base;  //!< true odom -> base_link per frame
  std::vector<FrameResult> results;
};

/// Base poses of a drive at `speed` m/s turning at `yaw_rate` rad/s, 10 Hz, from the origin.
std::vector<Eigen::Isometry3d> arc(int frames, double speed, double yaw_rate) {
  std::vector<Eigen::Isometry3d> out;
  double x = 0, y = 0, yaw = 0;
  for (int i = 0; i < frames; ++i) {
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation() = Eigen::Vector3d(x, y, 0);
    out.push_back(T);
    x += speed * 0.1 * std::cos(yaw);
    y += speed * 0.1 * std::sin(yaw);
    yaw += yaw_rate * 0.1;
  }
  return out;
}

VoConfig simConfig(ScaleSource scale = ScaleSource::kGround) {
  VoConfig c;
  c.base_to_camera = test::mountPose(0.6, 0.95, kPitch);
  c.camera_height = 0.95;
  c.scale_source = scale;
  return c;
}

Drive run(VisualOdometry& vo, const test::GroundScene& scene, const std::vector<Eigen::Isometry3d>& base,
          const VoConfig& config, double wheel_speed = std::numeric_limits<double>::quiet_NaN()) {
  Drive d;
  d.base = base;
  for (size_t i = 0; i < base.size(); ++i) {
    FrameInput f;
    f.stamp = 0.1 * static_cast<double>(i);
    f.image = scene.render(base[i] * config.base_to_camera);
    f.wheel_speed = wheel_speed;
    d.results.push_back(vo.process(f));
  }
  return d;
}

double pathLength(const std::vector<Eigen::Vector3d>& p) {
  double s = 0;
  for (size_t i = 1; i < p.size(); ++i) s += (p[i] - p[i - 1]).norm();
  return s;
}

}  // namespace

TEST(VisualOdometry, GroundScaleGivesMetricPosesOnAnArc) {
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  const VoConfig config = simConfig();
  VisualOdometry vo(cam, config);
  const Drive d = run(vo, scene, arc(200, 1.0, 0.08), config);
  std::vector<Eigen::Vector3d> est, truth;
  for (size_t i = 0; i < d.base.size(); ++i) {
    est.push_back(d.results[i].odom_to_base.translation());
    truth.push_back(d.base[i].translation());
  }
  // Scale: the distance the odometry says over the distance driven (19.9 m), within 2 %.
  const double scale = (est.back() - est.front()).norm() / (truth.back() - truth.front()).norm();
  EXPECT_NEAR(scale, 1.0, 0.02);
  // Pose: end position within 2.5 % of the path, heading within 4 degrees (measured: 1.5 %
  // and 3.3 degrees; the heading drifts more than the position).
  const double path = pathLength(truth);
  EXPECT_LT((est.back() - truth.back()).norm(), 0.025 * path) << "end at " << est.back().transpose() << ", truth "
                                                              << truth.back().transpose();
  const double yaw_error = Eigen::AngleAxisd(d.results.back().odom_to_base.linear().transpose() * d.base.back().linear()).angle();
  EXPECT_LT(yaw_error, 4 * M_PI / 180.0);
  const VoStats& s = vo.stats();
  EXPECT_EQ(s.tracking_losses, 0);
  EXPECT_EQ(s.tracking + s.still, s.frames) << "every frame tracked";
  EXPECT_GT(s.keyframes, 5);
}

TEST(VisualOdometry, StandingStillHoldsThePose) {
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  const VoConfig config = simConfig();
  VisualOdometry vo(cam, config);
  const Drive d = run(vo, scene, arc(30, 0.0, 0.0), config);
  for (const FrameResult& r : d.results) EXPECT_LT(r.odom_to_base.translation().norm(), 1e-6);
  EXPECT_EQ(d.results.back().status, TrackStatus::kStill);
}

TEST(VisualOdometry, StartsFromTheInitialPose) {
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  const VoConfig config = simConfig();
  VisualOdometry vo(cam, config);
  Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
  start.translation() = Eigen::Vector3d(3, -2, 0);
  start.linear() = Eigen::AngleAxisd(0.7, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  vo.setInitialPose(start);
  std::vector<Eigen::Isometry3d> base = arc(60, 1.0, 0.0);
  for (auto& b : base) b = start * b;
  const Drive d = run(vo, scene, base, config);
  EXPECT_LT((d.results.front().odom_to_base.translation() - start.translation()).norm(), 1e-9);
  // 5.9 m driven: within 6 % (measured 0.33 m; a start pose applied wrongly is metres off).
  EXPECT_LT((d.results.back().odom_to_base.translation() - base.back().translation()).norm(), 0.36);
}

TEST(VisualOdometry, WheelScaleWithoutTheGround) {
  // Scale from the wheels alone: the two-view initialisation and the wheel residuals.
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  const VoConfig config = simConfig(ScaleSource::kWheel);
  VisualOdometry vo(cam, config);
  const Drive d = run(vo, scene, arc(150, 1.0, 0.05), config, 1.0);
  const double travelled = (d.base.back().translation() - d.base.front().translation()).norm();
  const double est = (d.results.back().odom_to_base.translation() - d.results.front().odom_to_base.translation()).norm();
  EXPECT_NEAR(est / travelled, 1.0, 0.05);
  EXPECT_GE(vo.stats().initialisations, 1);
}

TEST(VisualOdometry, BadFramesAreNamedAndTrackingGoesOn) {
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  const VoConfig config = simConfig();
  VisualOdometry vo(cam, config);
  const std::vector<Eigen::Isometry3d> base = arc(80, 1.0, 0.0);
  std::vector<std::string> issues;
  for (size_t i = 0; i < base.size(); ++i) {
    FrameInput f;
    f.stamp = 0.1 * static_cast<double>(i);
    f.image = scene.render(base[i] * config.base_to_camera);
    if (i == 20) f.image = cv::Mat(240, 320, CV_8U, cv::Scalar(0));
    if (i == 25) f.image = cv::Mat(240, 320, CV_8U, cv::Scalar(100));
    if (i == 30) f.image = cv::Mat(240, 320, CV_8U, cv::Scalar(255));
    if (i == 40) f.image = cv::Mat(120, 160, CV_8U, cv::Scalar(100));
    if (i == 50) f.stamp = 0.1 * 45;  // went backwards
    if (i == 55) cv::GaussianBlur(f.image, f.image, cv::Size(0, 0), 6.0);
    if (i >= 61 && i <= 63) continue;  // dropped
    const FrameResult r = vo.process(f);
    if (!r.issue.empty()) issues.push_back(std::to_string(i) + ":" + r.issue);
  }
  // Frame 50's stamp is refused, so frame 51 comes two periods after frame 49: a gap.
  const std::vector<std::string> want = {"20:black frame",          "25:textureless frame", "30:saturated frame", "40:wrong image size",
                                         "50:stamp went backwards", "51:frames dropped", "55:blurred frame",
                                         "64:frames dropped"};
  EXPECT_EQ(issues, want);
  EXPECT_EQ(vo.stats().rejected, 6);
  EXPECT_EQ(vo.stats().tracking_losses, 0);
}

TEST(VisualOdometry, RefusesBadIntrinsicsAndConfig) {
  PinholeCamera cam = test::simCamera();
  cam.fx = -1;
  EXPECT_THROW(VisualOdometry(cam, simConfig()), IntrinsicsError);
  VoConfig config = simConfig();
  config.window = 1;
  try {
    VisualOdometry vo(test::simCamera(), config);
    FAIL() << "window 1 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("window"), std::string::npos) << e.what();
  }
}

TEST(VisualOdometry, AStartBeyondTheWheelsIsRefused) {
  // The wheels say a tenth of the motion: a two-view start scaled by the ground moves ten times
  // their distance, and is refused while the check is on (init_wheel_ratio), taken when off.
  const PinholeCamera cam = test::simCamera();
  const test::GroundScene scene(cam);
  VoConfig config = simConfig();
  config.ground_max_depth = 5.0;  // no ground corner within 2.5 m (the view starts at 2.65 m) to start on one frame
  VisualOdometry checked(cam, config);
  run(checked, scene, arc(40, 1.0, 0.0), config, 0.1);
  config.init_wheel_ratio = 0.0;
  VisualOdometry unchecked(cam, config);
  run(unchecked, scene, arc(40, 1.0, 0.0), config, 0.1);
  EXPECT_GT(checked.stats().starts_beyond_wheels, 0);
  EXPECT_EQ(checked.stats().initialisations, 0);
  EXPECT_EQ(unchecked.stats().starts_beyond_wheels, 0);
  EXPECT_GE(unchecked.stats().initialisations, 1);
}

TEST(VisualOdometry, WheelsSpinningFasterThanTheVehicleCanGoHoldThePose) {
  // Nothing to track (black frames, a camera in the mud): the wheels carry the pose, unless they
  // turn faster than wheel_max_speed: spinning, the vehicle stuck, the pose held.
  const PinholeCamera cam = test::simCamera();
  const VoConfig config = simConfig();
  const auto drive = [&](const VoConfig& c, double wheel_speed) {
    VisualOdometry vo(cam, c);
    FrameResult r;
    for (int i = 0; i < 20; ++i) {
      FrameInput f;
      f.stamp = 0.1 * i;
      f.image = cv::Mat(240, 320, CV_8U, cv::Scalar(0));
      f.wheel_speed = wheel_speed;
      r = vo.process(f);
    }
    return std::make_pair(r.odom_to_base.translation().norm(), vo.stats().wheel_spin);
  };
  const auto [spinning, spun] = drive(config, 6.0);  // twice the vehicle's 3 m/s
  EXPECT_LT(spinning, 1e-9);
  EXPECT_EQ(spun, 20);
  const auto [rolling, rolled] = drive(config, 2.0);
  EXPECT_NEAR(rolling, 2.0 * 1.9, 1e-6);  // 19 periods of 0.1 s at 2 m/s
  EXPECT_EQ(rolled, 0);
  VoConfig unchecked = config;
  unchecked.wheel_max_speed = 0.0;
  EXPECT_NEAR(drive(unchecked, 6.0).first, 6.0 * 1.9, 1e-6);
}
