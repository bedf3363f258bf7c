// Tests of the TerrainRenderer's looks and paths (headless EGL): the six patterns, tyre
// marks, several renderers in one process, the forward fallback against the deferred path,
// level of detail and culling. They skip when no EGL display can be created at all.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "render_test_utils.h"
#include "ssma_sim/camera_model.h"
#include "ssma_sim/terrain_renderer.h"
#include "ssma_sim/world.h"

namespace ssma_sim {
namespace {

using test::kDeg;
using test::lum;
using test::makeRenderer;
using test::makeType;
using test::makeWorld;
using test::pose;
using test::sixTypes;
using test::testCamera;

struct Stats {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double std_lum = 0, grad_x = 0, grad_y = 0;
};

Stats stats(const std::vector<uint8_t>& img, int w, int h) {
  Stats s;
  double sum = 0, sum2 = 0;
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      for (int c = 0; c < 3; ++c) s.mean[c] += img[(size_t(y) * w + x) * 3 + c];
      const double l = lum(img, w, x, y);
      sum += l, sum2 += l * l;
      if (x + 1 < w) s.grad_x += std::abs(lum(img, w, x + 1, y) - l);
      if (y + 1 < h) s.grad_y += std::abs(lum(img, w, x, y + 1) - l);
    }
  }
  const double n = double(w) * h;
  s.mean /= n;
  s.std_lum = std::sqrt(std::max(0.0, sum2 / n - (sum / n) * (sum / n)));
  s.grad_x /= n, s.grad_y /= n;
  return s;
}

// Looking straight down at each terrain type: the six patterns must differ clearly.
TEST(TerrainRendererTest, SixPatternsDiffer) {
  const CameraModel cam = testCamera();
  std::vector<Stats> real, grey;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<TerrainType> types = sixTypes();
    if (pass == 1) {  // identical colours: only the pattern itself can differ
      for (TerrainType& t : types) t.look.base_color = {0.5f, 0.5f, 0.5f}, t.look.secondary_color = {0.3f, 0.3f, 0.3f};
    }
    for (int t = 0; t < 6; ++t) {
      const World w = makeWorld(20.0, 0.25, types, t);
      MAKE_RENDERER_OR_SKIP(r, w, cam);
      std::vector<uint8_t> img;
      r->render(pose({0.3, -0.2, 2.0}, 0.2, 90 * kDeg), &img);
      (pass == 0 ? real : grey).push_back(stats(img, 320, 240));
    }
  }
  for (int i = 0; i < 6; ++i) {
    for (int j = i + 1; j < 6; ++j) {
      // Real looks: mean colour and texture strength together separate every pair.
      const double dc = (real[i].mean - real[j].mean).norm();
      const double dt = std::abs(real[i].std_lum - real[j].std_lum) + std::abs(real[i].grad_x - real[j].grad_x) +
                        std::abs(real[i].grad_y - real[j].grad_y);
      EXPECT_GT(dc + dt, 30.0) << "patterns " << i << " and " << j << " look alike";
      // Same colours: the texture statistics (and pattern-specific tints) still differ.
      const Stats &a = grey[i], &b = grey[j];
      const double d = (a.mean - b.mean).norm() + std::abs(a.std_lum - b.std_lum) + std::abs(a.grad_x - b.grad_x) +
                       std::abs(a.grad_y - b.grad_y);
      EXPECT_GT(d, 8.0) << "grey patterns " << i << " and " << j << " look alike";
    }
  }
}

// Tyre marks darken deformable ground (mud, snow) and leave hard ground untouched.
TEST(TerrainRendererTest, TireMarksOnDeformableGroundOnly) {
  const CameraModel cam = testCamera();
  const Eigen::Isometry3d t = pose({0, 0, 2.0}, 0.0, 90 * kDeg);
  for (int type : {0, 4, 5}) {
    World w = makeWorld(20.0, 0.25, sixTypes(), type);
    w.lighting.sun_direction = Eigen::Vector3f(0.5f, 0.3f, 0.8f).normalized();  // no glint
    MAKE_RENDERER_OR_SKIP(r, w, cam);
    std::vector<uint8_t> before, after;
    r->render(t, &before);
    for (int k = 0; k < 20; ++k) r->addTireMark(-0.5 + 0.05 * k, 0.0, 0.15, 0.5f);
    r->addTireMark(0.0, 0.0, 0.15, 1.0f);  // accumulates, capped at full strength
    r->render(t, &after);
    double drop = 0;
    int n = 0;
    for (int y = 100; y < 140; ++y) {
      for (int x = 140; x < 180; ++x) drop += lum(before, 320, x, y) - lum(after, 320, x, y), ++n;
    }
    drop /= n;
    if (type == 0) {
      EXPECT_TRUE(before == after) << "asphalt must not show tyre marks";
    } else {
      EXPECT_GT(drop, 8.0) << "type " << type << " must darken under a tyre mark";
    }
  }
}

