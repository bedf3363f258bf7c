// A map save survives SIGKILL at any point. A writer process saves a realistic map again and
// again, one marker voxel more each time, and is killed at random moments (seeded); after
// every kill map.ot and map.bt must each load and be the last save the writer reported or
// the one after it, never a part of one, and the temporaries it left must not break the
// next save.
#include <gtest/gtest.h>
#include <octomap/OcTree.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <thread>

#include "ssma_config/atomic_file.h"
#include "ssma_map/mobility_map.h"

using namespace ssma_map;
using namespace ssma_config;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kKills = 25;
constexpr int kMarkersPerRow = 190;
constexpr double kHalfSide = 20.0;  // m: the mapped ground is 40 m x 40 m
constexpr double kMarkerZ = 2.05;   // m: marker voxels hang in the air, above any ground voxel

double ground(double x, double y) { return 0.4 * std::sin(0.31 * x) * std::cos(0.23 * y) + 0.1 * std::sin(1.7 * x); }

// Wavy ground seen from above in 10 m tiles, with class evidence from a drive and BEV frames:
// the size of a map after a few minutes of driving (about 0.5 M nodes).
MobilityMap realisticMap() {
  MobilityMap map;
  for (double tx = -kHalfSide; tx < kHalfSide; tx += 10.0) {
    for (double ty = -kHalfSide; ty < kHalfSide; ty += 10.0) {
      std::vector<Eigen::Vector3f> pts;
      for (double x = tx + 0.05; x < tx + 10.0; x += 0.1)
        for (double y = ty + 0.05; y < ty + 10.0; y += 0.1) pts.emplace_back(x, y, ground(x, y));
      for (int i = 0; i < 3; ++i) map.insertPointCloud(pts, Eigen::Vector3d(tx + 5.0, ty + 5.0, 3.0));
    }
  }
  std::vector<float> bev(3 * 80 * 80);
  for (int i = 0; i < 80 * 80; ++i) {
    const float high = 0.2f + 0.6f * static_cast<float>(i % 80) / 80.0f;
    bev[3 * i] = 0.1f, bev[3 * i + 1] = 0.9f - high, bev[3 * i + 2] = high;
  }
  BevGrid g;
  g.rows = g.cols = 80;
  g.resolution = 0.1;
  g.x_min = 0.5;
  g.y_min = -4.0;
  g.probs = bev.data();
  for (double s = -kHalfSide + 1.0; s < kHalfSide - 1.0; s += 0.5) {
    Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
    base.translation() = Eigen::Vector3d(s, 3.0 * std::sin(s / 6.0), ground(s, 3.0 * std::sin(s / 6.0)) + 0.17);
    map.addProprioceptive(base, {0.2f, 0.6f, 0.2f});
    if (std::fmod(s + 100.0, 2.0) < 0.25) map.addVisual(base, g, 0.3, 0.0);
  }
  return map;
}

Eigen::Vector3d markerAt(int generation) {
  return Eigen::Vector3d(-kHalfSide + 0.05 + 0.2 * (generation % kMarkersPerRow),
                         kHalfSide + 0.55 + 0.2 * (generation / kMarkersPerRow), kMarkerZ);
}

// Generation g's marker: a proprioceptive estimate under a one-voxel footprint, which also
// makes the voxel occupied (proprio_marks_ground), so the .bt shows it too.
void addMarker(MobilityMap& map, int generation) {
  Eigen::Isometry3d base = Eigen::Isometry3d::Identity();
  base.translation() = markerAt(generation);
  FootprintConfig one_voxel;
  one_voxel.length = one_voxel.width = 0.05;
  one_voxel.base_height = 0.0;
  ASSERT_EQ(map.addProprioceptive(base, {0.1f, 0.1f, 0.8f}, one_voxel, 1.0), 1u);
}

