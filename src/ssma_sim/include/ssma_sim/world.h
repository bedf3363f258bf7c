// World model of the SSMA simulator: heightfield, terrain patches, obstacles and
// lighting, all generated from one seed. ROS-free.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace ssma_sim {

/// Mobility class of a terrain type (values match ssma_msgs/MobilityEstimate).
enum class Mobility : uint8_t { Low = 0, Medium = 1, High = 2 };

const char* mobilityName(Mobility m);

/// Closed interval a parameter of a patch is drawn from.
struct Range {
  double min = 0.0;
  double max = 0.0;
  bool contains(double v) const { return v >= min - 1e-12 && v <= max + 1e-12; }
};

/// How a terrain type looks to the camera.
struct TerrainLook {
  Eigen::Vector3f base_color{0.5f, 0.5f, 0.5f};       //!< linear RGB in [0, 1]
  Eigen::Vector3f secondary_color{0.4f, 0.4f, 0.4f};  //!< second colour of the pattern
  /// Procedural pattern: 0 asphalt/concrete, 1 grass, 2 gravel, 3 sand, 4 mud, 5 snow.
  int pattern = 0;
  double pattern_scale = 0.5;  //!< m, feature size of the pattern
};

/// One of the six terrain types (two per mobility class), from config/terrain.yaml.
struct TerrainType {
  std::string name;
  Mobility mobility = Mobility::High;
  Range friction;                //!< tyre-ground friction coefficient mu
  Range roughness_granularity;   //!< m, spatial wavelength of the micro-roughness
  Range roughness_amplitude;     //!< m, peak height of the micro-roughness
  Range sinkage;                 //!< m, the most a wheel sinks in (0 = hard ground)
  Range rolling_resistance;      //!< rolling resistance coefficient at full sinkage
  TerrainLook look;
  bool deformable() const { return sinkage.max > 0.0; }
};

/// Parameters of the world generator (defaults here; config/world.yaml overrides).
struct WorldConfig {
  uint64_t seed = 1;                //!< one seed -> one world
  double size_x = 100.0;            //!< m, extent along x (centred on the origin)
  double size_y = 100.0;            //!< m, extent along y
  double resolution = 0.25;         //!< m, heightfield and ground-truth grid spacing
  double hill_amplitude = 0.6;      //!< m, amplitude of the rolling hills (at most ~5 deg: slopes shift the accelerator less than the terrain)
  double hill_wavelength = 40.0;    //!< m, dominant wavelength of the hills
  int steep_mounds = 0;             //!< mounds whose flanks are too steep to climb (their No-Gos label any terrain low)
  double mound_height = 3.5;        //!< m
  double mound_slope_deg = 36.0;    //!< flank slope of a mound
  int patches = 45;                 //!< number of terrain patches (Voronoi cells)
  double patch_warp = 4.0;          //!< m, how far patch borders wander
  double flat_spawn_radius = 6.0;   //!< m of gentle, high-mobility ground around the origin
  int trees = 70;                   //!< number of trees
  int rocks = 50;                   //!< number of rocks
  std::string single_type;          //!< non-empty: every patch is this terrain type (tests)
};

/// A terrain patch: a type and the parameters drawn for it from the type's ranges.
struct Patch {
  int type = 0;
  double friction = 1.0;
  double granularity = 0.005;
  double amplitude = 0.0;
  double sinkage = 0.0;
  double rolling_resistance = 0.0;
  double phase = 0.0;  //!< offset of the roughness noise, so equal types differ
};

/// A tree or a rock: a static obstacle for the vehicle and the camera.
struct Obstacle {
  enum Kind : uint8_t { Tree = 0, Rock = 1 };
  Kind kind = Tree;
  Eigen::Vector3d position{0, 0, 0};  //!< m, base on the ground
  double radius = 0.2;                //!< m, trunk radius (tree) or rock radius
  double height = 5.0;                //!< m, tree height or rock height
  double crown_radius = 1.5;          //!< m (trees)
};

/// Lighting of one world, randomised from its seed.
struct Lighting {
  Eigen::Vector3f sun_direction{0.3f, 0.2f, 0.9f};  //!< unit vector towards the sun
  Eigen::Vector3f sun_color{1.0f, 0.95f, 0.85f};
  Eigen::Vector3f ambient{0.35f, 0.38f, 0.42f};
  Eigen::Vector3f sky_zenith{0.25f, 0.45f, 0.80f};
  Eigen::Vector3f sky_horizon{0.70f, 0.80f, 0.90f};
  float fog_distance = 120.0f;  //!< m at which distant terrain has faded to the horizon colour
};

/// A generated world. Grids are row-major, index iy * nx + ix; sample (ix, iy) lies
/// at (origin_x + ix * resolution, origin_y + iy * resolution) in the map frame.
class World {
 public:
  int nx = 0;
  int ny = 0;
  double resolution = 0.25;
  double origin_x = 0.0;
  double origin_y = 0.0;
  std::vector<float> heights;      //!< m
  std::vector<uint16_t> patch_of;  //!< patch index per sample
  std::vector<Patch> patches;
  std::vector<TerrainType> types;
  std::vector<Obstacle> obstacles;
  Lighting lighting;
  uint64_t seed = 0;

  /// Bilinear height of the terrain (without micro-roughness) at (x, y); clamps at the border.
  double height(double x, double y) const;
  /// Unit surface normal at (x, y).
  Eigen::Vector3d normal(double x, double y) const;
  /// Slope in radians at (x, y).
  double slope(double x, double y) const;
  /// Patch under (x, y) (nearest sample).
  const Patch& patchAt(double x, double y) const;
  const TerrainType& typeAt(double x, double y) const { return types[patchAt(x, y).type]; }
  /// Micro-roughness height offset of the ground at (x, y), m, from its patch's parameters.
  double roughness(double x, double y) const;
  bool inside(double x, double y, double margin = 0.0) const;
  double minX() const { return origin_x; }
  double minY() const { return origin_y; }
  double maxX() const { return origin_x + (nx - 1) * resolution; }
  double maxY() const { return origin_y + (ny - 1) * resolution; }
  /// Ground-truth class per sample: 0 low, 1 medium, 2 high, 100 obstacle.
  std::vector<int8_t> classGrid() const;
  /// Terrain type index per sample (obstacles keep their ground's type).
  std::vector<int8_t> typeGrid() const;
  /// True where an obstacle covers (x, y) (grown by `margin` m).
  bool blocked(double x, double y, double margin = 0.0) const;
  /// 64-bit hash of every grid, patch, obstacle and light: equal worlds hash equal.
  uint64_t fingerprint() const;

 private:
  int sampleIndex(double x, double y) const;
};

/// Builds a World from a WorldConfig and the terrain types.
class TerrainGenerator {
 public:
  TerrainGenerator(WorldConfig config, std::vector<TerrainType> types);
  /// Deterministic: the same config and types give the same world on every run.
  World generate() const;

 private:
  WorldConfig config_;
  std::vector<TerrainType> types_;
};

/// Smooth deterministic 2-D value noise in [-1, 1] (seeded hash lattice, quintic fade).
double valueNoise(double x, double y, uint64_t seed);
/// Fractal sum of `octaves` value-noise layers, roughly in [-1, 1].
double fractalNoise(double x, double y, uint64_t seed, int octaves);

}  // namespace ssma_sim
