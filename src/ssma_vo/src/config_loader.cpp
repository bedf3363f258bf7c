#include "ssma_vo/config_loader.h"

#include <stdexcept>

namespace ssma_vo {

namespace {

std::string fmt(double v) { return YamlReader::format(v); }

/// ConfigError unless `key`'s value is below (or, `equal_ok`, at most) `other`'s.
void below(const std::string& key, double value, const std::string& other, double limit, bool equal_ok) {
  if (value < limit || (equal_ok && value == limit)) return;
  throw ConfigError(key + ": " + fmt(value) + " must be " + (equal_ok ? "at most" : "below") + " " + other + " (" +
                    fmt(limit) + ")");
}

/// VoConfig::validate()'s "VoConfig.<field> must be ..." as "<field>: must be ...", the form
/// of every other parameter error.
std::string keyFirst(std::string what) {
  const std::string prefix = "VoConfig.";
  if (what.compare(0, prefix.size(), prefix) != 0) return what;
  what = what.substr(prefix.size());
  const size_t space = what.find(' ');
  return space == std::string::npos ? what : what.substr(0, space) + ":" + what.substr(space);
}

}  // namespace

VoConfig loadVoConfig(const YAML::Node& root, const std::set<std::string>& other_keys,
                      std::vector<ConfigOverride>* overrides) {
  VoConfig c;
  YamlReader r(root, "", overrides);
  for (const auto& k : other_keys) r.allow(k);

  r.number("camera_height", &c.camera_height, 0.1, 50.0);
  std::string scale = toString(c.scale_source);
  r.string("scale_source", &scale, {"ground", "wheel", "both", "none"});
  c.scale_source = scaleSourceFromString(scale);

  // Tracking. Pixel sizes are for a 320 px wide image (the core scales them with the width).
  r.boolean("equalize", &c.equalize);
  r.integer("max_features", &c.max_features, 20, 5000);
  r.number("min_feature_distance", &c.min_feature_distance, 1.0, 100.0);
  r.number("corner_quality", &c.corner_quality, 1e-4, 0.99);
  r.integer("klt_window", &c.klt_window, 5, 61);
  if (c.klt_window % 2 == 0) throw ConfigError(r.name("klt_window") + ": " + fmt(c.klt_window) + " is not odd");
  r.integer("klt_levels", &c.klt_levels, 0, 6);
  r.positive("klt_max_fb_error", &c.klt_max_fb_error, 10.0);
  r.positive("ransac_px", &c.ransac_px, 20.0);
  r.integer("min_inliers", &c.min_inliers, 6, 5000);
  below("min_inliers", c.min_inliers, "max_features", c.max_features, false);

  // Initialisation.
  r.positive("init_parallax_px", &c.init_parallax_px, 200.0);
  r.integer("init_min_points", &c.init_min_points, 8, 5000);
  below("init_min_points", c.init_min_points, "max_features", c.max_features, true);
  r.number("min_triangulation_deg", &c.min_triangulation_deg, 0.01, 44.0);
  r.number("still_px", &c.still_px, 0.0, 20.0);
  below("still_px", c.still_px, "init_parallax_px", c.init_parallax_px, false);
  r.number("init_wheel_ratio", &c.init_wheel_ratio, 0.0, 100.0);
  r.number("wheel_max_speed", &c.wheel_max_speed, 0.0, 100.0);

  // Keyframes and the bundle adjustment.
  r.positive("keyframe_parallax_px", &c.keyframe_parallax_px, 200.0);
  r.number("keyframe_tracked_ratio", &c.keyframe_tracked_ratio, 0.01, 0.99);
  r.positive("keyframe_max_interval", &c.keyframe_max_interval, 60.0);
  r.integer("window", &c.window, 2, 50);
  r.integer("ba_iterations", &c.ba_iterations, 0, 100);  // 0: no bundle adjustment
  r.positive("huber_px", &c.huber_px, 50.0);

  // Metric scale.
  r.positive("ground_max_depth", &c.ground_max_depth, 1000.0);
  r.number("ground_max_tilt_deg", &c.ground_max_tilt_deg, 0.1, 89.0);
  r.positive("ground_inlier", &c.ground_inlier, 10.0);
  r.integer("ground_min_points", &c.ground_min_points, 3, 1000);
  r.number("ground_min_parallax_deg", &c.ground_min_parallax_deg, 0.0, 44.9);
  r.integer("ground_filter_frames", &c.ground_filter_frames, 1, 100);
  r.positive("ground_max_step", &c.ground_max_step, 1.0);
  r.boolean("ground_residuals", &c.ground_residuals);
  r.positive("ground_sigma", &c.ground_sigma, 10.0);
  r.positive("wheel_sigma", &c.wheel_sigma, 10.0);

  // Frame checks.
  r.number("min_frame_mean", &c.min_frame_mean, 0.0, 255.0);
  r.number("max_frame_mean", &c.max_frame_mean, 0.0, 255.0);
  if (c.min_frame_mean >= c.max_frame_mean)
    throw ConfigError(r.name("max_frame_mean") + ": " + fmt(c.max_frame_mean) + " is not above min_frame_mean " +
                      fmt(c.min_frame_mean));
  r.number("min_corners", &c.min_corners, 0.0, 5000.0);
  below("min_corners", c.min_corners, "max_features", c.max_features, true);
  r.number("blur_ratio", &c.blur_ratio, 0.0, 0.99);
  r.number("dropped_gap", &c.dropped_gap, 1.01, 100.0);

  r.rejectUnknown();
  // The core's own check, for any rule the ranges above do not repeat.
  try {
    c.validate();
  } catch (const std::invalid_argument& e) {
    throw ConfigError(keyFirst(e.what()));
  }
  return c;
}

VoConfig loadVoConfigFile(const std::string& path, const std::set<std::string>& other_keys,
                          std::vector<ConfigOverride>* overrides) {
  return loadVoConfig(ssma_config::loadYamlFile(path), other_keys, overrides);
}

}  // namespace ssma_vo
