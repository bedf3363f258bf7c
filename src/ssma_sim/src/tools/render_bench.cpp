// Benchmark of the TerrainRenderer: a 100 m x 100 m world at 0.25 m with the six
// terrain types in Voronoi patches, hills, mounds and ~100 obstacles, rendered along a
// circular drive at vehicle height. Prints ms/frame and triangles/frame.
//
//   render_bench [--width 320] [--height 240] [--frames 200] [--ppm out.ppm]
//
// Single-threaded llvmpipe figures: run with LP_NUM_THREADS=1.
#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <stdexcept>
#include <ctime>
#include <string>
#include <vector>

#include "ssma_sim/camera_model.h"
#include "ssma_sim/terrain_renderer.h"
#include "ssma_sim/world.h"

namespace {

using ssma_sim::Obstacle;
using ssma_sim::TerrainType;
using ssma_sim::World;

TerrainType makeType(const char* name, int pattern, Eigen::Vector3f base, Eigen::Vector3f second,
                     double scale, double sinkage) {
  TerrainType t;
  t.name = name;
  t.look.pattern = pattern;
  t.look.base_color = base;
  t.look.secondary_color = second;
  t.look.pattern_scale = scale;
  t.sinkage = {0.0, sinkage};
  return t;
}

// The looks of config/terrain.yaml.
std::vector<TerrainType> sixTypes() {
  return {makeType("mud", 4, {0.23f, 0.16f, 0.09f}, {0.12f, 0.08f, 0.05f}, 0.8, 0.1),
          makeType("snow", 5, {0.88f, 0.90f, 0.95f}, {0.70f, 0.75f, 0.85f}, 1.2, 0.09),
          makeType("gravel", 2, {0.45f, 0.43f, 0.40f}, {0.28f, 0.27f, 0.25f}, 0.06, 0.0),
          makeType("tall_grass", 1, {0.30f, 0.42f, 0.12f}, {0.50f, 0.48f, 0.20f}, 0.25, 0.0),
          makeType("asphalt", 0, {0.18f, 0.18f, 0.19f}, {0.30f, 0.30f, 0.31f}, 0.03, 0.0),
          makeType("packed_dirt", 3, {0.55f, 0.42f, 0.28f}, {0.45f, 0.34f, 0.22f}, 0.4, 0.0)};
}

// Bilinear height straight from the grid (the bench does not link world.cpp).
double gridHeight(const World& w, double x, double y) {
  const double fx = std::clamp((x - w.origin_x) / w.resolution, 0.0, w.nx - 1.001);
  const double fy = std::clamp((y - w.origin_y) / w.resolution, 0.0, w.ny - 1.001);
  const int ix = int(fx), iy = int(fy);
  const double tx = fx - ix, ty = fy - iy;
  auto h = [&](int i, int j) { return double(w.heights[size_t(j) * w.nx + i]); };
  return (1 - ty) * ((1 - tx) * h(ix, iy) + tx * h(ix + 1, iy)) + ty * ((1 - tx) * h(ix, iy + 1) + tx * h(ix + 1, iy + 1));
}

World buildWorld() {
  World w;
  w.resolution = 0.25;
  w.nx = w.ny = 401;
  w.origin_x = w.origin_y = -50.0;
  w.types = sixTypes();
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  struct Mound { double x, y, r, h; };
  std::vector<Mound> mounds;
  for (int i = 0; i < 5; ++i) mounds.push_back({45 * u(rng), 45 * u(rng), 5.0, 3.5});
  std::vector<Eigen::Vector2d> sites;
  for (int i = 0; i < 45; ++i) {
    sites.emplace_back(50 * u(rng), 50 * u(rng));
    w.patches.push_back({});
    w.patches.back().type = i % 6;
  }
  w.heights.resize(size_t(w.nx) * w.ny);
  w.patch_of.resize(w.heights.size());
  for (int iy = 0; iy < w.ny; ++iy) {
    for (int ix = 0; ix < w.nx; ++ix) {
      const double x = w.origin_x + ix * w.resolution, y = w.origin_y + iy * w.resolution;
      double z = 1.6 * std::sin(x / 35.0 * 2 * M_PI) * std::cos(y / 41.0 * 2 * M_PI) +
                 0.8 * std::sin((x + 2 * y) / 17.0) + 0.3 * std::cos((3 * x - y) / 7.0);
      for (const Mound& m : mounds) {
        const double d = std::hypot(x - m.x, y - m.y);
        z += m.h * std::clamp(1.0 - d / m.r, 0.0, 1.0);
      }
      w.heights[size_t(iy) * w.nx + ix] = float(z);
      // Voronoi patches with warped borders.
      const Eigen::Vector2d p(x + 3 * std::sin(y / 5.0), y + 3 * std::cos(x / 6.0));
      int best = 0;
      for (int i = 1; i < int(sites.size()); ++i) {
        if ((sites[i] - p).squaredNorm() < (sites[best] - p).squaredNorm()) best = i;
      }
      w.patch_of[size_t(iy) * w.nx + ix] = uint16_t(best);
    }
  }
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    Obstacle o;
    o.kind = i < 60 ? Obstacle::Tree : Obstacle::Rock;
    const double x = 48 * u(rng), y = 48 * u(rng);
    if (std::hypot(x, y) < 5.0) continue;  // keep the view from inside a tree
    o.position = Eigen::Vector3d(x, y, gridHeight(w, x, y));
    if (o.kind == Obstacle::Tree) {
      o.height = 4.0 + 5.0 * u01(rng);
      o.radius = 0.12 + 0.15 * u01(rng);
      o.crown_radius = 1.0 + 1.2 * u01(rng);
    } else {
      o.radius = 0.3 + 0.6 * u01(rng);
      o.height = o.radius * (0.6 + 0.6 * u01(rng));
    }
    w.obstacles.push_back(o);
  }
  return w;
}