// The generation a file holds: its markers must be exactly 1..g. -1 when they are not.
template <class Present>
int generationOf(int max_generation, Present present) {
  int g = 0;
  while (g < max_generation + 2 && present(markerAt(g + 1))) ++g;
  for (int k = g + 1; k <= max_generation + 2; ++k)
    if (present(markerAt(k))) return -1;
  return g;
}

int otGeneration(const std::string& path, int max_generation, std::string* error) {
  MobilityMap loaded;
  if (!loaded.load(path, error)) return -1;
  return generationOf(max_generation, [&](const Eigen::Vector3d& p) {
    const MobilityOcTreeNode* n = loaded.tree().search(p.x(), p.y(), p.z());
    return n && n->hasEvidence();
  });
}

int btGeneration(const std::string& path, int max_generation) {
  octomap::OcTree bt(0.1);
  if (!bt.readBinary(path) || bt.size() == 0) return -1;
  return generationOf(max_generation, [&](const Eigen::Vector3d& p) {
    const octomap::OcTreeNode* n = bt.search(p.x(), p.y(), p.z());
    return n && bt.isNodeOccupied(n);
  });
}

struct Writer {
  pid_t pid;
  int reports;  //!< read end of the pipe the writer reports each finished save on
};

// Forks a writer that owns a copy of `map` and saves generation after generation from
// `first` on, writing each one's number to the pipe once save() has returned.
Writer startWriter(MobilityMap& map, const std::string& base, int first) {
  int fds[2];
  EXPECT_EQ(::pipe(fds), 0);
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(fds[0]);
    for (int g = first; g < first + 1000; ++g) {
      addMarker(map, g);
      std::string error;
      if (!map.save(base, &error)) {
        std::fprintf(stderr, "writer: %s\n", error.c_str());
        ::_exit(3);
      }
      const int32_t v = g;
      if (::write(fds[1], &v, sizeof v) != sizeof v) ::_exit(4);
    }
    ::_exit(0);
  }
  ::close(fds[1]);
  return {pid, fds[0]};
}

int lastReported(int fd, int before) {
  int32_t v;
  int last = before;
  while (::read(fd, &v, sizeof v) == sizeof v) last = std::max(last, static_cast<int>(v));
  ::close(fd);
  return last;
}

std::vector<std::string> temporaries(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp") != std::string::npos) out.push_back(e.path().filename().string());
  return out;
}

}  // namespace

