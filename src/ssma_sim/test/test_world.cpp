#include <gtest/gtest.h>
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <opencv2/imgcodecs.hpp>
#include <set>
#include <yaml-cpp/yaml.h>

#include "sim_test_utils.h"
#include "ssma_sim/ground_truth_io.h"
#include "ssma_sim/world.h"

using namespace ssma_sim;

namespace {
World generate(uint64_t seed, int steep_mounds = -1) {
  SimulatorConfig c = test::projectConfig();
  c.world.seed = seed;
  if (steep_mounds >= 0) c.world.steep_mounds = steep_mounds;
  return TerrainGenerator(c.world, c.terrain_types).generate();
}

// Largest slope (deg) and area (m^2) steeper than `limit_deg`, sampled every 0.5 m.
std::pair<double, double> slopes(const World& w, double limit_deg) {
  double steep_area = 0.0, max_slope = 0.0;
  for (double y = w.minY(); y <= w.maxY(); y += 0.5)
    for (double x = w.minX(); x <= w.maxX(); x += 0.5) {
      const double s = w.slope(x, y) * 180.0 / M_PI;
      max_slope = std::max(max_slope, s);
      if (s > limit_deg) steep_area += 0.25;
    }
  return {max_slope, steep_area};
}
}  // namespace

TEST(World, SameSeedSameWorld) {
  const World a = generate(7), b = generate(7);
  EXPECT_EQ(a.fingerprint(), b.fingerprint());
  EXPECT_EQ(a.heights, b.heights);
  EXPECT_EQ(a.patch_of, b.patch_of);
  ASSERT_EQ(a.obstacles.size(), b.obstacles.size());
  for (size_t i = 0; i < a.obstacles.size(); ++i) EXPECT_EQ(a.obstacles[i].position, b.obstacles[i].position);
  EXPECT_EQ(a.lighting.sun_direction, b.lighting.sun_direction);
}

TEST(World, OtherSeedOtherWorld) {
  const World a = generate(7), b = generate(8);
  EXPECT_NE(a.fingerprint(), b.fingerprint());
  EXPECT_NE(a.heights, b.heights);
  EXPECT_NE(a.lighting.sun_direction, b.lighting.sun_direction);
}

TEST(World, DefaultSizeAndGentleHills) {
  const World w = generate(1);
  EXPECT_GE(w.maxX() - w.minX(), 100.0 - 1e-9);
  EXPECT_GE(w.maxY() - w.minY(), 100.0 - 1e-9);
  // world.yaml: hills gentle enough that the terrain, not the slope, sets the accelerator
  // (at most ~6 deg), and no steep mounds; still rolling ground, not a flat plate.
  const auto [max_slope, steep_area] = slopes(w, 10.0);
  EXPECT_LT(max_slope, 10.0);
  EXPECT_GT(max_slope, 1.0);
  const auto [lo, hi] = std::minmax_element(w.heights.begin(), w.heights.end());
  EXPECT_GT(*hi - *lo, 0.5);
}

TEST(World, SteepMoundsAreUnclimbable) {
  // Some ground steeper than 30 degrees (the motor gives up near 21).
  const auto [max_slope, steep_area] = slopes(generate(1, 5), 30.0);
  EXPECT_GT(max_slope, 30.0);
  EXPECT_GT(steep_area, 20.0) << "m^2 of ground steeper than 30 deg";
}

TEST(World, PatchParametersInsideConfiguredRanges) {
  const World w = generate(3);
  ASSERT_EQ(w.types.size(), 6u);
  for (const Patch& p : w.patches) {
    const TerrainType& t = w.types[p.type];
    EXPECT_TRUE(t.friction.contains(p.friction)) << t.name;
    EXPECT_TRUE(t.roughness_granularity.contains(p.granularity)) << t.name;
    EXPECT_TRUE(t.roughness_amplitude.contains(p.amplitude)) << t.name;
    EXPECT_TRUE(t.sinkage.contains(p.sinkage)) << t.name;
    EXPECT_TRUE(t.rolling_resistance.contains(p.rolling_resistance)) << t.name;
  }
  // Every type appears, and covers a real share of the world.
  std::vector<int> count(6, 0);
  for (uint16_t id : w.patch_of) ++count[w.patches[id].type];
  for (int t = 0; t < 6; ++t) EXPECT_GT(count[t], static_cast<int>(w.patch_of.size() / 30)) << w.types[t].name;
}

TEST(World, ConfiguredTypesFollowThePaper) {
  // Section II.A: low mu < 0.3 and deformable; medium 0.3-0.7, granularity 0.01-0.2 m,
  // amplitude 0.02-0.3 m; high mu > 0.7, granularity < 0.01 m, amplitude < 0.02 m.
  const SimulatorConfig c = test::projectConfig();
  std::multiset<Mobility> classes;
  for (const TerrainType& t : c.terrain_types) {
    classes.insert(t.mobility);
    switch (t.mobility) {
      case Mobility::Low:
        EXPECT_LT(t.friction.max, 0.3) << t.name;
        EXPECT_GT(t.sinkage.min, 0.0) << t.name;
        break;
      case Mobility::Medium:
        EXPECT_GE(t.friction.min, 0.3) << t.name;
        EXPECT_LE(t.friction.max, 0.7) << t.name;
        EXPECT_GE(t.roughness_granularity.min, 0.01) << t.name;
        EXPECT_LE(t.roughness_granularity.max, 0.2) << t.name;
        EXPECT_GE(t.roughness_amplitude.min, 0.02) << t.name;
        EXPECT_LE(t.roughness_amplitude.max, 0.3) << t.name;
        break;
      case Mobility::High:
        EXPECT_GT(t.friction.min, 0.7) << t.name;
        EXPECT_LT(t.roughness_granularity.max, 0.01) << t.name;
        EXPECT_LT(t.roughness_amplitude.max, 0.02) << t.name;
        break;
    }
  }
  EXPECT_EQ(classes.count(Mobility::Low), 2u);
  EXPECT_EQ(classes.count(Mobility::Medium), 2u);
  EXPECT_EQ(classes.count(Mobility::High), 2u);
}

