#include "two_view.h"

#include <algorithm>
#include <cmath>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>

namespace ssma_vo::detail {

bool triangulate(const Eigen::Isometry3d& odom_to_a, const Eigen::Isometry3d& odom_to_b, const Eigen::Vector2d& uv_a,
                 const Eigen::Vector2d& uv_b, const PinholeCamera& camera, double min_parallax_deg, double max_px,
                 Eigen::Vector3d* X, double* parallax_deg) {
  const Eigen::Vector3d ra = odom_to_a.linear() * ray(camera, uv_a);
  const Eigen::Vector3d rb = odom_to_b.linear() * ray(camera, uv_b);
  const double cos_parallax = ra.dot(rb);
  if (cos_parallax > std::cos(min_parallax_deg * M_PI / 180.0)) return false;
  // Midpoint of the closest points of the two rays: c_a + s ra ~ c_b + t rb.
  const Eigen::Vector3d ca = odom_to_a.translation(), cb = odom_to_b.translation();
  const Eigen::Vector3d w = ca - cb;
  const double b = ra.dot(rb), d = ra.dot(w), e = rb.dot(w);
  const double denom = 1.0 - b * b;
  if (denom < 1e-12) return false;
  const double s = (b * e - d) / denom, t = (e - b * d) / denom;
  if (s <= 0 || t <= 0) return false;
  const Eigen::Vector3d p = 0.5 * ((ca + s * ra) + (cb + t * rb));
  for (const auto& [pose, uv] : {std::pair{odom_to_a, uv_a}, std::pair{odom_to_b, uv_b}}) {
    const Eigen::Vector3d pc = pose.inverse() * p;
    if (pc.z() <= 1e-6) return false;
    if ((project(camera, pc) - uv).norm() > max_px) return false;
  }
  *X = p;
  if (parallax_deg) *parallax_deg = std::acos(std::clamp(cos_parallax, -1.0, 1.0)) * 180.0 / M_PI;
  return true;
}

TwoViewResult initialise(const std::vector<Eigen::Vector2d>& uv1, const std::vector<Eigen::Vector2d>& uv2,
                         const PinholeCamera& camera, double ransac_px, double min_parallax_deg) {
  TwoViewResult out;
  if (uv1.size() < 8 || uv1.size() != uv2.size()) return out;
  std::vector<cv::Point2d> p1, p2;
  for (size_t i = 0; i < uv1.size(); ++i) {
    p1.emplace_back(uv1[i].x(), uv1[i].y());
    p2.emplace_back(uv2[i].x(), uv2[i].y());
  }
  const cv::Mat K = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  cv::Mat mask;
  const cv::Mat E = cv::findEssentialMat(p1, p2, K, cv::RANSAC, 0.999, ransac_px, mask);
  if (E.rows != 3 || E.cols != 3) return out;  // several solutions stacked: degenerate
  cv::Mat R, t;
  const int good = cv::recoverPose(E, p1, p2, K, R, t, mask);
  if (good < 8) return out;
  Eigen::Matrix3d R21;
  Eigen::Vector3d t21;
  cv::cv2eigen(R, R21);
  cv::cv2eigen(t, t21);
  // recoverPose gives x2 = R x1 + t: camera 1 -> camera 2. Camera 2's pose in camera 1:
  Eigen::Isometry3d points_1_to_2 = Eigen::Isometry3d::Identity();
  points_1_to_2.linear() = R21;
  points_1_to_2.translation() = t21.normalized();
  const Eigen::Isometry3d first_to_second = points_1_to_2.inverse();
  std::vector<double> parallax;
  for (size_t i = 0; i < uv1.size(); ++i) {
    if (!mask.at<uchar>(static_cast<int>(i))) continue;
    Eigen::Vector3d X;
    if (!triangulate(Eigen::Isometry3d::Identity(), first_to_second, uv1[i], uv2[i], camera, min_parallax_deg,
                     2.0 * ransac_px, &X))
      continue;
    const Eigen::Vector3d r1 = X.normalized(), r2 = (X - first_to_second.translation()).normalized();
    parallax.push_back(std::acos(std::clamp(r1.dot(r2), -1.0, 1.0)) * 180.0 / M_PI);
    out.index.push_back(static_cast<int>(i));
    out.points.push_back(X);
  }
  out.inliers = good;
  if (!parallax.empty()) {
    std::nth_element(parallax.begin(), parallax.begin() + parallax.size() / 2, parallax.end());
    out.median_parallax_deg = parallax[parallax.size() / 2];
  }
  out.first_to_second = first_to_second;
  out.ok = !out.points.empty();
  return out;
}

}  // namespace ssma_vo::detail