TEST(MapFileKill, SaveKilledAtRandomPointsLeavesTheOldOrTheNewFileWhole) {
  const auto dir = std::filesystem::temp_directory_path() / ("ssma_map_kill_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string base = (dir / "map").string();

  MobilityMap map = realisticMap();
  std::string error;
  const auto t0 = Clock::now();
  ASSERT_TRUE(map.save(base, &error)) << error;  // generation 0: no marker
  const double save_s = std::chrono::duration<double>(Clock::now() - t0).count();
  const auto ot_bytes = std::filesystem::file_size(base + ".ot");
  const auto bt_bytes = std::filesystem::file_size(base + ".bt");

  std::mt19937 rng(16);
  // Kills from just after the fork to three saves later: inside either file's write, between
  // the two, and between saves.
  std::uniform_real_distribution<double> delay_s(0.0, 3.0 * save_s);
  // generation: the newest save on disk (and in `map`); prev_bt: the .bt's, which may lag.
  int generation = 0, prev_bt = 0, saves = 0, mid_save = 0, between_files = 0, newer = 0;
  for (int kill = 0; kill < kKills; ++kill) {
    const Writer w = startWriter(map, base, generation + 1);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay_s(rng)));
    ASSERT_EQ(::kill(w.pid, SIGKILL), 0);
    int status = 0;
    ASSERT_EQ(::waitpid(w.pid, &status, 0), w.pid);
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL)
        << "the writer ended by itself (exit " << WEXITSTATUS(status) << "): a save failed";
    const int reported = lastReported(w.reports, -1);
    if (reported >= 0) saves += reported - generation;
    // The writer's own temporary is there: the kill came while a file was being written.
    if (std::filesystem::exists(temporaryPath(base + ".ot", w.pid)) ||
        std::filesystem::exists(temporaryPath(base + ".bt", w.pid)))
      ++mid_save;

    // Each file is whole: the last save reported (else the one before this writer) or the
    // save after it, renamed but not yet reported.
    const int ot_was = reported >= 0 ? reported : generation;
    const int bt_was = reported >= 0 ? reported : prev_bt;
    error.clear();
    const int ot = otGeneration(base + ".ot", ot_was + 1, &error);
    const int bt = btGeneration(base + ".bt", ot_was + 1);
    ASSERT_TRUE(ot == ot_was || ot == ot_was + 1)
        << "kill " << kill << ": map.ot holds generation " << ot << ", expected " << ot_was << " or one more " << error;
    ASSERT_TRUE(bt == bt_was || bt == ot_was + 1)
        << "kill " << kill << ": map.bt holds generation " << bt << ", expected " << bt_was << " or " << ot_was + 1;
    ASSERT_LE(bt, ot) << "the .bt is written after the .ot";
    if (bt != ot) ++between_files;
    if (ot > generation) ++newer;
    while (generation < ot) addMarker(map, ++generation);
    prev_bt = bt;
  }
  // The temporaries of the last killed writer are removed by the next save.
  ASSERT_TRUE(map.save(base, &error)) << error;
  EXPECT_EQ(temporaries(dir.string()), std::vector<std::string>());
  EXPECT_EQ(otGeneration(base + ".ot", generation, &error), generation) << error;

  std::printf(
      "map save kill test: %d kills, %d mid-save (a temporary left), %d times a newer .ot than before the "
      "writer started, %d with the .bt a save behind the .ot, %d saves reported; map %zu nodes, .ot %.1f MB, "
      ".bt %.1f MB, one save %.0f ms\n",
      kKills, mid_save, newer, between_files, saves, map.tree().size(), ot_bytes / 1e6, bt_bytes / 1e6, 1e3 * save_s);
  // Most kills land mid-write; if few did, the test proved little.
  EXPECT_GE(mid_save, kKills / 3);
  std::filesystem::remove_all(dir);
}

TEST(AtomicFile, OnlyTheTemporariesOfDeadWritersAreRemoved) {
  const auto dir = std::filesystem::temp_directory_path() / ("ssma_atomic_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  const std::string target = (dir / "map.ot").string();
  const pid_t dead = ::fork();
  if (dead == 0) ::_exit(0);
  ASSERT_EQ(::waitpid(dead, nullptr, 0), dead);
  const std::string stale = temporaryPath(target, dead), alive = temporaryPath(target, ::getppid());
  const std::string other = temporaryPath((dir / "map.bt").string(), dead);
  for (const std::string& p : {stale, alive, other}) std::ofstream(p) << "part of a file";
  ASSERT_TRUE(writeFileAtomically(target, [](std::ostream& s) { return static_cast<bool>(s << "whole"); }));
  EXPECT_FALSE(std::filesystem::exists(stale));
  EXPECT_TRUE(std::filesystem::exists(alive));  // a live writer's (pid of our parent)
  EXPECT_TRUE(std::filesystem::exists(other));  // another target's
  std::ifstream in(target);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()), "whole");
  // A failed write leaves the previous file and no temporary of its own.
  std::string error;
  EXPECT_FALSE(writeFileAtomically(target, [](std::ostream& s) { return !(s << "half"); }, &error));
  EXPECT_NE(error.find(temporaryPath(target, ::getpid())), std::string::npos) << error;
  EXPECT_FALSE(std::filesystem::exists(temporaryPath(target, ::getpid())));
  std::ifstream again(target);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(again), std::istreambuf_iterator<char>()), "whole");
  std::filesystem::remove_all(dir);
}