// Several renderers live side by side, each with its own context, interleaved.
TEST(TerrainRendererTest, SeveralRenderersInOneProcess) {
  const World w1 = makeWorld(30.0, 0.25, sixTypes(), 1, true), w2 = makeWorld(30.0, 0.25, sixTypes(), 2, true);
  const CameraModel cam = testCamera(), cam2 = testCamera(160, 120);
  const Eigen::Isometry3d t = pose({-3, 0, 2.0}, 0.2, 15 * kDeg);
  std::vector<uint8_t> alone1, alone2;
  {
    MAKE_RENDERER_OR_SKIP(r, w1, cam);
    r->render(t, &alone1);
  }
  {
    MAKE_RENDERER_OR_SKIP(r, w2, cam2);
    r->render(t, &alone2);
  }
  MAKE_RENDERER_OR_SKIP(r1, w1, cam);
  MAKE_RENDERER_OR_SKIP(r2, w2, cam2);
  std::vector<uint8_t> a, b;
  for (int k = 0; k < 3; ++k) {
    r1->render(t, &a);
    r2->render(t, &b);
    EXPECT_TRUE(a == alone1);
    EXPECT_TRUE(b == alone2);
  }
  std::thread other([&] { r1->render(t, &a); });  // contexts are not tied to a thread
  other.join();
  EXPECT_TRUE(a == alone1);
  r1.reset();  // the other renderer keeps working after one is destroyed
  r2->render(t, &b);
  EXPECT_TRUE(b == alone2);
}

// The forward fallback (GPUs without ARB_shader_stencil_export) draws the same image.
TEST(TerrainRendererTest, ForwardPathMatchesDeferred) {
  World w = makeWorld(40.0, 0.25, sixTypes(), 0, true);
  for (int iy = 0; iy < w.ny; ++iy) {
    for (int ix = 0; ix < w.nx; ++ix) w.patch_of[size_t(iy) * w.nx + ix] = static_cast<uint16_t>((ix / 20 + iy / 20) % 6);
  }
  const CameraModel cam = testCamera();
  const Eigen::Isometry3d t = pose({-10, 0, 2.0}, 0.1, 8 * kDeg);
  std::vector<uint8_t> a, b;
  {
    MAKE_RENDERER_OR_SKIP(r, w, cam);
    r->render(t, &a);
  }
  setenv("SSMA_RENDER_FORWARD", "1", 1);
  auto r = makeRenderer(w, cam);
  unsetenv("SSMA_RENDER_FORWARD");
  ASSERT_TRUE(r);
  r->render(t, &b);
  double diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff += std::abs(int(a[i]) - int(b[i]));
  EXPECT_LT(diff / a.size(), 0.5);
}

// Level of detail and culling keep the triangle count far below the full grid.
TEST(TerrainRendererTest, LevelOfDetailAndCulling) {
  const World w = makeWorld(100.0, 0.25, sixTypes(), 3, true);
  const int full = 2 * (w.nx - 1) * (w.ny - 1);
  const CameraModel cam = testCamera();
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  std::vector<uint8_t> img;
  r->render(pose({-45, 0, 3.0}, 0.0, 3 * kDeg), &img);
  const int across = r->lastTriangleCount();
  EXPECT_GT(across, 100);
  EXPECT_LT(across, full / 8);
  r->render(pose({0, 0, 3.0}, 0.0, -80 * kDeg), &img);  // looking up: terrain culled
  EXPECT_LT(r->lastTriangleCount(), across / 10);
}

}  // namespace
}  // namespace ssma_sim
