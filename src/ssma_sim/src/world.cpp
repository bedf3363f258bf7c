#include "ssma_sim/world.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace ssma_sim {

namespace {

uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

double latticeValue(int64_t ix, int64_t iy, uint64_t seed) {
  const uint64_t h = splitmix64(seed ^ splitmix64(static_cast<uint64_t>(ix) * 0x632BE59BD9B4E019ULL +
                                                  static_cast<uint64_t>(iy)));
  return static_cast<double>(h >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

double fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }

struct Fnv {
  uint64_t h = 1469598103934665603ULL;
  void bytes(const void* p, size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (size_t i = 0; i < n; ++i) h = (h ^ c[i]) * 1099511628211ULL;
  }
  template <typename T>
  void value(const T& v) { bytes(&v, sizeof(T)); }
};

}  // namespace

const char* mobilityName(Mobility m) {
  switch (m) {
    case Mobility::Low: return "low";
    case Mobility::Medium: return "medium";
    case Mobility::High: return "high";
  }
  return "unknown";
}

double valueNoise(double x, double y, uint64_t seed) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double tx = fade(x - fx), ty = fade(y - fy);
  const double v00 = latticeValue(ix, iy, seed), v10 = latticeValue(ix + 1, iy, seed);
  const double v01 = latticeValue(ix, iy + 1, seed), v11 = latticeValue(ix + 1, iy + 1, seed);
  const double a = v00 + (v10 - v00) * tx;
  const double b = v01 + (v11 - v01) * tx;
  return a + (b - a) * ty;
}

double fractalNoise(double x, double y, uint64_t seed, int octaves) {
  double sum = 0.0, amp = 1.0, norm = 0.0, freq = 1.0;
  for (int o = 0; o < octaves; ++o) {
    sum += amp * valueNoise(x * freq, y * freq, seed + 0x1000193ULL * static_cast<uint64_t>(o));
    norm += amp;
    amp *= 0.5;
    freq *= 2.03;
  }
  return sum / norm;
}

int World::sampleIndex(double x, double y) const {
  const int ix = std::clamp(static_cast<int>(std::lround((x - origin_x) / resolution)), 0, nx - 1);
  const int iy = std::clamp(static_cast<int>(std::lround((y - origin_y) / resolution)), 0, ny - 1);
  return iy * nx + ix;
}

double World::height(double x, double y) const {
  const double gx = std::clamp((x - origin_x) / resolution, 0.0, static_cast<double>(nx - 1));
  const double gy = std::clamp((y - origin_y) / resolution, 0.0, static_cast<double>(ny - 1));
  const int ix = std::min(static_cast<int>(gx), nx - 2);
  const int iy = std::min(static_cast<int>(gy), ny - 2);
  const double tx = gx - ix, ty = gy - iy;
  const float* row0 = &heights[static_cast<size_t>(iy) * nx + ix];
  const float* row1 = row0 + nx;
  const double a = row0[0] + (row0[1] - row0[0]) * tx;
  const double b = row1[0] + (row1[1] - row1[0]) * tx;
  return a + (b - a) * ty;
}

Eigen::Vector3d World::normal(double x, double y) const {
  const double h = 0.5 * resolution;
  const double dzdx = (height(x + h, y) - height(x - h, y)) / (2 * h);
  const double dzdy = (height(x, y + h) - height(x, y - h)) / (2 * h);
  return Eigen::Vector3d(-dzdx, -dzdy, 1.0).normalized();
}

double World::slope(double x, double y) const { return std::acos(std::clamp(normal(x, y).z(), -1.0, 1.0)); }

const Patch& World::patchAt(double x, double y) const { return patches[patch_of[sampleIndex(x, y)]]; }

double World::roughness(double x, double y) const {
  const Patch& p = patchAt(x, y);
  if (p.amplitude <= 0.0) return 0.0;
  return p.amplitude * valueNoise(x / p.granularity + p.phase, y / p.granularity - p.phase, seed ^ 0xA5A5ULL);
}

bool World::inside(double x, double y, double margin) const {
  return x >= minX() + margin && x <= maxX() - margin && y >= minY() + margin && y <= maxY() - margin;
}

bool World::blocked(double x, double y, double margin) const {
  for (const Obstacle& o : obstacles) {
    const double r = o.radius + margin;
    const double dx = x - o.position.x(), dy = y - o.position.y();
    if (dx * dx + dy * dy <= r * r) return true;
  }
  return false;
}

std::vector<int8_t> World::classGrid() const {
  std::vector<int8_t> grid(patch_of.size());
  for (size_t i = 0; i < grid.size(); ++i)
    grid[i] = static_cast<int8_t>(types[patches[patch_of[i]].type].mobility);
  for (const Obstacle& o : obstacles) {
    const int r = static_cast<int>(std::ceil(o.radius / resolution));
    const int cx = static_cast<int>(std::lround((o.position.x() - origin_x) / resolution));
    const int cy = static_cast<int>(std::lround((o.position.y() - origin_y) / resolution));
    // Every cell the obstacle's disc overlaps: a trunk thinner than a cell's half-diagonal can
    // fall between cell centres, and an obstacle missing from the grid is one the driver and the
    // planner drive into.
    const double h = 0.5 * resolution;
    for (int iy = std::max(0, cy - r - 1); iy <= std::min(ny - 1, cy + r + 1); ++iy) {
      for (int ix = std::max(0, cx - r - 1); ix <= std::min(nx - 1, cx + r + 1); ++ix) {
        const double dx = std::max(0.0, std::abs(origin_x + ix * resolution - o.position.x()) - h);
        const double dy = std::max(0.0, std::abs(origin_y + iy * resolution - o.position.y()) - h);
        if (dx * dx + dy * dy < o.radius * o.radius) grid[static_cast<size_t>(iy) * nx + ix] = 100;
      }
    }
  }
  return grid;
}

std::vector<int8_t> World::typeGrid() const {
  std::vector<int8_t> grid(patch_of.size());
  for (size_t i = 0; i < grid.size(); ++i) grid[i] = static_cast<int8_t>(patches[patch_of[i]].type);
  return grid;
}

uint64_t World::fingerprint() const {
  Fnv f;
  f.value(nx);
  f.value(ny);
  f.value(resolution);
  f.value(origin_x);
  f.value(origin_y);
  f.bytes(heights.data(), heights.size() * sizeof(float));
  f.bytes(patch_of.data(), patch_of.size() * sizeof(uint16_t));
  for (const Patch& p : patches) {
    f.value(p.type);
    f.value(p.friction);
    f.value(p.granularity);
    f.value(p.amplitude);
    f.value(p.sinkage);
    f.value(p.rolling_resistance);
    f.value(p.phase);
  }
  for (const Obstacle& o : obstacles) {
    f.value(o.kind);
    f.bytes(o.position.data(), 3 * sizeof(double));
    f.value(o.radius);
    f.value(o.height);
    f.value(o.crown_radius);
  }
  f.bytes(lighting.sun_direction.data(), 3 * sizeof(float));
  f.bytes(lighting.sun_color.data(), 3 * sizeof(float));
  f.bytes(lighting.ambient.data(), 3 * sizeof(float));
  f.bytes(lighting.sky_zenith.data(), 3 * sizeof(float));
  f.bytes(lighting.sky_horizon.data(), 3 * sizeof(float));
  f.value(lighting.fog_distance);
  return f.h;
}

}  // namespace ssma_sim
