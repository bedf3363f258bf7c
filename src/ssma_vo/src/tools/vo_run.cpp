// vo_run: the visual odometry over an image folder, offline (no ROS). Writes the camera's
// TUM trajectory, prints progress and a summary, optionally the figures as JSON.
//
// Exit status: 0 done; 2 bad arguments or inputs (the error names them); 1 the run failed.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <ostream>
#include <stdexcept>
#include <string>
#include <vector>

#include "image_sequence.h"
#include "vo_node_config.h"
#include "ssma_config/atomic_file.h"
#include "ssma_vo/config_loader.h"
#include "ssma_vo/trajectory_io.h"
#include "ssma_vo/visual_odometry.h"

using namespace ssma_vo;
using Clock = std::chrono::steady_clock;

namespace {

const char* kUsage = R"(usage: vo_run --images DIR --camera-height H --out TRAJ.txt [options]

Runs the monocular visual odometry over the frames of DIR and writes the camera's
trajectory (odom -> camera_optical_frame, TUM format: stamp tx ty tz qx qy qz qw).

  --images DIR         KITTI odometry layout (image_0/ or image_2/, times.txt, calib.txt)
                       or TUM layout (rgb.txt, rgb/)
  --intrinsics FILE    calib.txt (P0 for image_0/, P2 for image_2/), intrinsics YAML or a
                       ROS camera_info YAML; default DIR/calib.txt (KITTI), DIR/camera.yaml
  --camera-height H    m of the camera above the ground (needed by --scale ground|both)
  --camera-pitch DEG   downward pitch of the camera (default 0); unused when DIR/camera.yaml
                       gives base_to_camera
  --scale SOURCE       ground | wheel | both | none (default ground, or the --config file's)
  --config FILE        the odometry's parameters (config/vo.yaml, vo_node's file; the flags
                       above override it)
  --out FILE           the trajectory, written atomically
  --stats FILE.json    the run's figures (frames, fps, ms per frame, statuses, issues)
  --frame-log FILE     one line a frame: index stamp status tracked inliers keyframe issue
  --max-frames N       the first N frames only
  --quiet              no progress and no summary
  --help               this text

Exit status: 0 done, 2 bad arguments or inputs, 1 the run failed.
)";

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Options {
  std::string images, intrinsics, out, stats, config, frame_log;
  double camera_height = std::numeric_limits<double>::quiet_NaN();
  double camera_pitch_deg = 0;
  std::string scale;  // "": the config's (ground by default)
  long max_frames = 0;  // 0: all
  bool quiet = false;
};

double numberArg(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end || !std::isfinite(v)) throw UsageError(flag + ": expected a number, got '" + text + "'");
  return v;
}

// Returns false for --help.
bool parseArgs(int argc, char** argv, Options* o) {
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") return false;
    if (flag == "--quiet") {
      o->quiet = true;
      continue;
    }
    if (flag.rfind("--", 0) != 0) throw UsageError("unexpected '" + flag + "'");
    if (i + 1 >= argc || std::string(argv[i + 1]).rfind("--", 0) == 0) throw UsageError(flag + ": needs a value");
    const std::string value = argv[++i];
    if (flag == "--images") {
      o->images = value;
    } else if (flag == "--intrinsics") {
      o->intrinsics = value;
    } else if (flag == "--out") {
      o->out = value;
    } else if (flag == "--stats") {
      o->stats = value;
    } else if (flag == "--frame-log") {
      o->frame_log = value;
    } else if (flag == "--camera-height") {
      o->camera_height = numberArg(flag, value);
      if (!(o->camera_height > 0 && o->camera_height < 100)) throw UsageError(flag + ": expected 0 < H < 100 m");
    } else if (flag == "--camera-pitch") {
      o->camera_pitch_deg = numberArg(flag, value);
      if (std::abs(o->camera_pitch_deg) >= 90) throw UsageError(flag + ": expected -90 < DEG < 90");
    } else if (flag == "--scale") {
      o->scale = value;
    } else if (flag == "--config") {
      o->config = value;
    } else if (flag == "--max-frames") {
      const double n = numberArg(flag, value);
      if (!(n >= 1 && n == std::floor(n) && n < 1e9)) throw UsageError(flag + ": expected a positive integer");
      o->max_frames = static_cast<long>(n);
    } else {
      throw UsageError("unknown option '" + flag + "'");
    }
  }
  if (o->images.empty()) throw UsageError("--images DIR is required");
  if (o->out.empty()) throw UsageError("--out FILE is required");
  if (!o->scale.empty() && o->scale != "ground" && o->scale != "wheel" && o->scale != "both" && o->scale != "none") {
    throw UsageError("--scale: expected ground, wheel, both or none, got '" + o->scale + "'");
  }
  if (std::isnan(o->camera_height) && o->config.empty() && (o->scale.empty() || o->scale == "ground" || o->scale == "both")) {
    throw UsageError("--camera-height H is required with --scale " + (o->scale.empty() ? std::string("ground") : o->scale));
  }
  return true;
}

