#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

#include "ssma_sim/world.h"

namespace ssma_sim {

namespace {

/// Portable uniform draws (std distributions differ between standard libraries).
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  double uniform() { return static_cast<double>(engine_() >> 11) * (1.0 / 9007199254740992.0); }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  double uniform(const Range& r) { return uniform(r.min, r.max); }
  int index(int n) { return static_cast<int>(uniform() * n) % n; }

 private:
  std::mt19937_64 engine_;
};

double smoothstep(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3.0 - 2.0 * t);
}

struct Mound {
  double x, y, plateau, flank, height;
};

}  // namespace

TerrainGenerator::TerrainGenerator(WorldConfig config, std::vector<TerrainType> types)
    : config_(std::move(config)), types_(std::move(types)) {
  if (types_.empty()) throw std::invalid_argument("terrain_types: at least one terrain type is needed");
}

World TerrainGenerator::generate() const {
  const WorldConfig& c = config_;
  Rng rng(c.seed);
  World w;
  w.seed = c.seed;
  w.types = types_;
  w.resolution = c.resolution;
  w.nx = static_cast<int>(std::lround(c.size_x / c.resolution)) + 1;
  w.ny = static_cast<int>(std::lround(c.size_y / c.resolution)) + 1;
  w.origin_x = -0.5 * (w.nx - 1) * c.resolution;
  w.origin_y = -0.5 * (w.ny - 1) * c.resolution;
  const size_t n = static_cast<size_t>(w.nx) * w.ny;
  const uint64_t hill_seed = c.seed * 0x9E3779B97F4A7C15ULL + 1;
  const uint64_t warp_seed = c.seed * 0x9E3779B97F4A7C15ULL + 2;

  // Mounds: plateaus with flanks steeper than the motor can climb. A smoothstep flank
  // of width w has a peak slope of 1.5 h / w, so w = 1.5 h / tan(slope).
  std::vector<Mound> mounds;
  const double tan_slope = std::tan(c.mound_slope_deg * M_PI / 180.0);
  for (int i = 0; i < c.steep_mounds; ++i) {
    Mound m{};
    m.height = c.mound_height * rng.uniform(0.8, 1.2);
    m.flank = 1.5 * m.height / tan_slope;
    m.plateau = rng.uniform(1.5, 4.0);
    for (int tries = 0; tries < 100; ++tries) {
      m.x = rng.uniform(w.minX() + 8.0, w.maxX() - 8.0);
      m.y = rng.uniform(w.minY() + 8.0, w.maxY() - 8.0);
      if (std::hypot(m.x, m.y) > c.flat_spawn_radius + m.plateau + m.flank + 4.0) break;
    }
    mounds.push_back(m);
  }

  // Heights: fractal rolling hills + mounds, flattened around the spawn point.
  w.heights.resize(n);
  const double h_center = c.hill_amplitude * fractalNoise(0.0, 0.0, hill_seed, 4);
  for (int iy = 0; iy < w.ny; ++iy) {
    for (int ix = 0; ix < w.nx; ++ix) {
      const double x = w.origin_x + ix * c.resolution, y = w.origin_y + iy * c.resolution;
      double h = c.hill_amplitude * fractalNoise(x / c.hill_wavelength, y / c.hill_wavelength, hill_seed, 4);
      const double r = std::hypot(x, y);
      const double s = smoothstep(0.5 * c.flat_spawn_radius, 2.0 * c.flat_spawn_radius, r);
      h = h_center + (h - h_center) * s;
      for (const Mound& m : mounds) {
        const double d = std::hypot(x - m.x, y - m.y);
        h += m.height * (1.0 - smoothstep(m.plateau, m.plateau + m.flank, d));
      }
      w.heights[static_cast<size_t>(iy) * w.nx + ix] = static_cast<float>(h);
    }
  }

  // Patches: Voronoi cells of random sites on domain-warped coordinates, types dealt
  // round-robin from a shuffled deck so every type gets its share of the world.
  int single = -1;
  if (!c.single_type.empty()) {
    for (size_t t = 0; t < types_.size(); ++t)
      if (types_[t].name == c.single_type) single = static_cast<int>(t);
    if (single < 0) throw std::invalid_argument("world/single_type: no terrain type named '" + c.single_type + "'");
  }
  const int ntypes = static_cast<int>(types_.size());
  std::vector<int> deck(ntypes);
  for (int t = 0; t < ntypes; ++t) deck[t] = t;
  auto drawPatch = [&](int type) {
    const TerrainType& tt = types_[type];
    Patch p;
    p.type = type;
    p.friction = rng.uniform(tt.friction);
    p.granularity = rng.uniform(tt.roughness_granularity);
    p.amplitude = rng.uniform(tt.roughness_amplitude);
    p.sinkage = rng.uniform(tt.sinkage);
    p.rolling_resistance = rng.uniform(tt.rolling_resistance);
    p.phase = rng.uniform(0.0, 1000.0);
    return p;
  };
  struct Site { double x, y; };
  std::vector<Site> sites;
  const int npatches = std::max(1, c.patches);
  for (int i = 0; i < npatches; ++i) {
    if (i % ntypes == 0) {
      for (int k = ntypes - 1; k > 0; --k) std::swap(deck[k], deck[rng.index(k + 1)]);
    }
    w.patches.push_back(drawPatch(single >= 0 ? single : deck[i % ntypes]));
    sites.push_back({rng.uniform(w.minX(), w.maxX()), rng.uniform(w.minY(), w.maxY())});
  }
  // The spawn area is high-mobility ground so a run does not start stuck.
  int spawn_type = single;
  for (int t = 0; t < ntypes && spawn_type < 0; ++t)
    if (types_[t].mobility == Mobility::High) spawn_type = t;
  if (spawn_type < 0) spawn_type = 0;
  w.patches.push_back(drawPatch(spawn_type));
  const auto spawn_patch = static_cast<uint16_t>(w.patches.size() - 1);

  w.patch_of.resize(n);
  for (int iy = 0; iy < w.ny; ++iy) {
    for (int ix = 0; ix < w.nx; ++ix) {
      const double x = w.origin_x + ix * c.resolution, y = w.origin_y + iy * c.resolution;
      uint16_t best = 0;
      if (std::hypot(x, y) < c.flat_spawn_radius + c.patch_warp * 0.5 * fractalNoise(x / 3.0, y / 3.0, warp_seed, 2)) {
        best = spawn_patch;
      } else {
        const double wx = x + c.patch_warp * fractalNoise(x / 9.0, y / 9.0, warp_seed, 3);
        const double wy = y + c.patch_warp * fractalNoise(x / 9.0 + 37.0, y / 9.0 - 11.0, warp_seed, 3);
        double best_d = 1e300;
        for (size_t s = 0; s < sites.size(); ++s) {
          const double d = (wx - sites[s].x) * (wx - sites[s].x) + (wy - sites[s].y) * (wy - sites[s].y);
          if (d < best_d) {
            best_d = d;
            best = static_cast<uint16_t>(s);
          }
        }
      }
      w.patch_of[static_cast<size_t>(iy) * w.nx + ix] = best;
    }
  }

  // Obstacles: trees and rocks on moderate slopes, apart from each other and the spawn.
  auto place = [&](Obstacle::Kind kind, int count) {
    for (int i = 0; i < count; ++i) {
      for (int tries = 0; tries < 200; ++tries) {
        const double x = rng.uniform(w.minX() + 1.0, w.maxX() - 1.0);
        const double y = rng.uniform(w.minY() + 1.0, w.maxY() - 1.0);
        const double radius = kind == Obstacle::Tree ? rng.uniform(0.12, 0.30) : rng.uniform(0.30, 0.90);
        const double height = kind == Obstacle::Tree ? rng.uniform(4.0, 9.0) : radius * rng.uniform(0.6, 1.1);
        const double crown = kind == Obstacle::Tree ? rng.uniform(1.0, 2.2) : 0.0;
        if (std::hypot(x, y) < c.flat_spawn_radius + 2.0) continue;
        if (w.slope(x, y) > 25.0 * M_PI / 180.0) continue;
        if (w.blocked(x, y, radius + 2.0)) continue;
        Obstacle o;
        o.kind = kind;
        o.position = Eigen::Vector3d(x, y, w.height(x, y));
        o.radius = radius;
        o.height = height;
        o.crown_radius = crown;
        w.obstacles.push_back(o);
        break;
      }
    }
  };
  place(Obstacle::Tree, c.trees);
  place(Obstacle::Rock, c.rocks);

  // Lighting: sun elevation 25-70 deg, any azimuth, warm to neutral tint, matching sky.
  const double elev = rng.uniform(25.0, 70.0) * M_PI / 180.0;
  const double azim = rng.uniform(0.0, 2.0 * M_PI);
  Lighting& L = w.lighting;
  L.sun_direction = Eigen::Vector3f(std::cos(elev) * std::cos(azim), std::cos(elev) * std::sin(azim), std::sin(elev));
  const float warm = static_cast<float>(rng.uniform(0.0, 1.0));
  const float bright = static_cast<float>(rng.uniform(0.8, 1.15));
  L.sun_color = bright * Eigen::Vector3f(1.0f, 0.97f - 0.10f * warm, 0.92f - 0.25f * warm);
  L.ambient = static_cast<float>(rng.uniform(0.28, 0.42)) * Eigen::Vector3f(0.95f, 1.0f, 1.1f);
  const float haze = static_cast<float>(rng.uniform(0.0, 1.0));
  L.sky_zenith = Eigen::Vector3f(0.20f + 0.2f * haze, 0.40f + 0.15f * haze, 0.80f);
  L.sky_horizon = Eigen::Vector3f(0.70f + 0.1f * warm, 0.78f, 0.88f - 0.1f * warm);
  L.fog_distance = static_cast<float>(rng.uniform(90.0, 160.0));
  return w;
}

}  // namespace ssma_sim
