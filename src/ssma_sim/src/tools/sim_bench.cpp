// sim_bench: real-time factor of the simulator core with the camera on or off.
// Usage: sim_bench CONFIG_DIR [--seconds S] [--camera on|off] [--seed N]
// Prints one JSON line. Pin it to one core with `taskset -c 0` (scripts/bench_sim.sh does).
#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include "ssma_sim/config_loader.h"
#include "ssma_sim/terrain_renderer.h"

int main(int argc, char** argv) {
  if (argc < 2 || !std::strcmp(argv[1], "--help") || !std::strcmp(argv[1], "-h")) {
    std::printf("usage: sim_bench CONFIG_DIR [--seconds S] [--camera on|off] [--seed N]\n"
                "Drives the default world in circles of changing speed and prints the real-time factor.\n");
    return argc < 2 ? 2 : 0;
  }
  double seconds = 60.0;
  bool camera = true;
  long seed = 1;
  for (int i = 2; i + 1 < argc; i += 2) {
    const std::string k = argv[i], v = argv[i + 1];
    if (k == "--seconds") seconds = std::stod(v);
    else if (k == "--camera") camera = v == "on";
    else if (k == "--seed") seed = std::stol(v);
    else {
      std::fprintf(stderr, "sim_bench: unknown option %s\n", k.c_str());
      return 2;
    }
  }
  try {
    ssma_sim::SimulatorConfig c = ssma_sim::loadSimulatorConfigDir(argv[1]);
    c.world.seed = static_cast<uint64_t>(seed);
    c.sensors.camera.enabled = camera;
    const auto t_setup = std::chrono::steady_clock::now();
    ssma_sim::Simulator sim(c);
    std::unique_ptr<ssma_sim::TerrainRenderer> renderer;
    if (camera) renderer = std::make_unique<ssma_sim::TerrainRenderer>(sim.world(), sim.camera());
    std::vector<uint8_t> rgb;
    const double setup_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_setup).count();
    const auto t0 = std::chrono::steady_clock::now();
    long frames = 0;
    double render_s = 0.0;
    while (sim.time() < seconds) {
      if (sim.steps() % 20 == 0) {
        ssma_sim::DriveCommand cmd;
        cmd.speed = 1.0 + 0.8 * std::sin(0.1 * sim.time());
        cmd.steering = 0.25 * std::sin(0.05 * sim.time());
        sim.command(cmd);
      }
      const ssma_sim::SensorEvents ev = sim.step();
      if (ev.camera && renderer) {
        const auto r0 = std::chrono::steady_clock::now();
        renderer->render(sim.cameraPose(), &rgb);
        render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - r0).count();
        ++frames;
      }
    }
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    rusage ru{};
    getrusage(RUSAGE_SELF, &ru);
    std::printf("{\"camera\": %s, \"width\": %d, \"height\": %d, \"sim_s\": %.1f, \"wall_s\": %.3f, "
                "\"real_time_factor\": %.2f, \"frames\": %ld, \"frames_per_wall_s\": %.1f, \"render_ms\": %.2f, "
                "\"setup_s\": %.2f, \"max_rss_mb\": %.1f}\n",
                camera ? "true" : "false", c.sensors.camera.width, c.sensors.camera.height, sim.time(), wall,
                sim.time() / wall, frames, frames / wall, frames ? 1000.0 * render_s / frames : 0.0, setup_s,
                ru.ru_maxrss / 1024.0);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "sim_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
