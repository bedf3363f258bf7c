// Tests of CameraModel (pure maths) and of where the TerrainRenderer (headless EGL) puts
// things: image size, determinism, the sky, projection and obstacles against the pinhole
// model. Looks, tyre marks and render paths: test_renderer_looks.cpp. The renderer tests
// skip when no EGL display can be created at all.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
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

// ---------------------------------------------------------------- CameraModel

TEST(CameraModelTest, IntrinsicsFromHorizontalFov) {
  CameraConfig c;
  c.width = 320;
  c.height = 240;
  c.horizontal_fov_deg = 60.0;
  const CameraModel cam(c, 0.9, 0.35);
  EXPECT_NEAR(cam.fx(), 160.0 / std::tan(30.0 * kDeg), 1e-9);
  EXPECT_DOUBLE_EQ(cam.fy(), cam.fx());
  EXPECT_DOUBLE_EQ(cam.cx(), 160.0);
  EXPECT_DOUBLE_EQ(cam.cy(), 120.0);
  const Eigen::Matrix3d K = cam.K();
  EXPECT_DOUBLE_EQ(K(0, 0), cam.fx());
  EXPECT_DOUBLE_EQ(K(1, 1), cam.fy());
  EXPECT_DOUBLE_EQ(K(0, 2), 160.0);
  EXPECT_DOUBLE_EQ(K(1, 2), 120.0);
  EXPECT_DOUBLE_EQ(K(2, 2), 1.0);
  EXPECT_DOUBLE_EQ(K(0, 1), 0.0);
  EXPECT_DOUBLE_EQ(K(1, 0), 0.0);
  EXPECT_DOUBLE_EQ(K(2, 0), 0.0);
  EXPECT_DOUBLE_EQ(K(2, 1), 0.0);
}

