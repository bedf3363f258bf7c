// Shared set-up for the renderer's gtests (test_camera_renderer.cpp, test_renderer_looks.cpp):
// terrain types, small worlds, camera poses, a renderer or a skip when no EGL display exists.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "ssma_sim/camera_model.h"
#include "ssma_sim/terrain_renderer.h"
#include "ssma_sim/world.h"

namespace ssma_sim::test {

constexpr double kDeg = M_PI / 180.0;

inline TerrainType makeType(int pattern, Eigen::Vector3f base, Eigen::Vector3f second, double scale,
                            double sinkage = 0.0) {
  TerrainType t;
  t.name = "type" + std::to_string(pattern);
  t.look.pattern = pattern;
  t.look.base_color = base;
  t.look.secondary_color = second;
  t.look.pattern_scale = scale;
  t.sinkage = {0.0, sinkage};
  return t;
}

// The six looks of config/terrain.yaml, in pattern order 0..5.
inline std::vector<TerrainType> sixTypes() {
  return {makeType(0, {0.18f, 0.18f, 0.19f}, {0.30f, 0.30f, 0.31f}, 0.03),
          makeType(1, {0.30f, 0.42f, 0.12f}, {0.50f, 0.48f, 0.20f}, 0.25),
          makeType(2, {0.45f, 0.43f, 0.40f}, {0.28f, 0.27f, 0.25f}, 0.06),
          makeType(3, {0.55f, 0.42f, 0.28f}, {0.45f, 0.34f, 0.22f}, 0.4),
          makeType(4, {0.23f, 0.16f, 0.09f}, {0.12f, 0.08f, 0.05f}, 0.8, 0.08),
          makeType(5, {0.88f, 0.90f, 0.95f}, {0.70f, 0.75f, 0.85f}, 1.2, 0.07)};
}

// Flat (or gently hilly) square world centred on the origin, one patch per type, every
// sample of type `fill`.
inline World makeWorld(double size, double res, std::vector<TerrainType> types, int fill = 0, bool hills = false) {
  World w;
  w.resolution = res;
  w.nx = w.ny = static_cast<int>(std::lround(size / res)) + 1;
  w.origin_x = w.origin_y = -0.5 * size;
  w.types = std::move(types);
  for (size_t t = 0; t < w.types.size(); ++t) {
    w.patches.push_back(Patch());
    w.patches.back().type = static_cast<int>(t);
  }
  w.heights.assign(size_t(w.nx) * w.ny, 0.0f);
  w.patch_of.assign(w.heights.size(), static_cast<uint16_t>(fill));
  if (hills) {
    for (int iy = 0; iy < w.ny; ++iy) {
      for (int ix = 0; ix < w.nx; ++ix) {
        const double x = w.origin_x + ix * res, y = w.origin_y + iy * res;
        w.heights[size_t(iy) * w.nx + ix] = float(1.5 * std::sin(x / 9.0) * std::cos(y / 11.0));
      }
    }
  }
  w.lighting.sun_direction = Eigen::Vector3f(0.0f, 0.0f, 1.0f);  // out of every test view
  return w;
}

// Camera pose in the map: link frame at `eye`, yawed, pitched down by `pitch`, rolled.
inline Eigen::Isometry3d pose(Eigen::Vector3d eye, double yaw, double pitch, double roll = 0.0) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = eye;
  t.linear() = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                   .toRotationMatrix();
  return t * CameraModel::linkToOptical();
}

inline CameraModel testCamera(int w = 320, int h = 240) {
  CameraConfig c;
  c.width = w;
  c.height = h;
  return CameraModel(c, 0.9, 0.35);
}

// nullptr (and the test skips) only when no EGL display exists at all; any other
// failure (shader compile, framebuffer) propagates and fails the test.
inline std::unique_ptr<TerrainRenderer> makeRenderer(const World& w, const CameraModel& cam) {
  try {
    return std::make_unique<TerrainRenderer>(w, cam);
  } catch (const std::runtime_error& e) {
    if (std::string(e.what()).find("no EGL display") != std::string::npos) return nullptr;
    throw;
  }
}

#define MAKE_RENDERER_OR_SKIP(var, world, cam)                     \
  auto var = ::ssma_sim::test::makeRenderer(world, cam);           \
  if (!var) GTEST_SKIP() << "no EGL display on this machine";

inline double lum(const std::vector<uint8_t>& img, int w, int x, int y) {
  const uint8_t* p = &img[(size_t(y) * w + x) * 3];
  return 0.299 * p[0] + 0.587 * p[1] + 0.114 * p[2];
}

}  // namespace ssma_sim::test