TEST(World, ObstaclesInGroundTruthAndSpawnIsClear) {
  const World w = generate(5);
  EXPECT_GT(w.obstacles.size(), 60u);
  const auto grid = w.classGrid();
  size_t blocked = 0;
  for (int8_t v : grid) blocked += v == 100;
  EXPECT_GT(blocked, 100u);
  EXPECT_FALSE(w.blocked(0.0, 0.0, 3.0));
  EXPECT_EQ(w.typeAt(0.0, 0.0).mobility, Mobility::High);
  EXPECT_LT(w.slope(0.0, 0.0), 5.0 * M_PI / 180.0);
  for (const Obstacle& o : w.obstacles) EXPECT_NEAR(o.position.z(), w.height(o.position.x(), o.position.y()), 1e-9);
}

TEST(World, EveryObstacleIsInTheClassGridHoweverThin) {
  // Trunks down to 0.15 m fell between the 0.25 m cell centres (half-diagonal 0.177 m): the
  // driver and the planner drove into them. Every cell the disc overlaps is an obstacle now.
  World thin = generate(5);
  Obstacle o;
  o.position = {0.1, 0.1, 0.0};  // 0.14 m from the nearest cell centre
  o.radius = 0.12;
  thin.obstacles = {o};
  const auto g = thin.classGrid();
  EXPECT_EQ(std::count(g.begin(), g.end(), int8_t(100)), 4) << "the four cells round (0.1, 0.1)";
  for (uint64_t seed : {5u, 31u}) {
    const World w = generate(seed);
    const auto grid = w.classGrid();
    for (const Obstacle& o : w.obstacles) {
      const int ix = static_cast<int>(std::floor((o.position.x() - w.origin_x) / w.resolution + 0.5));
      const int iy = static_cast<int>(std::floor((o.position.y() - w.origin_y) / w.resolution + 0.5));
      if (ix < 0 || iy < 0 || ix >= w.nx || iy >= w.ny) continue;
      EXPECT_EQ(grid[static_cast<size_t>(iy) * w.nx + ix], 100)
          << "obstacle of radius " << o.radius << " at (" << o.position.x() << ", " << o.position.y() << ")";
    }
  }
}

TEST(World, GroundTruthFilesRoundTrip) {
  const World w = generate(2);
  const std::string dir = ::testing::TempDir() + "/ssma_gt_test";
  std::filesystem::remove_all(dir);
  saveGroundTruth(w, dir);
  const cv::Mat cls = cv::imread(dir + "/terrain_class.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(cls.cols, w.nx);
  ASSERT_EQ(cls.rows, w.ny);
  const auto grid = w.classGrid();
  for (int iy = 0; iy < w.ny; iy += 37)
    for (int ix = 0; ix < w.nx; ix += 41)
      EXPECT_EQ(cls.at<uint8_t>(w.ny - 1 - iy, ix), static_cast<uint8_t>(grid[iy * w.nx + ix]));
  EXPECT_TRUE(std::filesystem::exists(dir + "/terrain.yaml"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/terrain_class_color.png"));
  // Heights: 16-bit mm above height_offset, the same layout as the class image.
  const cv::Mat h = cv::imread(dir + "/terrain_height.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(h.type(), CV_16UC1);
  ASSERT_EQ(h.cols, w.nx);
  ASSERT_EQ(h.rows, w.ny);
  const YAML::Node meta = YAML::LoadFile(dir + "/terrain.yaml");
  const double offset = meta["height_offset"].as<double>(), scale = meta["height_scale"].as<double>();
  EXPECT_EQ(meta["height_image"].as<std::string>(), "terrain_height.png");
  double spread = 0.0;
  for (int iy = 0; iy < w.ny; iy += 23)
    for (int ix = 0; ix < w.nx; ix += 29) {
      const double expected = w.heights[static_cast<size_t>(iy) * w.nx + ix];
      EXPECT_NEAR(offset + scale * h.at<uint16_t>(w.ny - 1 - iy, ix), expected, 0.0006);
      spread = std::max(spread, std::abs(expected - w.heights[0]));
    }
  EXPECT_GT(spread, 0.05);  // a hilly world: the check above is not of a constant
  EXPECT_FALSE(std::filesystem::exists(dir + "/terrain.yaml.tmp.yaml"));
}

TEST(World, RoughnessFollowsPatchAmplitude) {
  const World w = generate(4);
  for (double x = -40; x < 40; x += 3.1) {
    for (double y = -40; y < 40; y += 2.7) {
      EXPECT_LE(std::abs(w.roughness(x, y)), w.patchAt(x, y).amplitude + 1e-12);
    }
  }
}
