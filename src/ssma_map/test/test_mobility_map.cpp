// MobilityMap: fusion rules, BEV geometry, surface placement, 2D products, save/load.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "ssma_map/mobility_map.h"

using namespace ssma_map;

namespace {

Eigen::Isometry3d pose(double x, double y, double z, double yaw) {
  Eigen::Isometry3d t = Eigen::Isometry3d::Identity();
  t.translation() = Eigen::Vector3d(x, y, z);
  t.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return t;
}

// Class grid cell containing (x, y): {class, P(class)}; class -2 when outside the grid.
std::pair<int, float> at(const ClassGrid& g, double x, double y) {
  const long c = std::lround((x - g.spec.origin_x) / g.spec.resolution);
  const long r = std::lround((y - g.spec.origin_y) / g.spec.resolution);
  if (c < 0 || r < 0 || c >= g.spec.width || r >= g.spec.height) return {-2, 0.0f};
  const size_t i = static_cast<size_t>(r) * g.spec.width + c;
  return {g.classes[i], g.classes[i] < 0 ? 0.0f : g.probabilities[3 * i + g.classes[i]]};
}

// Flat ground at voxel height `z` over [x0, x1] x [y0, y1], seen a few times from 2 m above.
void insertGround(MobilityMap& map, double x0, double x1, double y0, double y1, double z) {
  std::vector<Eigen::Vector3f> pts;
  for (double x = x0 + 0.05; x < x1; x += 0.1)
    for (double y = y0 + 0.05; y < y1; y += 0.1) pts.emplace_back(x, y, z);
  for (int i = 0; i < 4; ++i) map.insertPointCloud(pts, Eigen::Vector3d(0.5 * (x0 + x1), 0.5 * (y0 + y1), z + 2.0));
}

// A BEV of `rows` x `cols` pixels, all with the same probabilities.
std::vector<float> uniformBev(int rows, int cols, const std::array<float, 3>& p) {
  std::vector<float> v(3 * rows * cols);
  for (int i = 0; i < rows * cols; ++i) std::copy(p.begin(), p.end(), v.begin() + 3 * i);
  return v;
}

BevGrid bevGrid(int rows, int cols, const std::vector<float>& probs, double x_min, double y_min) {
  BevGrid g;
  g.rows = rows;
  g.cols = cols;
  g.resolution = 0.1;
  g.x_min = x_min;
  g.y_min = y_min;
  g.probs = probs.data();
  return g;
}

// A grid of the tree's columns (0.1 m, anchored on column centres): one cell a column, so the
// tests below can address single columns (the shipped grid is the ground truth's 0.25 m).
MapConfig columnGrid() {
  MapConfig c;
  c.grid.resolution = c.resolution;
  c.grid.anchor_x = c.grid.anchor_y = 0.5 * c.resolution;
  return c;
}

std::string tempDir(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() / ("ssma_map_test_" + name + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir.string();
}

}  // namespace

TEST(MobilityMap, ProprioceptiveEvidenceGivesItsClassUnderTheFootprint) {
  MobilityMap map(columnGrid());
  const size_t n = map.addProprioceptive(pose(1.0, 2.0, 0.17, 0.5), {0.8f, 0.15f, 0.05f});
  EXPECT_NEAR(static_cast<double>(n), 1.30 * 0.77 / 0.01, 12.0);  // footprint area in columns
  const ClassGrid g = map.classGrid(map.exploredGridSpec());
  const auto [cls, p] = at(g, 1.05, 2.05);
  EXPECT_EQ(cls, 0);
  // One update of weight 1 from a uniform prior: the posterior is the estimate itself.
  EXPECT_NEAR(p, 0.8f, 0.02f);
  const size_t i = static_cast<size_t>(std::lround((2.05 - g.spec.origin_y) / 0.1)) * g.spec.width +
                   std::lround((1.05 - g.spec.origin_x) / 0.1);
  EXPECT_NEAR(g.probabilities[3 * i + 1], 0.15f, 0.01f);
  EXPECT_EQ(g.sources[i], kSourceProprio);
  // The bounding box's corners lie outside the rotated footprint: unexplored, unknown cost.
  EXPECT_EQ(g.classes[0], -1);
  EXPECT_EQ(g.explored[0], 0);
  EXPECT_EQ(map.costGrid(g)[0], -1);
  // Ahead of the vehicle, outside the grid altogether.
  EXPECT_EQ(at(g, 3.0, 3.5).first, -2);
}

TEST(MobilityMap, ProprioceptionOutweighsConflictingVisualEvidence) {
  MobilityMap map;
  const std::vector<float> high = uniformBev(20, 20, {0.05f, 0.05f, 0.9f});
  // The BEV covers x in [0, 2], y in [-1, 1] around a frame at (5, 0).
  for (int i = 0; i < 40; ++i) map.addVisual(pose(5.0, 0.0, 0.0, 0.0), bevGrid(20, 20, high, 0.0, -1.0));
  ClassGrid g = map.classGrid(map.exploredGridSpec());
  EXPECT_EQ(at(g, 6.05, 0.05).first, 2);
  // Visual evidence alone saturates at visual_clamp (2 nats): P = 1 / (1 + 2 exp(-2)).
  EXPECT_NEAR(at(g, 6.05, 0.05).second, 1.0 / (1.0 + 2.0 * std::exp(-2.0)), 0.02);
  // The vehicle drives onto the patch and feels low mobility.
  for (int i = 0; i < 5; ++i) map.addProprioceptive(pose(6.0, 0.0, 0.17, 0.0), {0.8f, 0.1f, 0.1f});
  g = map.classGrid(map.exploredGridSpec());
  EXPECT_EQ(at(g, 6.05, 0.05).first, 0);
  EXPECT_GT(at(g, 6.05, 0.05).second, 0.95f);
  // Many more frames of the camera disagreeing do not overturn it.
  for (int i = 0; i < 60; ++i) map.addVisual(pose(5.0, 0.0, 0.0, 0.0), bevGrid(20, 20, high, 0.0, -1.0));
  g = map.classGrid(map.exploredGridSpec());
  EXPECT_EQ(at(g, 6.05, 0.05).first, 0);
  EXPECT_EQ(at(g, 6.05, 0.95).first, 2);  // beside the footprint the camera still rules
}

TEST(MobilityMap, BevPixelsLandWhereTheConventionSays) {
  MobilityMap map;
  const int rows = 40, cols = 20;
  std::vector<float> p = uniformBev(rows, cols, {0.9f, 0.05f, 0.05f});  // near half: low
  for (int r = 0; r < 20; ++r)                                          // far half: high
    for (int c = 0; c < cols; ++c) p[3 * (r * cols + c) + 0] = 0.05f, p[3 * (r * cols + c) + 2] = 0.9f;
  for (int r = 20; r < rows; ++r)  // near-left quadrant: medium
    for (int c = 0; c < 10; ++c) p[3 * (r * cols + c) + 0] = 0.05f, p[3 * (r * cols + c) + 1] = 0.9f;
  std::vector<uint8_t> valid(rows * cols, 1);
  valid[(rows - 1) * cols + cols - 1] = 0;  // nearest-right pixel not observed
  BevGrid bev = bevGrid(rows, cols, p, 2.0, -1.0);
  bev.valid = valid.data();
  // BEV frame at (10, 20) facing +y: BEV x (ahead) is map +y, BEV y (left) is map -x.
  map.addVisual(pose(10.0, 20.0, 0.0, M_PI / 2), bev);
  const ClassGrid g = map.classGrid(map.exploredGridSpec());
  EXPECT_EQ(at(g, 10.05, 25.05).first, 2);   // 5 m ahead
  EXPECT_EQ(at(g, 10.55, 23.05).first, 0);   // 3 m ahead, 0.55 m right
  EXPECT_EQ(at(g, 9.45, 23.05).first, 1);    // 3 m ahead, 0.55 m left
  EXPECT_EQ(at(g, 10.95, 22.05).first, -1);  // the unobserved pixel
  EXPECT_EQ(at(g, 10.05, 21.55).first, -2);  // nearer than x_min: not in the grid
  // The same frame limited to 4.5 m only reaches the near rows.
  MobilityMap near;
  near.addVisual(pose(10.0, 20.0, 0.0, M_PI / 2), bev, 0.3, 4.5);
  const GridSpec s = near.exploredGridSpec();
  EXPECT_LT(s.origin_y + (s.height - 1) * s.resolution, 24.55);
}

TEST(MobilityMap, NonFiniteOrEmptyProbabilitiesAreSkipped) {
  MobilityMap map;
  std::vector<float> p = uniformBev(10, 10, {0.2f, 0.2f, 0.6f});
  p[0] = std::numeric_limits<float>::quiet_NaN();
  p[3] = p[4] = p[5] = 0.0f;
  EXPECT_EQ(map.addVisual(pose(0, 0, 0, 0), bevGrid(10, 10, p, 1.0, 0.0)), 98u);
  EXPECT_EQ(map.addProprioceptive(pose(0, 0, 0.17, 0), {NAN, 0.5f, 0.5f}), 0u);
}

TEST(MobilityMap, EvidenceGoesToTheOccupiedGroundVoxel) {
  MobilityMap map;
  insertGround(map, -2.0, 2.0, -2.0, 2.0, 0.55);
  // The pose puts the footprint plane 0.12 m above the mapped ground: within surface_search.
  map.addProprioceptive(pose(0.0, 0.0, 0.55 + 0.17 + 0.12, 0.0), {0.1f, 0.8f, 0.1f});
  const MobilityOcTree& t = map.tree();
  const MobilityOcTreeNode* ground = t.search(0.05, 0.05, 0.55);
  ASSERT_NE(ground, nullptr);
  EXPECT_TRUE(t.isNodeOccupied(ground));
  EXPECT_EQ(ground->sources(), kSourceProprio);
  const MobilityOcTreeNode* above = t.search(0.05, 0.05, 0.65);
  EXPECT_TRUE(above == nullptr || !above->hasEvidence());
  EXPECT_EQ(at(map.classGrid(map.exploredGridSpec()), 0.05, 0.05).first, 1);
}

TEST(MobilityMap, CostGridWeighsClassCosts) {
  MapConfig c = columnGrid();
  MobilityMap expected(c);
  expected.addProprioceptive(pose(0, 0, 0.17, 0), {0.8f, 0.15f, 0.05f});
  ClassGrid g = expected.classGrid(expected.exploredGridSpec());
  const size_t i = static_cast<size_t>(std::lround((0.05 - g.spec.origin_y) / 0.1)) * g.spec.width +
                   std::lround((0.05 - g.spec.origin_x) / 0.1);
  EXPECT_NEAR(expected.costGrid(g)[i], 0.8 * 90 + 0.15 * 40 + 0.05 * 5, 1.5);
  c.grid.expected_cost = false;
  MobilityMap by_class(c);
  by_class.addProprioceptive(pose(0, 0, 0.17, 0), {0.8f, 0.15f, 0.05f});
  g = by_class.classGrid(by_class.exploredGridSpec());
  EXPECT_EQ(by_class.costGrid(g)[i], 90);
}

TEST(MobilityMap, CoarserGridAveragesColumnsOnTheAnchorLattice) {
  MapConfig c;
  c.grid.resolution = 0.25;
  c.grid.anchor_x = -50.0;
  c.grid.anchor_y = -50.0;
  MobilityMap map(c);
  map.addProprioceptive(pose(3.0, 4.0, 0.17, 0.0), {0.1f, 0.1f, 0.8f});
  const GridSpec s = map.exploredGridSpec();
  EXPECT_DOUBLE_EQ(s.resolution, 0.25);
  EXPECT_NEAR(std::remainder(s.origin_x + 50.0, 0.25), 0.0, 1e-9);
  EXPECT_NEAR(std::remainder(s.origin_y + 50.0, 0.25), 0.0, 1e-9);
  EXPECT_NEAR(s.width * 0.25, 1.30, 0.5);
  const auto [cls, p] = at(map.classGrid(s), 3.0, 4.0);
  EXPECT_EQ(cls, 2);
  EXPECT_NEAR(p, 0.8f, 0.02f);
}

TEST(MobilityMap, SaveLoadRoundTripsClassesAndOccupancy) {
  MobilityMap map;
  insertGround(map, -3.0, 3.0, -3.0, 3.0, 0.05);
  map.addProprioceptive(pose(0.0, 0.0, 0.22, 0.2), {0.1f, 0.7f, 0.2f});
  const std::vector<float> high = uniformBev(20, 20, {0.1f, 0.1f, 0.8f});
  map.addVisual(pose(0.5, 0.0, 0.05, 0.0), bevGrid(20, 20, high, 1.0, -1.0));
  const std::string dir = tempDir("roundtrip");
  std::string error;
  ASSERT_TRUE(map.save(dir + "/sub/map", &error)) << error;
  ASSERT_TRUE(std::filesystem::exists(dir + "/sub/map.ot"));
  ASSERT_TRUE(std::filesystem::exists(dir + "/sub/map.bt"));
  for (const auto& e : std::filesystem::directory_iterator(dir + "/sub"))
    EXPECT_EQ(e.path().string().find(".tmp"), std::string::npos) << "left over: " << e.path();

  MobilityMap loaded;
  ASSERT_TRUE(loaded.load(dir + "/sub/map.ot", &error)) << error;
  EXPECT_EQ(loaded.tree().size(), map.tree().size());
  const GridSpec s = map.exploredGridSpec();
  ASSERT_TRUE(loaded.exploredGridSpec().sameAs(s));
  const ClassGrid a = map.classGrid(s), b = loaded.classGrid(s);
  EXPECT_EQ(a.classes, b.classes);
  EXPECT_EQ(a.probabilities, b.probabilities);
  EXPECT_EQ(at(b, 0.05, 0.05).first, 1);
  EXPECT_EQ(at(b, 2.55, 0.05).first, 2);

  octomap::OcTree bt(0.1);
  ASSERT_TRUE(bt.readBinary(dir + "/sub/map.bt"));
  EXPECT_EQ(bt.size(), map.tree().size());
  ASSERT_NE(bt.search(1.05, 1.05, 0.05), nullptr);
  EXPECT_TRUE(bt.isNodeOccupied(bt.search(1.05, 1.05, 0.05)));
  // The default map leaves the air the rays crossed unknown (occupancy/mark_unknown_free).
  EXPECT_EQ(bt.search(1.05, 1.05, 1.05), nullptr);

  // A corrupt file is refused with a reason and leaves the loaded map as it was.
  std::string bytes;
  {
    std::ifstream in(dir + "/sub/map.ot", std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::ofstream(dir + "/bad.ot", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  error.clear();
  EXPECT_FALSE(loaded.load(dir + "/bad.ot", &error));
  EXPECT_NE(error.find("bad.ot"), std::string::npos);
  EXPECT_NE(error.find("truncated"), std::string::npos) << error;
  EXPECT_EQ(loaded.classGrid(s).classes, a.classes);
  EXPECT_FALSE(loaded.load(dir + "/missing.ot", &error));
  MapConfig coarse;
  coarse.resolution = 0.2;
  coarse.grid.resolution = 0.2;
  MobilityMap other(coarse);
  EXPECT_FALSE(other.load(dir + "/sub/map.ot", &error));
  EXPECT_NE(error.find("resolution"), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(MobilityMap, BadMapFilesAreRefusedWithTheirNameAndWhatIsWrong) {
  MobilityMap map;
  insertGround(map, 0.0, 2.0, 0.0, 2.0, 0.05);
  map.addProprioceptive(pose(1.0, 1.0, 0.22, 0.0), {0.1f, 0.1f, 0.8f});
  const std::string dir = tempDir("bad_files");
  std::string error;
  ASSERT_TRUE(map.save(dir + "/map", &error)) << error;
  std::string ot;
  {
    std::ifstream in(dir + "/map.ot", std::ios::binary);
    ot.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  std::string noise(20000, '\0');
  std::mt19937 rng(3);
  for (char& c : noise) c = static_cast<char>(rng());
  std::string huge = ot;  // a node count no file of this size can hold
  const size_t size_at = huge.find("\nsize ") + 1;
  huge.replace(size_at, huge.find('\n', size_at) - size_at, "size 4000000000000");
  const std::vector<std::pair<std::string, std::string>> files = {
      {"empty.ot", ""}, {"random.ot", noise}, {"half.ot", ot.substr(0, ot.size() / 2)}, {"huge_count.ot", huge}};
  for (const auto& [name, bytes] : files) std::ofstream(dir + "/" + name, std::ios::binary) << bytes;
  std::filesystem::copy_file(dir + "/map.bt", dir + "/renamed_bt.ot");
  const std::vector<std::pair<std::string, std::string>> expected = {
      {"empty.ot", "the file is empty"},
      {"random.ot", "not an OctoMap .ot file"},
      {"half.ot", "(truncated file?)"},
      {"huge_count.ot", "header says 4000000000000 nodes"},
      {"renamed_bt.ot", "an OctoMap binary (.bt) file"},
      {"map.bt", "an OctoMap binary (.bt) file"},
      {"missing.ot", "no such map file"}};
  MobilityMap loaded;
  ASSERT_TRUE(loaded.load(dir + "/map.ot", &error)) << error;
  const GridSpec spec = map.exploredGridSpec();
  for (const auto& [name, reason] : expected) {
    error.clear();
    EXPECT_FALSE(loaded.load(dir + "/" + name, &error)) << name;
    EXPECT_EQ(error.rfind(dir + "/" + name + ": ", 0), 0u) << error;  // starts with the file's path
    EXPECT_NE(error.find(reason), std::string::npos) << error;
  }
  EXPECT_EQ(loaded.tree().size(), map.tree().size());  // refusals leave the loaded map alone
  EXPECT_EQ(loaded.classGrid(spec).classes, map.classGrid(spec).classes);
  std::filesystem::remove_all(dir);
}

TEST(MobilityMap, ExportedClassGridHasTheGroundTruthLayout) {
  MobilityMap map(columnGrid());
  map.addProprioceptive(pose(0.0, 0.0, 0.17, 0.0), {0.9f, 0.05f, 0.05f});  // low at y = 0
  map.addProprioceptive(pose(0.0, 3.0, 0.17, 0.0), {0.05f, 0.05f, 0.9f});  // high at y = 3
  const ClassGrid g = map.classGrid(map.exploredGridSpec());
  const std::string dir = tempDir("export");
  saveClassGrid(g, dir);
  const cv::Mat cls = cv::imread(dir + "/mobility_class.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(cls.rows, g.spec.height);
  ASSERT_EQ(cls.cols, g.spec.width);
  ASSERT_EQ(cls.type(), CV_8UC1);
  const int col = static_cast<int>(std::lround((0.05 - g.spec.origin_x) / 0.1));
  auto row_of = [&](double y) {
    return g.spec.height - 1 - static_cast<int>(std::lround((y - g.spec.origin_y) / 0.1));
  };
  EXPECT_EQ(cls.at<uint8_t>(row_of(3.05), col), 2);  // image row 0 is the largest y
  EXPECT_EQ(cls.at<uint8_t>(row_of(0.05), col), 0);
  EXPECT_EQ(cls.at<uint8_t>(row_of(1.55), col), 255);
  const cv::Mat explored = cv::imread(dir + "/mobility_explored.png", cv::IMREAD_UNCHANGED);
  EXPECT_EQ(explored.at<uint8_t>(row_of(1.55), col), 0);
  EXPECT_EQ(explored.at<uint8_t>(row_of(3.05), col), 255);
  EXPECT_EQ(std::filesystem::file_size(dir + "/mobility_probs.npy"),
            128u + 12u * static_cast<size_t>(g.spec.width) * g.spec.height);
  std::ifstream yaml(dir + "/mobility.yaml");
  const std::string text((std::istreambuf_iterator<char>(yaml)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("width: " + std::to_string(g.spec.width)), std::string::npos);
  std::filesystem::remove_all(dir);
}

TEST(MobilityMap, ClearForgetsEverything) {
  MobilityMap map;
  insertGround(map, 0.0, 1.0, 0.0, 1.0, 0.05);
  map.addProprioceptive(pose(0.5, 0.5, 0.22, 0.0), {0.9f, 0.05f, 0.05f});
  EXPECT_GT(map.stats().explored_area_m2, 0.5);
  map.clear();
  EXPECT_EQ(map.tree().size(), 0u);
  EXPECT_EQ(map.exploredGridSpec().width, 0);
  EXPECT_EQ(map.stats().explored_area_m2, 0.0);
}

namespace {

// The explored extent walked from the tree through OctoMap's own leaf iterator, independent of
// the tree's running bookkeeping.
GridSpec walkedExploredSpec(const MobilityMap& map) {
  const MobilityOcTree& t = map.tree();
  double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
  for (auto it = t.begin_leafs(), end = t.end_leafs(); it != end; ++it) {
    if (!it->hasEvidence()) continue;
    const double h = 0.5 * (it.getSize() - t.getResolution());  // centre to the outer voxels' centres
    x0 = std::min(x0, it.getX() - h), x1 = std::max(x1, it.getX() + h);
    y0 = std::min(y0, it.getY() - h), y1 = std::max(y1, it.getY() + h);
  }
  GridSpec s;
  const GridConfig& g = map.config().grid;
  s.resolution = g.resolution;
  if (x0 > x1) return s;
  const auto cell = [&](double v, double anchor) { return std::floor((v - anchor) / g.resolution + 0.5 + 1e-9); };
  s.origin_x = g.anchor_x + cell(x0, g.anchor_x) * g.resolution;
  s.origin_y = g.anchor_y + cell(y0, g.anchor_y) * g.resolution;
  s.width = static_cast<int>(cell(x1, g.anchor_x) - cell(x0, g.anchor_x) + 1);
  s.height = static_cast<int>(cell(y1, g.anchor_y) - cell(y0, g.anchor_y) + 1);
  return s;
}

void expectSameGrid(const ClassGrid& a, const ClassGrid& b, const std::string& when) {
  ASSERT_TRUE(a.spec.sameAs(b.spec)) << when << ": " << a.spec.width << "x" << a.spec.height << " vs "
                                     << b.spec.width << "x" << b.spec.height;
  EXPECT_EQ(a.classes, b.classes) << when;
  EXPECT_EQ(a.explored, b.explored) << when;
  EXPECT_EQ(a.sources, b.sources) << when;
  EXPECT_EQ(a.probabilities, b.probabilities) << when;  // bit for bit: the same sums in the same order
}

}  // namespace

TEST(MobilityMap, KeptExploredGridIsTheFullGridAfterEveryChange) {
  // A drive over wavy ground with patches of each class: clouds (occupancy, prunes and splits),
  // BEV frames ahead and footprints under the vehicle, the kept grid compared after each step
  // with the grid summed over the whole tree on the extent walked independently.
  MobilityMap map;
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> noise(-0.02f, 0.02f);
  const auto ground = [](double x, double y) { return 0.3 * std::sin(0.4 * x) * std::cos(0.3 * y); };
  std::vector<float> bev(3 * 30 * 40);
  int compared = 0;
  for (int step = 0; step < 60; ++step) {
    const double s = 0.5 * step, x = s, y = 2.0 * std::sin(s / 6.0), yaw = std::atan(std::cos(s / 6.0) / 3.0);
    std::vector<Eigen::Vector3f> pts;
    for (double dx = 1.0; dx < 8.0; dx += 0.07)
      for (double dy = -3.0; dy < 3.0; dy += 0.07) {
        const double px = x + dx * std::cos(yaw) - dy * std::sin(yaw), py = y + dx * std::sin(yaw) + dy * std::cos(yaw);
        pts.emplace_back(px, py, ground(px, py) + noise(rng));
      }
    map.insertPointCloud(pts, Eigen::Vector3d(x, y, ground(x, y) + 1.0));
    for (int i = 0; i < 30 * 40; ++i) {
      const int cls = ((i / 40) / 10 + step / 7) % 3;  // bands of each class, shifting as it drives
      for (int c = 0; c < 3; ++c) bev[3 * i + c] = c == cls ? 0.8f : 0.1f;
    }
    Eigen::Isometry3d bev_pose = pose(x, y, ground(x, y) + 0.17, yaw);
    map.addVisual(bev_pose, bevGrid(30, 40, bev, 1.5, -2.0));
    map.addProprioceptive(pose(x, y, ground(x, y) + 0.17, yaw),
                          step % 3 == 0 ? std::array<float, 3>{0.7f, 0.2f, 0.1f} : std::array<float, 3>{0.1f, 0.2f, 0.7f});
    if (step % 4 == 1) continue;  // changes of several steps between some publications
    const GridSpec walked = walkedExploredSpec(map);
    ASSERT_TRUE(map.exploredGridSpec().sameAs(walked)) << "step " << step;
    expectSameGrid(map.exploredClassGrid(), map.classGrid(walked), "step " + std::to_string(step));
    ++compared;
  }
  EXPECT_GT(compared, 40);
  EXPECT_GT(map.exploredGridSpec().size(), 3000u);  // the drive grew the grid well past its start (306 m^2)
  // Cleared, and reloaded from a file: the kept grid starts over.
  const std::string dir = tempDir("kept_grid");
  std::string error;
  ASSERT_TRUE(map.save(dir + "/m", &error)) << error;
  const ClassGrid before = map.classGrid(map.exploredGridSpec());
  map.clear();
  EXPECT_EQ(map.exploredClassGrid().spec.size(), 0u);
  ASSERT_TRUE(map.load(dir + "/m.ot", &error)) << error;
  expectSameGrid(map.exploredClassGrid(), before, "after load");
  map.addProprioceptive(pose(3.0, 0.5, ground(3.0, 0.5) + 0.17, 0.0), {0.9f, 0.05f, 0.05f});
  expectSameGrid(map.exploredClassGrid(), map.classGrid(walkedExploredSpec(map)), "after load and a footprint");
  std::filesystem::remove_all(dir);
}
