// The ground-plane fit: a known plane among clutter, its height and normal.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <random>

#include "ground_plane.h"

using ssma_vo::detail::fitGroundPlane;

TEST(GroundPlane, FindsTheTiltedPlaneAmongClutter) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> x(-4, 4), z(2, 8), off(-0.01, 0.01), up(0.2, 3.0);
  // Plane 0.9 m below the camera, tilted 2 degrees about the camera's x axis (a slope ahead).
  const Eigen::Vector3d down = Eigen::AngleAxisd(2 * M_PI / 180, Eigen::Vector3d::UnitX()) * Eigen::Vector3d::UnitY();
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 200; ++i) {
    Eigen::Vector3d p(x(rng), 0, z(rng));
    p.y() = (0.9 - down.x() * p.x() - down.z() * p.z()) / down.y() + off(rng);
    pts.push_back(p);
  }
  for (int i = 0; i < 80; ++i) {  // rocks and trunks above the ground
    Eigen::Vector3d p(x(rng), 0, z(rng));
    p.y() = (0.9 - down.x() * p.x() - down.z() * p.z()) / down.y() - up(rng);
    pts.push_back(p);
  }
  const auto plane = fitGroundPlane(pts, Eigen::Vector3d::UnitY(), 12.0, 15.0, 0.04, 12);
  ASSERT_TRUE(plane.ok);
  EXPECT_NEAR(plane.height, 0.9, 0.005);
  EXPECT_LT(std::acos(std::min(1.0, plane.down.dot(down))), 0.3 * M_PI / 180);
  EXPECT_GE(plane.inliers.size(), 195u);
  EXPECT_LE(plane.inliers.size(), 205u);
}

TEST(GroundPlane, RefusesAWall) {
  // Points on a vertical plane are not ground, however many.
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 100; ++i) pts.emplace_back(-2.0 + 0.04 * i, 0.1 + 0.005 * (i % 20), 5.0);
  EXPECT_FALSE(fitGroundPlane(pts, Eigen::Vector3d::UnitY(), 12.0, 15.0, 0.04, 12).ok);
}