// CPU time of the whole process (all llvmpipe threads): unlike wall time, it hardly
// changes when other jobs share the machine.
double cpuMs() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

void writePpm(const std::string& path, const std::vector<uint8_t>& rgb, int w, int h) {
  FILE* f = std::fopen(path.c_str(), "wb");
  if (!f) return;
  std::fprintf(f, "P6\n%d %d\n255\n", w, h);
  std::fwrite(rgb.data(), 1, rgb.size(), f);
  std::fclose(f);
}

}  // namespace

int run(int argc, char** argv);

int main(int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "render_bench: %s\n", e.what());
    return 1;
  }
}

int run(int argc, char** argv) {
  ssma_sim::CameraConfig config;
  int frames = 200;
  std::string ppm;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--width") config.width = std::atoi(argv[i + 1]);
    else if (a == "--height") config.height = std::atoi(argv[i + 1]);
    else if (a == "--frames") frames = std::atoi(argv[i + 1]);
    else if (a == "--ppm") ppm = argv[i + 1];
    else { std::fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
  }
  const World world = buildWorld();
  const double bumper_x = 0.9, base_height = 0.35;  // camera ~1.15 m above the ground
  const ssma_sim::CameraModel camera(config, bumper_x, base_height);
  const auto t0 = std::chrono::steady_clock::now();
  ssma_sim::TerrainRenderer renderer(world, camera);
  const double setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  const Eigen::Isometry3d base_to_optical = camera.baseToCameraLink() * ssma_sim::CameraModel::linkToOptical();

  std::vector<uint8_t> rgb;
  std::vector<double> ms;
  double cpu_total = 0;
  long long triangles = 0;
  for (int k = 0; k < frames + 3; ++k) {  // three warm-up frames
    // Drive a 22 m circle; the base follows the ground height, yaw along the path.
    const double a = 2 * M_PI * k / std::max(frames, 1);
    const double x = 22 * std::cos(a), y = 22 * std::sin(a), yaw = a + M_PI / 2;
    Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
    base.translation() = Eigen::Vector3d(x, y, gridHeight(world, x, y) + base_height);
    base.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    renderer.addTireMark(x, y, 0.15, 0.5f);
    const auto s = std::chrono::steady_clock::now();
    const double c = cpuMs();
    renderer.render(base * base_to_optical, &rgb);
    const double dt = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - s).count();
    if (k < 3) continue;
    ms.push_back(dt);
    cpu_total += cpuMs() - c;
    triangles += renderer.lastTriangleCount();
    if (!ppm.empty() && k == 3) writePpm(ppm, rgb, config.width, config.height);
  }
  std::vector<double> sorted = ms;
  std::sort(sorted.begin(), sorted.end());
  double mean = 0;
  for (double v : ms) mean += v;
  mean /= std::max<size_t>(ms.size(), 1);
  const char* threads = std::getenv("LP_NUM_THREADS");
  std::printf("render_bench %dx%d, %d frames, LP_NUM_THREADS=%s, pitch %.2f deg, set-up %.0f ms\n",
              config.width, config.height, frames, threads ? threads : "(unset)", camera.pitch() * 180 / M_PI,
              setup_ms);
  std::printf("ms/frame: mean %.2f  median %.2f  p95 %.2f  max %.2f\n", mean, sorted[sorted.size() / 2],
              sorted[size_t(0.95 * (sorted.size() - 1))], sorted.back());
  std::printf("cpu ms/frame (all threads): %.2f\n", cpu_total / std::max<size_t>(ms.size(), 1));
  std::printf("triangles/frame: %lld\n", triangles / std::max<long long>(frames, 1));
  return 0;
}
