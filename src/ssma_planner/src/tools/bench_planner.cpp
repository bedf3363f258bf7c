// bench_planner: times the global planner on a 100 m x 100 m map at 0.25 m and the 9 tilt
// passes of the local planner with 200 obstacle cells around the band, and prints the figures
// (issue 19's targets: global <= 100 ms, all 9 passes <= 25 ms a 10 Hz cycle on 2 cores).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "ssma_planner/global_planner.h"
#include "ssma_planner/tilt_planner.h"

using namespace ssma_planner;

namespace {

double ms(std::chrono::steady_clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double percentile(std::vector<double> v, double p) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1) + 0.5))];
}

void usage() {
  std::printf(
      "usage: bench_planner [--runs N] [--cycles N] [--threads N] [--seed S]\n"
      "  Times ssma_planner's Hybrid A* on a 100 m x 100 m map at 0.25 m (random mobility\n"
      "  patches, trees) and its 9 tilt passes with 200 obstacle cells within 6 m of the band.\n"
      "  --runs N     global plans timed (default 10)\n"
      "  --cycles N   local-planner cycles timed (default 100)\n"
      "  --threads N  threads for the tilt passes (default 0: one per core)\n"
      "  --seed S     map seed (default 1)\n");
}

}  // namespace

int main(int argc, char** argv) {
  int runs = 10, cycles = 100, threads = 0;
  unsigned seed = 1;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> const char* {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_planner: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      usage();
      return 0;
    } else if (a == "--runs") {
      runs = std::atoi(next());
    } else if (a == "--cycles") {
      cycles = std::atoi(next());
    } else if (a == "--threads") {
      threads = std::atoi(next());
    } else if (a == "--seed") {
      seed = static_cast<unsigned>(std::atoi(next()));
    } else {
      std::fprintf(stderr, "bench_planner: unknown argument %s (see --help)\n", a.c_str());
      return 2;
    }
  }
  if (runs < 1 || cycles < 1 || threads < 0) {
    std::fprintf(stderr, "bench_planner: --runs and --cycles must be >= 1, --threads >= 0\n");
    return 2;
  }
  PlannerConfig config;
  config.tilt.threads = threads;
  GridGeometry g;
  g.resolution = 0.25;
  g.width = g.height = 400;
  g.origin_x = g.origin_y = -50.0;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-45.0, 45.0);
  // Mobility patches: 45 discs of one class each over high-mobility ground.
  std::vector<int8_t> cost(g.size(), 5);
  for (int p = 0; p < 45; ++p) {
    const double cx = u(rng), cy = u(rng), r = 3.0 + std::abs(u(rng)) / 9.0;
    const int8_t c = (p % 3 == 0) ? 90 : (p % 3 == 1 ? 40 : 5);
    for (int row = 0; row < g.height; ++row)
      for (int col = 0; col < g.width; ++col)
        if (std::hypot(g.centreX(col) - cx, g.centreY(row) - cy) < r) cost[static_cast<size_t>(row) * g.width + col] = c;
  }
  PlanningMap map(g, config.cost, config.vehicle, config.tilt, true);
  map.pasteCosts(g, cost);
  // 70 trees of ~0.4 m.
  for (int t = 0; t < 70; ++t) {
    const double cx = u(rng), cy = u(rng);
    if (std::hypot(cx + 40, cy + 40) < 4 || std::hypot(cx - 40, cy - 40) < 4) continue;
    for (double dx = -0.4; dx <= 0.4; dx += 0.25)
      for (double dy = -0.4; dy <= 0.4; dy += 0.25) map.markObstacle(cx + dx, cy + dy);
  }
  map.rebuild();

  GlobalPlanner global(config.global, config.vehicle);
  std::vector<double> global_ms;
  GlobalPlan plan;
  for (int r = 0; r < runs; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    plan = global.plan(map, {-40, -40, 0.0}, 40, 40);
    global_ms.push_back(ms(std::chrono::steady_clock::now() - t0));
  }
  if (!plan.ok) {
    std::fprintf(stderr, "bench_planner: no global plan: %s\n", plan.reason.c_str());
    return 1;
  }
  std::printf("global planner (Hybrid A*, 100 m x 100 m at 0.25 m, %.0f m path, %d expansions): median %.1f ms, max %.1f ms over %d runs\n",
              plan.length, plan.expansions, percentile(global_ms, 0.5), percentile(global_ms, 1.0), runs);

  // The 10 Hz loop along the path (a path point, 0.25 m, a cycle: the bands start warm), each
  // cycle with 200 obstacle cells scattered 1.5-6 m to the side of the vehicle's heading line
  // over the next 6 m (some of them on the band where the path bends: its feasibility is shown).
  TiltPlanner tilt(config);
  std::vector<double> local_ms;
  int feasible = 0;
  for (int k = 0; k < cycles; ++k) {
    const size_t i = std::min(plan.poses.size() - 30, static_cast<size_t>(k));
    const Pose2 pose = plan.poses[i];
    PlanningMap local = map;
    std::uniform_real_distribution<double> side(1.5, 6.0), along(0.0, 6.0), sign(-1.0, 1.0);
    int cells = 0;
    while (cells < 200) {
      const double s = along(rng), d = side(rng) * (sign(rng) < 0 ? -1 : 1);
      const double x = pose.x + s * std::cos(pose.yaw) - d * std::sin(pose.yaw);
      const double y = pose.y + s * std::sin(pose.yaw) + d * std::cos(pose.yaw);
      int c, r;
      if (!g.cellOf(x, y, &c, &r) || local.obstacle(static_cast<size_t>(r) * g.width + c)) continue;
      local.markObstacle(x, y);
      ++cells;
    }
    local.rebuild();
    const auto t0 = std::chrono::steady_clock::now();
    const TiltPlan tp = tilt.plan(local, plan.poses, pose, 1.2, 0.0, false);
    local_ms.push_back(ms(std::chrono::steady_clock::now() - t0));
    feasible += tp.passes[0].band.feasible ? 1 : 0;
  }
  std::printf("tilt passes (%d passes, %s threads, 200 obstacle cells): median %.1f ms, p95 %.1f ms, max %.1f ms over %d cycles (tilt-0 band feasible in %d)\n",
              config.tilt.passes, threads == 0 ? "one per core" : std::to_string(threads).c_str(),
              percentile(local_ms, 0.5), percentile(local_ms, 0.95), percentile(local_ms, 1.0), cycles, feasible);
  return 0;
}
