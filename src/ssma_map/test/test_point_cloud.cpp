// Point-cloud insertion: OctoMap's ray model, NaN handling, maximum range.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <cmath>
#include <random>

#include "ssma_map/point_cloud_integrator.h"

using namespace ssma_map;

namespace {

// A sensor 1 m above wavy ground and points on the ground ahead of it, up to 20 m away.
std::vector<Eigen::Vector3f> groundCloud(std::mt19937& rng, const Eigen::Vector3f& origin, int n) {
  std::uniform_real_distribution<float> u(-1.0f, 1.0f), r(1.0f, 20.0f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < n; ++i) {
    const float a = 0.8f * u(rng), d = r(rng);
    const float x = origin.x() + d * std::cos(a), y = origin.y() + d * std::sin(a);
    pts.emplace_back(x, y, 0.3f * std::sin(0.4f * x) * std::cos(0.3f * y));
  }
  return pts;
}

size_t compareWithOctomap(const MobilityOcTree& tree, const octomap::OcTree& ref, size_t* leaves) {
  size_t mismatches = 0;
  *leaves = 0;
  for (auto it = ref.begin_leafs(); it != ref.end_leafs(); ++it, ++*leaves) {
    const MobilityOcTreeNode* m = tree.search(it.getKey(), it.getDepth());
    if (!m || std::fabs(m->getLogOdds() - it->getLogOdds()) > 1e-5f) ++mismatches;
  }
  return mismatches;
}

}  // namespace

TEST(PointCloudIntegrator, MatchesOctomapInsertPointCloudDiscretized) {
  for (double max_range : {-1.0, 12.0}) {
    MobilityOcTree tree(0.1);
    octomap::OcTree ref(0.1);
    PointCloudIntegrator integrator;
    std::mt19937 rng(11);
    for (int scan = 0; scan < 8; ++scan) {
      const Eigen::Vector3f origin(0.7f * scan, 0.3f * scan, 1.0f);
      const auto pts = groundCloud(rng, origin, 3000);
      integrator.insert(tree, pts[0].data(), pts.size(), 3, Eigen::Isometry3f::Identity(), origin, max_range);
      octomap::Pointcloud pc;
      for (const auto& p : pts) pc.push_back(p.x(), p.y(), p.z());
      ref.insertPointCloud(pc, octomap::point3d(origin.x(), origin.y(), origin.z()), max_range, false, true);
    }
    size_t leaves = 0;
    const size_t mismatches = compareWithOctomap(tree, ref, &leaves);
    EXPECT_GT(leaves, 50000u);
    // Rays are traced with computeRayKeys' own arithmetic, so the maps are identical.
    EXPECT_EQ(mismatches, 0u) << "max_range " << max_range;
    EXPECT_EQ(tree.size(), ref.size()) << "max_range " << max_range;
  }
}

// mark_unknown_free = false: a scan creates its endpoint voxels only; a later ray through a
// voxel the tree holds lowers it exactly as OctoMap's model does, and memory drops.
TEST(PointCloudIntegrator, WithoutMarkingUnknownFreeRaysOnlyClearKnownVoxels) {
  MobilityOcTree tree(0.1), full(0.1);
  PointCloudIntegrator integrator, full_integrator;
  std::mt19937 rng(5);
  const Eigen::Vector3f origin(0.0f, 0.0f, 1.0f);
  // Rays that all end beyond the range (free space only) leave an empty tree empty.
  const std::vector<Eigen::Vector3f> far = {{30.05f, 0.05f, 0.05f}, {0.05f, 30.05f, 0.05f}};
  integrator.insert(tree, far[0].data(), far.size(), 3, Eigen::Isometry3f::Identity(), origin, 12.0, false);
  EXPECT_EQ(tree.size(), 0u);
  EXPECT_EQ(tree.getRoot(), nullptr);
  const auto pts = groundCloud(rng, origin, 3000);
  const InsertStats st =
      integrator.insert(tree, pts[0].data(), pts.size(), 3, Eigen::Isometry3f::Identity(), origin, 12.0, false);
  ASSERT_GT(st.free_voxels, 10 * st.occupied_voxels);  // the rays crossed much unknown space ...
  size_t leaves = 0;
  for (auto it = tree.begin_leafs(); it != tree.end_leafs(); ++it, ++leaves) EXPECT_TRUE(tree.isNodeOccupied(*it));
  EXPECT_EQ(leaves, st.occupied_voxels);  // ... and created none of it

  // A post 0.5 m ahead, then seen through from another side: its voxels are lowered by one miss.
  const std::vector<Eigen::Vector3f> post = {{3.05f, 0.05f, 0.25f}, {3.05f, 0.05f, 0.35f}};
  integrator.insert(tree, post[0].data(), post.size(), 3, Eigen::Isometry3f::Identity(), origin, 12.0, false);
  const float before = tree.search(3.05, 0.05, 0.35)->getLogOdds();
  const std::vector<Eigen::Vector3f> behind = {{6.05f, 0.05f, 0.15f}};  // the ray crosses the post at 0.35
  const Eigen::Vector3f side(0.05f, 0.05f, 0.55f);
  integrator.insert(tree, behind[0].data(), behind.size(), 3, Eigen::Isometry3f::Identity(), side, 12.0, false);
  const MobilityOcTreeNode* n = tree.search(3.05, 0.05, 0.35);
  ASSERT_NE(n, nullptr);
  EXPECT_NEAR(n->getLogOdds(), std::max(before + octomap::logodds(tree.getProbMiss()), tree.getClampingThresMinLog()),
              1e-5f);
  EXPECT_EQ(tree.search(1.55, 0.05, 0.45), nullptr);  // air on that ray stays unknown

  full_integrator.insert(full, pts[0].data(), pts.size(), 3, Eigen::Isometry3f::Identity(), origin, 12.0, true);
  EXPECT_LT(2 * tree.memoryUsage(), full.memoryUsage());
}

