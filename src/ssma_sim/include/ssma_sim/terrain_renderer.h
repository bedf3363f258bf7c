// Headless OpenGL renderer of a World through EGL (surfaceless Mesa on a CPU, the
// GPU's EGL where there is one). No X server. ROS-free.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <vector>

#include "ssma_sim/camera_model.h"
#include "ssma_sim/world.h"

namespace ssma_sim {

/// Renders the textured terrain (a procedural look per terrain type), trees, rocks,
/// sky and the world's lighting, with chunked level of detail and frustum culling.
class TerrainRenderer {
 public:
  /// Creates the EGL context and uploads the world. Throws std::runtime_error with
  /// the reason when no EGL display or context can be had.
  TerrainRenderer(const World& world, const CameraModel& camera);
  ~TerrainRenderer();
  TerrainRenderer(const TerrainRenderer&) = delete;
  TerrainRenderer& operator=(const TerrainRenderer&) = delete;

  /// Renders the view of camera_optical_frame at `T_map_optical` into `rgb`
  /// (width * height * 3 bytes, rgb8, top row first, as sensor_msgs/Image wants).
  void render(const Eigen::Isometry3d& T_map_optical, std::vector<uint8_t>* rgb);

  /// Darkens deformable ground under a wheel: a tyre track of `radius` m at (x, y).
  void addTireMark(double x, double y, double radius, float strength);

  /// Triangles drawn in the last render (after culling), for benchmarks.
  int lastTriangleCount() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace ssma_sim