TEST(CameraModelTest, LinkToOpticalIsTheRosConvention) {
  const Eigen::Isometry3d t = CameraModel::linkToOptical();
  // Optical z (forward) is link x, optical x (right) is link -y, optical y (down) is -z.
  EXPECT_TRUE((t.linear() * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE((t.linear() * Eigen::Vector3d::UnitX()).isApprox(-Eigen::Vector3d::UnitY()));
  EXPECT_TRUE((t.linear() * Eigen::Vector3d::UnitY()).isApprox(-Eigen::Vector3d::UnitZ()));
  EXPECT_NEAR(t.linear().determinant(), 1.0, 1e-12);
  EXPECT_TRUE(t.translation().isZero());
}

TEST(CameraModelTest, BaseToCameraLinkTiltsDown) {
  CameraConfig c;
  c.mount_x = 0.6;
  c.mount_y = 0.1;
  c.mount_z = 0.8;
  const CameraModel cam(c, 0.9, 0.35);
  const Eigen::Isometry3d t = cam.baseToCameraLink();
  EXPECT_TRUE(t.translation().isApprox(Eigen::Vector3d(0.6, 0.1, 0.8)));
  ASSERT_GT(cam.pitch(), 0.0);
  const Eigen::Vector3d forward = t.linear() * Eigen::Vector3d::UnitX();
  EXPECT_NEAR(forward.z(), -std::sin(cam.pitch()), 1e-12);  // positive pitch looks down
  EXPECT_NEAR(forward.y(), 0.0, 1e-12);
}

// The ray through the bottom edge of the image must meet flat ground exactly
// view_start_ahead_of_bumper in front of the bumper.
TEST(CameraModelTest, PitchPutsBottomEdgeOnGroundAtViewStart) {
  struct Case { int w, h; double hfov, mount_x, mount_z, view_start, bumper_x, base_height; };
  const Case cases[] = {{320, 240, 60, 0.60, 0.80, 2.0, 0.9, 0.35},
                        {640, 480, 90, 0.20, 1.20, 3.0, 1.1, 0.50},
                        {400, 300, 45, 0.00, 0.50, 1.0, 0.4, 0.20}};
  for (const Case& k : cases) {
    CameraConfig c;
    c.width = k.w;
    c.height = k.h;
    c.horizontal_fov_deg = k.hfov;
    c.mount_x = k.mount_x;
    c.mount_z = k.mount_z;
    c.view_start_ahead_of_bumper = k.view_start;
    const CameraModel cam(c, k.bumper_x, k.base_height);
    const double d = k.bumper_x - k.mount_x + k.view_start, h = k.base_height + k.mount_z;
    EXPECT_NEAR(cam.pitch(), std::atan2(h, d) - std::atan(0.5 * k.h / cam.fy()), 1e-12);
    // Bottom edge of the image, centre column: v = height in pixel coordinates.
    const Eigen::Vector3d ray_opt((k.w * 0.5 - cam.cx()) / cam.fx(), (k.h - cam.cy()) / cam.fy(), 1.0);
    const Eigen::Isometry3d base_opt = cam.baseToCameraLink() * CameraModel::linkToOptical();
    const Eigen::Vector3d o = base_opt.translation(), dir = base_opt.linear() * ray_opt;
    ASSERT_LT(dir.z(), 0.0);
    const double s = (-k.base_height - o.z()) / dir.z();  // ground lies at z = -base_height
    const Eigen::Vector3d hit = o + s * dir;
    EXPECT_NEAR(hit.x(), k.bumper_x + k.view_start, 1e-9);
    EXPECT_NEAR(hit.y(), 0.0, 1e-9);
  }
}

// ---------------------------------------------------------------- renderer

TEST(TerrainRendererTest, SizeAndDeterminism) {
  const World w = makeWorld(40.0, 0.25, sixTypes(), 1, true);
  const CameraModel cam = testCamera();
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  const Eigen::Isometry3d t = pose({-5, 1, 2.0}, 0.3, 10 * kDeg);
  std::vector<uint8_t> a, b, c;
  r->render(t, &a);
  r->render(t, &b);
  ASSERT_EQ(a.size(), size_t(320) * 240 * 3);
  EXPECT_TRUE(a == b) << "same pose must give identical bytes";
  r->render(pose({-4, 1, 2.0}, 0.5, 10 * kDeg), &c);
  ASSERT_EQ(c.size(), a.size());
  size_t changed = 0;
  for (size_t i = 0; i < a.size(); ++i) changed += a[i] != c[i];
  EXPECT_GT(changed, a.size() / 4) << "a different pose must give a different image";
  EXPECT_GT(r->lastTriangleCount(), 0);
}

// Another image size: the pixels are laid out 200 a row and each shows what that
// camera's own intrinsics say (the sky gradient at several rows and columns).
TEST(TerrainRendererTest, OtherImageSize) {
  const World w = makeWorld(20.0, 0.25, sixTypes(), 3);
  const CameraModel cam = testCamera(200, 150);
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  const Eigen::Isometry3d t = pose({0, 0, 1.5}, 0.0, 0.0);
  std::vector<uint8_t> img;
  r->render(t, &img);
  ASSERT_EQ(img.size(), size_t(200) * 150 * 3);
  const Lighting& l = w.lighting;
  auto finish = [](double c) { return c <= 0.8 ? c : 0.8 + 0.2 * (1.0 - std::exp(-(c - 0.8) * 5.0)); };
  for (int v : {0, 12, 30})
    for (int u : {20, 100, 180}) {
      const Eigen::Vector3d ray((u - cam.cx()) / cam.fx(), (v - cam.cy()) / cam.fy(), 1.0);
      const Eigen::Vector3d dir = (t.linear() * ray).normalized();
      const double e = std::clamp(dir.z(), 0.0, 1.0), s = 1.0 - std::pow(1.0 - e, 3.0);
      for (int ch = 0; ch < 3; ++ch) {
        const double expect = 255.0 * finish(l.sky_horizon[ch] + s * (l.sky_zenith[ch] - l.sky_horizon[ch]));
        EXPECT_NEAR(img[(size_t(v) * 200 + u) * 3 + ch], expect, 2.5) << "pixel " << u << "," << v << " channel " << ch;
      }
    }
  // The bottom row is ground, not the sky's horizon colour.
  int differ = 0;
  for (int x = 0; x < 200; ++x) {
    double d = 0;
    for (int ch = 0; ch < 3; ++ch) d = std::max(d, std::abs(img[(size_t(147) * 200 + x) * 3 + ch] - 255.0 * finish(l.sky_horizon[ch])));
    differ += d > 10.0;
  }
  EXPECT_GT(differ, 150);
}

// A level camera sees the sky gradient in its top rows, exactly as the intrinsics say.
TEST(TerrainRendererTest, SkyInTopRowsWhenLevel) {
  const World w = makeWorld(20.0, 0.25, sixTypes(), 4);
  const CameraModel cam = testCamera();
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  const Eigen::Isometry3d t = pose({0, 0, 1.5}, 0.0, 0.0);
  std::vector<uint8_t> img;
  r->render(t, &img);
  const Lighting& l = w.lighting;
  auto finish = [](double c) { return c <= 0.8 ? c : 0.8 + 0.2 * (1.0 - std::exp(-(c - 0.8) * 5.0)); };
  for (int v : {0, 10, 40}) {
    const Eigen::Vector3d ray((160 - cam.cx()) / cam.fx(), (v - cam.cy()) / cam.fy(), 1.0);
    const Eigen::Vector3d dir = (t.linear() * ray).normalized();
    const double e = std::clamp(dir.z(), 0.0, 1.0), s = 1.0 - std::pow(1.0 - e, 3.0);
    for (int ch = 0; ch < 3; ++ch) {
      const double expect = 255.0 * finish(l.sky_horizon[ch] + s * (l.sky_zenith[ch] - l.sky_horizon[ch]));
      EXPECT_NEAR(img[(size_t(v) * 320 + 160) * 3 + ch], expect, 2.5) << "row " << v << " channel " << ch;
    }
  }
  // The top rows are bluish sky, the bottom rows dark mud.
  double top = 0, bottom = 0;
  for (int x = 0; x < 320; ++x) top += lum(img, 320, x, 2), bottom += lum(img, 320, x, 237);
  EXPECT_GT(top / 320, bottom / 320 + 60);
  EXPECT_GT(img[(2 * 320 + 5) * 3 + 2], img[(2 * 320 + 5) * 3 + 0] + 20);
}

// Centroids of the connected bright blobs of an image (4-connected, >= min_px pixels).
std::vector<Eigen::Vector3d> blobs(const std::vector<uint8_t>& img, int w, int h, int min_px) {
  std::vector<int> label(size_t(w) * h, -1);
  std::vector<Eigen::Vector3d> out;  // (u, v, pixel count)
  auto bright = [&](int i) { return img[size_t(i) * 3] > 215; };  // the sky's red stays below
  for (int start = 0; start < w * h; ++start) {
    if (label[start] >= 0 || !bright(start)) continue;
    std::vector<int> stack = {start};
    label[start] = 1;
    double su = 0, sv = 0, n = 0;
    while (!stack.empty()) {
      const int i = stack.back();
      stack.pop_back();
      su += i % w, sv += i / w, n += 1;
      const int x = i % w, y = i / w;
      const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
      for (const auto& q : nb) {
        if (q[0] < 0 || q[1] < 0 || q[0] >= w || q[1] >= h) continue;
        const int k = q[1] * w + q[0];
        if (label[k] < 0 && bright(k)) label[k] = 1, stack.push_back(k);
      }
    }
    if (n >= min_px) out.emplace_back(su / n, sv / n, n);
  }
  return out;
}

// A grid of small bright squares on black flat ground must show up where K * T * X
// says, with pixel centres at integer (u, v). Two checks: every pixel whose centre ray
// (cast here on the CPU) hits a mark is bright and every other one dark, and each
// blob's centroid lies near the projected mark centre (a blob's centroid is quantised
// by its pixels, so only the mean error over all blobs is held tight).
TEST(TerrainRendererTest, ProjectionMatchesPinholeModel) {
  std::vector<TerrainType> types = {makeType(3, {0.01f, 0.01f, 0.01f}, {0.01f, 0.01f, 0.01f}, 1.0),
                                    makeType(3, {1.0f, 1.0f, 1.0f}, {1.0f, 1.0f, 1.0f}, 1.0)};
  World w = makeWorld(20.0, 0.1, types, 0);
  w.lighting.fog_distance = 1e4f;
  // Marks of 2 x 2 samples every metre; each covers 0.2 m centred 0.05 m past its sample.
  std::vector<Eigen::Vector3d> marks;
  for (int my = 30; my <= 170; my += 10) {
    for (int mx = 30; mx <= 170; mx += 10) {
      for (int k = 0; k < 4; ++k) w.patch_of[size_t(my + k / 2) * w.nx + mx + k % 2] = 1;
      marks.emplace_back(w.origin_x + (mx + 0.5) * w.resolution, w.origin_y + (my + 0.5) * w.resolution, 0.0);
    }
  }
  const CameraModel cam = testCamera();
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  struct View { Eigen::Isometry3d t; double tol, bias_tol; };
  const View views[] = {
      {pose({0.23, 0.37, 5.0}, 0.0, 90 * kDeg), 0.75, 0.15},           // straight down
      {pose({-2.0, 0.3, 1.2}, 0.1, 14 * kDeg), 1.5, 0.3},              // vehicle-like, oblique
      {pose({0.5, -1.5, 2.0}, 0.9, 30 * kDeg, 8 * kDeg), 1.5, 0.3},    // yawed, pitched, rolled
  };
  for (const View& view : views) {
    std::vector<uint8_t> img;
    r->render(view.t, &img);
    int mismatched = 0, mark_px = 0;
    for (int y = 0; y < 240; ++y) {
      for (int x = 0; x < 320; ++x) {
        const Eigen::Vector3d dir = view.t.linear() * Eigen::Vector3d((x - cam.cx()) / cam.fx(), (y - cam.cy()) / cam.fy(), 1);
        if (dir.z() >= -1e-3) continue;
        const Eigen::Vector3d hit = view.t.translation() - view.t.translation().z() / dir.z() * dir;
        const double gx = (hit.x() - w.origin_x) / w.resolution + 0.5, gy = (hit.y() - w.origin_y) / w.resolution + 0.5;
        const double fx = gx - std::floor(gx), fy = gy - std::floor(gy);
        if (std::min({fx, 1 - fx, fy, 1 - fy}) < 0.02) continue;  // within 2 mm of a sample border
        const int ix = int(std::floor(gx)), iy = int(std::floor(gy));
        if (ix < 0 || iy < 0 || ix >= w.nx || iy >= w.ny) continue;
        const bool expect_bright = w.patch_of[size_t(iy) * w.nx + ix] == 1;
        mark_px += expect_bright;
        mismatched += expect_bright != (img[(size_t(y) * 320 + x) * 3] > 215);
      }
    }
    EXPECT_GT(mark_px, 100);
    EXPECT_LE(mismatched, 2) << "pixels that disagree with the pinhole ray cast";
    const std::vector<Eigen::Vector3d> found = blobs(img, 320, 240, 6);
    Eigen::Vector2d bias = Eigen::Vector2d::Zero();
    int matched = 0, eligible = 0;
    auto project = [&](const Eigen::Vector3d& x) {
      const Eigen::Vector3d p = view.t.inverse() * x;
      return Eigen::Vector3d((cam.K() * (p / p.z())).x(), (cam.K() * (p / p.z())).y(), p.z());
    };
    for (const Eigen::Vector3d& m : marks) {
      const Eigen::Vector3d c = project(m);
      if (c.z() <= 0.5) continue;
      const Eigen::Vector2d uv = c.head<2>();
      if (uv.x() < 8 || uv.y() < 8 || uv.x() > 312 || uv.y() > 232) continue;  // blob may be cut
      // Expected pixel area from the projected corners (shoelace); tiny marks are skipped.
      double area = 0;
      const double d[4][2] = {{-0.1, -0.1}, {0.1, -0.1}, {0.1, 0.1}, {-0.1, 0.1}};
      for (int k = 0; k < 4; ++k) {
        const Eigen::Vector3d a = project(m + Eigen::Vector3d(d[k][0], d[k][1], 0));
        const Eigen::Vector3d b = project(m + Eigen::Vector3d(d[(k + 1) % 4][0], d[(k + 1) % 4][1], 0));
        area += 0.5 * (a.x() * b.y() - b.x() * a.y());
      }
      area = std::abs(area);
      if (area < 12) continue;
      ++eligible;
      const Eigen::Vector3d* best = nullptr;
      for (const Eigen::Vector3d& b : found) {
        if ((b[2] < 0.6 * area - 3 || b[2] > 1.4 * area + 3)) continue;
        if (!best || (b.head<2>() - uv).norm() < (best->head<2>() - uv).norm()) best = &b;
      }
      if (!best) continue;
      const Eigen::Vector2d err = best->head<2>() - uv;
      EXPECT_LT(err.norm(), view.tol) << "mark at " << m.transpose() << " expected at " << uv.transpose()
                                      << " found " << best->transpose();
      bias += err;
      ++matched;
    }
    ASSERT_GE(matched, 8) << "too few marks in view";
    EXPECT_GE(matched, 0.9 * eligible) << "marks missing or misshapen";
    bias /= matched;
    EXPECT_LT(std::abs(bias.x()), view.bias_tol) << "systematic u offset";
    EXPECT_LT(std::abs(bias.y()), view.bias_tol) << "systematic v offset";
  }
}

// A tree's trunk axis lands on the projected column of its position.
TEST(TerrainRendererTest, TreeDrawnAtItsPosition) {
  World w = makeWorld(40.0, 0.25, sixTypes(), 3);
  w.lighting.fog_distance = 1e4f;
  const CameraModel cam = testCamera();
  const Eigen::Isometry3d t = pose({-8, -1, 1.5}, 0.05, 2 * kDeg);
  std::vector<uint8_t> without, with;
  {
    MAKE_RENDERER_OR_SKIP(r, w, cam);
    r->render(t, &without);
  }
  Obstacle tree;
  tree.kind = Obstacle::Tree;
  tree.position = Eigen::Vector3d(2.0, 0.5, 0.0);
  tree.radius = 0.25;
  tree.height = 4.0;
  tree.crown_radius = 1.2;
  w.obstacles.push_back(tree);
  MAKE_RENDERER_OR_SKIP(r, w, cam);
  r->render(t, &with);
  // Columns of the trunk, one metre up: pixels that changed when the tree was added.
  const Eigen::Vector3d p = t.inverse() * Eigen::Vector3d(2.0, 0.5, 1.0);
  const Eigen::Vector3d uv = cam.K() * (p / p.z());
  const int row = static_cast<int>(std::lround(uv.y()));
  double sum = 0, n = 0;
  for (int x = 0; x < 320; ++x) {
    const size_t i = (size_t(row) * 320 + x) * 3;
    if (std::abs(int(with[i]) - int(without[i])) + std::abs(int(with[i + 1]) - int(without[i + 1])) > 20) sum += x, n += 1;
  }
  ASSERT_GT(n, 2);
  EXPECT_NEAR(sum / n, uv.x(), 1.0);
  EXPECT_NEAR(n, 2 * tree.radius * cam.fx() / p.z(), 2.5);  // trunk width in pixels
}

}  // namespace
}  // namespace ssma_sim
