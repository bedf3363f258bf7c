// A synthetic camera on a textured ground plane for the core's tests: images rendered by
// the plane's homography, with fog beyond a range (like the simulator's), and the true
// camera poses.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <random>

#include "ssma_vo/camera.h"

namespace ssma_vo::test {

/// camera_optical_frame in base_link: at (x, 0, z), looking along base x, pitched down.
inline Eigen::Isometry3d mountPose(double x, double z, double pitch_down) {
  Eigen::Matrix3d link_to_optical;
  link_to_optical << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // optical z = link x, optical x = -link y
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(pitch_down, Eigen::Vector3d::UnitY()).toRotationMatrix() * link_to_optical;
  T.translation() = Eigen::Vector3d(x, 0, z);
  return T;
}

/// Ground plane z = 0 covered by a multi-octave noise texture of `size_m` metres.
class GroundScene {
 public:
  GroundScene(const PinholeCamera& camera, double size_m = 60.0, double res = 0.02, double fog_m = 20.0, int seed = 3)
      : camera_(camera), res_(res), fog_m_(fog_m) {
    const int n = static_cast<int>(size_m / res);
    texture_ = cv::Mat(n, n, CV_32F, cv::Scalar(0));
    std::mt19937 rng(seed);
    std::normal_distribution<float> noise(0.f, 1.f);
    // Octaves from 2 cm to 64 cm: texture at every distance the camera sees.
    for (int octave = 0; octave < 6; ++octave) {
      const int m = std::max(8, n >> octave);
      cv::Mat layer(m, m, CV_32F);
      for (int r = 0; r < m; ++r)
        for (int c = 0; c < m; ++c) layer.at<float>(r, c) = noise(rng);
      cv::Mat up;
      cv::resize(layer, up, texture_.size(), 0, 0, cv::INTER_CUBIC);
      texture_ += up * (0.6f + 0.15f * octave);
    }
    cv::GaussianBlur(texture_, texture_, cv::Size(0, 0), 1.0);
    cv::normalize(texture_, texture_, 30, 220, cv::NORM_MINMAX);
    texture_.convertTo(texture_, CV_8U);
    origin_ = -0.5 * size_m;
  }

  /// The grey image of a camera at `odom_to_camera` (optical frame), ground z = 0.
  cv::Mat render(const Eigen::Isometry3d& odom_to_camera) const {
    const Eigen::Isometry3d w2c = odom_to_camera.inverse();
    Eigen::Matrix3d A;  // texture pixel -> world (x, y, 1)
    A << res_, 0, origin_, 0, res_, origin_, 0, 0, 1;
    Eigen::Matrix3d P;
    P.col(0) = w2c.linear().col(0);
    P.col(1) = w2c.linear().col(1);
    P.col(2) = w2c.translation();
    const Eigen::Matrix3d H = camera_.K() * P * A;
    cv::Mat Hcv(3, 3, CV_64F);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) Hcv.at<double>(r, c) = H(r, c);
    cv::Mat img;
    cv::warpPerspective(texture_, img, Hcv, cv::Size(camera_.width, camera_.height), cv::INTER_LINEAR,
                        cv::BORDER_CONSTANT, cv::Scalar(128));
    // Sky above the horizon and fog beyond fog_m: one grey, as the simulator's haze.
    const Eigen::Vector3d down_c = w2c.linear() * Eigen::Vector3d(0, 0, -1);
    const double height = odom_to_camera.translation().z();
    for (int v = 0; v < img.rows; ++v) {
      for (int u = 0; u < img.cols; ++u) {
        const Eigen::Vector3d ray((u - camera_.cx) / camera_.fx, (v - camera_.cy) / camera_.fy, 1.0);
        const double c = down_c.dot(ray);
        if (c <= 0 || height / c * ray.norm() > fog_m_) img.at<uchar>(v, u) = 150;
      }
    }
    return img;
  }

 private:
  PinholeCamera camera_;
  double res_, fog_m_, origin_;
  cv::Mat texture_;
};

/// The simulator's camera: 320x240, 60 deg horizontal field of view.
inline PinholeCamera simCamera() {
  PinholeCamera c;
  c.width = 320;
  c.height = 240;
  c.fx = c.fy = 160.0 / std::tan(30.0 * M_PI / 180.0);
  c.cx = 160;
  c.cy = 120;
  return c;
}

}  // namespace ssma_vo::test