std::string defaultIntrinsics(const Options& o, const ImageSequence& seq) {
  const std::filesystem::path dir(o.images);
  if (seq.layout == "kitti") return (dir / "calib.txt").string();
  if (std::filesystem::is_regular_file(dir / "camera.yaml")) return (dir / "camera.yaml").string();
  throw InputError(o.images + ": a TUM folder needs --intrinsics FILE (YAML) or a camera.yaml");
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = static_cast<size_t>(std::ceil(p / 100.0 * v.size()));
  return v[std::clamp<size_t>(k, 1, v.size()) - 1];
}

std::string jsonString(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char esc[8];
      std::snprintf(esc, sizeof(esc), "\\u%04x", c);
      out += esc;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

/// What a run did, for the summary and --stats.
struct RunFigures {
  std::string layout, scale, trajectory;
  int width = 0, height = 0, channels = 0;
  double wall_s = 0, ms_mean = 0, ms_p95 = 0, ms_max = 0;
  VoStats stats;
  long frames() const { return stats.frames; }
  double fps() const { return wall_s > 0 ? stats.frames / wall_s : 0; }
};

void writeStatsJson(std::ostream& out, const RunFigures& f) {
  const VoStats& s = f.stats;
  char numbers[512];
  std::snprintf(numbers, sizeof(numbers),
                "  \"frames\": %ld,\n  \"wall_s\": %.3f,\n  \"fps\": %.2f,\n  \"ms_mean\": %.3f,\n"
                "  \"ms_p95\": %.3f,\n  \"ms_max\": %.3f,\n  \"width\": %d,\n  \"height\": %d,\n  \"channels\": %d,\n",
                s.frames, f.wall_s, f.fps(), f.ms_mean, f.ms_p95, f.ms_max, f.width, f.height, f.channels);
  out << "{\n  \"layout\": " << jsonString(f.layout) << ",\n  \"scale\": " << jsonString(f.scale)
      << ",\n  \"trajectory\": " << jsonString(f.trajectory) << ",\n"
      << numbers;
  out << "  \"status\": {\"tracking\": " << s.tracking << ", \"still\": " << s.still
      << ", \"initializing\": " << s.initializing << ", \"lost\": " << s.lost << ", \"rejected\": " << s.rejected
      << "},\n";
  out << "  \"keyframes\": " << s.keyframes << ",\n  \"initialisations\": " << s.initialisations
      << ",\n  \"tracking_losses\": " << s.tracking_losses
      << ",\n  \"starts_beyond_wheels\": " << s.starts_beyond_wheels << ",\n  \"wheel_spin\": " << s.wheel_spin
      << ",\n  \"issues\": {";
  bool first = true;
  for (const auto& [kind, n] : s.issues) {
    out << (first ? "" : ", ") << jsonString(kind) << ": " << n;
    first = false;
  }
  out << "}\n}\n";
}

void printSummary(const RunFigures& f) {
  const VoStats& s = f.stats;
  std::printf("vo_run: %ld frames (%dx%d, %s) in %.1f s: %.1f fps; %.2f ms a frame mean, %.2f ms 95th percentile\n",
              s.frames, f.width, f.height, f.channels == 1 ? "grey" : "colour", f.wall_s, f.fps(), f.ms_mean,
              f.ms_p95);
  std::printf("  frames: tracking %ld, still %ld, initializing %ld, lost %ld, rejected %ld\n", s.tracking, s.still,
              s.initializing, s.lost, s.rejected);
  std::printf("  keyframes %ld, initialisations %ld, tracking losses %ld\n", s.keyframes, s.initialisations,
              s.tracking_losses);
  std::printf("  issues:");
  if (s.issues.empty()) std::printf(" none");
  bool first = true;
  for (const auto& [kind, n] : s.issues) {
    std::printf("%s %s %ld", first ? "" : ",", kind.c_str(), n);
    first = false;
  }
  std::printf("\n  trajectory: %s\n", f.trajectory.c_str());
}

// The intrinsics for frames of `first`'s size; a calib.txt does not give the size, the images do.
PinholeCamera cameraFor(const std::string& intrinsics, int camera_index, const cv::Mat& first,
                        const std::string& first_name) {
  PinholeCamera camera = loadIntrinsics(intrinsics, camera_index);
  if (camera.width == 0) {
    camera.width = first.cols;
    camera.height = first.rows;
    camera.validate(intrinsics);
  } else if (camera.width != first.cols || camera.height != first.rows) {
    throw InputError(intrinsics + ": intrinsics of a " + std::to_string(camera.width) + "x" +
                     std::to_string(camera.height) + " image, but " + first_name + " is " +
                     std::to_string(first.cols) + "x" + std::to_string(first.rows));
  }
  return camera;
}

// The flags' config; the mount from DIR/camera.yaml when it has one, else from the height and
// pitch. `mount` says which.
VoConfig configFor(const Options& o, std::string* mount) {
  VoConfig config;
  if (!o.config.empty()) {
    try {
      config = loadVoConfigFile(o.config, voNodeConfigKeys());
    } catch (const std::exception& e) {
      throw InputError("--config " + o.config + ": " + e.what());
    }
  }
  if (!o.scale.empty()) config.scale_source = scaleSourceFromString(o.scale);
  if (!std::isnan(o.camera_height)) config.camera_height = o.camera_height;
  const std::string mount_file = (std::filesystem::path(o.images) / "camera.yaml").string();
  if (std::filesystem::is_regular_file(mount_file) && readCameraMount(mount_file, &config.base_to_camera)) {
    *mount = mount_file;
  } else {
    config.base_to_camera = pitchedCameraMount(config.camera_height, o.camera_pitch_deg);
    char text[64];
    std::snprintf(text, sizeof(text), "pitched down %g deg", o.camera_pitch_deg);
    *mount = text;
  }
  return config;
}

int run(const Options& o) {
  const ImageSequence seq = openImageSequence(o.images);
  const size_t n = o.max_frames > 0 ? std::min<size_t>(o.max_frames, seq.images.size()) : seq.images.size();
  const std::string intrinsics = o.intrinsics.empty() ? defaultIntrinsics(o, seq) : o.intrinsics;
  bool bgr = false;
  const cv::Mat image = readFrame(seq.images[0], &bgr);
  const PinholeCamera camera = cameraFor(intrinsics, seq.camera, image, seq.images[0]);
  std::string mount;
  const VoConfig config = configFor(o, &mount);
  VisualOdometry vo(camera, config);
  if (!o.quiet) {
    std::fprintf(stderr, "vo_run: %zu frames of %s (%s), intrinsics %s, mount %s\n", n, seq.image_dir.c_str(),
                 seq.layout.c_str(), intrinsics.c_str(), mount.c_str());
  }
  const std::vector<double> wheel = readWheelSpeeds(o.images, seq.stamps);
  const std::vector<Eigen::Vector3d> gyro = readGyroRates(o.images, seq.stamps);
  const std::string scale = toString(config.scale_source);
  if (!o.quiet && wheel.empty() && (scale == "wheel" || scale == "both")) {
    std::fprintf(stderr, "vo_run: note: %s has no wheel_speed.txt; --scale %s gets no wheel speeds\n", o.images.c_str(),
                 scale.c_str());
  }

  std::vector<StampedPose> trajectory;
  std::string frame_lines;  // --frame-log, written with the trajectory
  std::vector<double> ms;
  trajectory.reserve(n);
  ms.reserve(n);
  RunFigures figures;
  figures.width = image.cols;
  figures.height = image.rows;
  figures.channels = image.channels();
  const Clock::time_point start = Clock::now();
  size_t reported = 0;  // 5 % steps of progress shown
  for (size_t i = 0; i < n; ++i) {
    FrameInput frame;
    frame.stamp = seq.stamps[i];
    frame.image = i == 0 ? image : readFrame(seq.images[i], &bgr);
    frame.bgr = bgr;
    if (!wheel.empty()) frame.wheel_speed = wheel[i];
    if (!gyro.empty()) frame.gyro = gyro[i];
    if (frame.image.size() != image.size()) {
      throw InputError("image " + seq.images[i] + " is " + std::to_string(frame.image.cols) + "x" +
                       std::to_string(frame.image.rows) + ", the first was " + std::to_string(image.cols) + "x" +
                       std::to_string(image.rows));
    }
    const FrameResult result = vo.process(frame);
    trajectory.push_back({frame.stamp, result.odom_to_camera});
    if (!o.frame_log.empty()) {
      char line[96];
      std::snprintf(line, sizeof(line), "%zu %.9f %s %d %d %d ", i, frame.stamp, toString(result.status).c_str(),
                    result.tracked, result.inliers, result.keyframe ? 1 : 0);
      frame_lines += line + (result.issue.empty() ? std::string("-") : result.issue) + "\n";
    }
    ms.push_back(result.ms);
    if (!o.quiet && (i + 1) * 20 / n > reported) {
      reported = (i + 1) * 20 / n;
      const double wall = std::chrono::duration<double>(Clock::now() - start).count();
      std::fprintf(stderr, "vo_run: %3zu%% %zu/%zu frames, %.1f fps, %s\n", (i + 1) * 100 / n, i + 1, n,
                   wall > 0 ? (i + 1) / wall : 0.0, toString(result.status).c_str());
    }
  }
  figures.wall_s = std::chrono::duration<double>(Clock::now() - start).count();
  figures.stats = vo.stats();
  figures.layout = seq.layout;
  figures.scale = scale;
  figures.trajectory = o.out;
  for (double m : ms) figures.ms_mean += m / ms.size();
  figures.ms_p95 = percentile(ms, 95);
  figures.ms_max = ms.empty() ? 0 : *std::max_element(ms.begin(), ms.end());

  std::string error;
  if (!writeTumTrajectory(o.out, trajectory, &error)) {
    std::fprintf(stderr, "vo_run: cannot write the trajectory: %s\n", error.c_str());
    return 1;
  }
  const auto write_log = [&frame_lines](std::ostream& out) {
    out << "# index stamp status tracked inliers keyframe issue\n" << frame_lines;
    return static_cast<bool>(out);
  };
  if (!o.frame_log.empty() && !ssma_config::writeFileAtomically(o.frame_log, write_log, &error)) {
    std::fprintf(stderr, "vo_run: cannot write the frame log: %s\n", error.c_str());
    return 1;
  }
  const auto write_stats = [&figures](std::ostream& out) {
    writeStatsJson(out, figures);
    return static_cast<bool>(out);
  };
  if (!o.stats.empty() && !ssma_config::writeFileAtomically(o.stats, write_stats, &error)) {
    std::fprintf(stderr, "vo_run: cannot write the stats: %s\n", error.c_str());
    return 1;
  }
  if (!o.quiet) printSummary(figures);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  Options options;
  try {
    if (!parseArgs(argc, argv, &options)) {
      std::fputs(kUsage, stdout);
      return 0;
    }
  } catch (const UsageError& e) {
    std::fprintf(stderr, "vo_run: %s (--help for usage)\n", e.what());
    return 2;
  }
  try {
    return run(options);
  } catch (const InputError& e) {
    std::fprintf(stderr, "vo_run: %s\n", e.what());
    return 2;
  } catch (const IntrinsicsError& e) {
    std::fprintf(stderr, "vo_run: bad intrinsics: %s\n", e.what());
    return 2;
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "vo_run: bad configuration: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "vo_run: failed: %s\n", e.what());
    return 1;
  }
}