TEST(PointCloudIntegrator, DropsNonFinitePointsAndCountsThem) {
  MobilityOcTree tree(0.1);
  PointCloudIntegrator integrator;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  // x, y, z, padding: a PointCloud2-like stride of 4 floats.
  const std::vector<float> xyz = {2.05f, 0.05f, 0.05f, 0,     nan,   1, 1,
                                  0,     3.05f, 0.05f, 0.05f, 0,     1, std::numeric_limits<float>::infinity(),
                                  0,     0,     2.05f, 0.05f, 0.05f, 0};
  const InsertStats st = integrator.insert(tree, xyz.data(), 5, 4, Eigen::Isometry3f::Identity(),
                                           Eigen::Vector3f(0.05f, 0.05f, 0.05f), 10);
  EXPECT_EQ(st.points, 5u);
  EXPECT_EQ(st.dropped_nonfinite, 2u);
  EXPECT_EQ(st.occupied_voxels, 2u);  // the duplicate endpoint counts once
  EXPECT_TRUE(tree.isNodeOccupied(tree.search(2.05, 0.05, 0.05)));
  EXPECT_TRUE(tree.isNodeOccupied(tree.search(3.05, 0.05, 0.05)));
  EXPECT_FALSE(tree.isNodeOccupied(tree.search(1.05, 0.05, 0.05)));
  // The ray to 3.05 passes the endpoint 2.05, which stays occupied (within one scan occupied
  // wins over free, as in OctoMap); nothing beyond the farthest endpoint is touched.
  EXPECT_EQ(tree.search(4.05, 0.05, 0.05), nullptr);
}

TEST(PointCloudIntegrator, RaysBeyondMaxRangeOnlyClearSpace) {
  MobilityOcTree tree(0.1);
  PointCloudIntegrator integrator;
  const std::vector<Eigen::Vector3f> pts = {{8.05f, 0.05f, 0.05f}};
  const InsertStats st = integrator.insert(tree, pts[0].data(), 1, 3, Eigen::Isometry3f::Identity(),
                                           Eigen::Vector3f(0.05f, 0.05f, 0.05f), 5.0);
  EXPECT_EQ(st.truncated, 1u);
  EXPECT_EQ(st.occupied_voxels, 0u);
  EXPECT_EQ(tree.search(8.05, 0.05, 0.05), nullptr);
  ASSERT_NE(tree.search(4.85, 0.05, 0.05), nullptr);
  EXPECT_FALSE(tree.isNodeOccupied(tree.search(4.85, 0.05, 0.05)));
}

TEST(PointCloudIntegrator, TransformsPointsIntoTheMapFrame) {
  MobilityOcTree tree(0.1);
  PointCloudIntegrator integrator;
  // A point 2 m ahead of a sensor at (10, 5, 1) facing +y.
  Eigen::Isometry3f sensor = Eigen::Isometry3f::Identity();
  sensor.translation() = Eigen::Vector3f(10.0f, 5.0f, 1.0f);
  sensor.linear() = Eigen::AngleAxisf(static_cast<float>(M_PI / 2), Eigen::Vector3f::UnitZ()).toRotationMatrix();
  const std::vector<Eigen::Vector3f> pts = {{2.0f, 0.0f, -0.95f}};
  integrator.insert(tree, pts[0].data(), 1, 3, sensor, sensor.translation(), 10.0);
  const MobilityOcTreeNode* n = tree.search(10.0, 7.0, 0.05);
  ASSERT_NE(n, nullptr);
  EXPECT_TRUE(tree.isNodeOccupied(n));
}
