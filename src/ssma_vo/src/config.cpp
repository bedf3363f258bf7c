#include <cmath>
#include <stdexcept>

#include "ssma_vo/visual_odometry.h"

namespace ssma_vo {

ScaleSource scaleSourceFromString(const std::string& name) {
  if (name == "ground") return ScaleSource::kGround;
  if (name == "wheel") return ScaleSource::kWheel;
  if (name == "both") return ScaleSource::kBoth;
  if (name == "none") return ScaleSource::kNone;
  throw std::invalid_argument("scale source '" + name + "' is not one of ground, wheel, both, none");
}

std::string toString(ScaleSource source) {
  switch (source) {
    case ScaleSource::kGround: return "ground";
    case ScaleSource::kWheel: return "wheel";
    case ScaleSource::kBoth: return "both";
    case ScaleSource::kNone: return "none";
  }
  return "?";
}

std::string toString(TrackStatus status) {
  switch (status) {
    case TrackStatus::kTracking: return "tracking";
    case TrackStatus::kStill: return "still";
    case TrackStatus::kInitializing: return "initializing";
    case TrackStatus::kLost: return "lost";
    case TrackStatus::kRejected: return "rejected";
  }
  return "?";
}

namespace {
void check(bool ok, const char* field, const std::string& want) {
  if (!ok) throw std::invalid_argument(std::string("VoConfig.") + field + " must be " + want);
}
}  // namespace

void VoConfig::validate() const {
  check(std::isfinite(camera_height) && camera_height > 0.05 && camera_height < 100, "camera_height", "in (0.05, 100) m");
  check(base_to_camera.matrix().allFinite(), "base_to_camera", "finite");
  check(max_features >= 20 && max_features <= 5000, "max_features", "in [20, 5000]");
  check(min_feature_distance >= 1 && min_feature_distance <= 100, "min_feature_distance", "in [1, 100] px");
  check(corner_quality > 0 && corner_quality < 1, "corner_quality", "in (0, 1)");
  check(klt_window >= 5 && klt_window <= 61 && klt_window % 2 == 1, "klt_window", "odd, in [5, 61] px");
  check(klt_levels >= 0 && klt_levels <= 6, "klt_levels", "in [0, 6]");
  check(klt_max_fb_error > 0 && klt_max_fb_error <= 10, "klt_max_fb_error", "in (0, 10] px");
  check(ransac_px > 0 && ransac_px <= 20, "ransac_px", "in (0, 20] px");
  check(min_inliers >= 6 && min_inliers < max_features, "min_inliers", "in [6, max_features)");
  check(init_parallax_px > 0 && init_parallax_px <= 200, "init_parallax_px", "in (0, 200] px");
  check(init_min_points >= 8 && init_min_points <= max_features, "init_min_points", "in [8, max_features]");
  check(min_triangulation_deg > 0 && min_triangulation_deg < 45, "min_triangulation_deg", "in (0, 45) deg");
  check(still_px >= 0 && still_px < init_parallax_px, "still_px", "in [0, init_parallax_px)");
  check(init_wheel_ratio >= 0 && init_wheel_ratio <= 100, "init_wheel_ratio", "in [0, 100]");
  check(wheel_max_speed >= 0 && wheel_max_speed <= 100, "wheel_max_speed", "in [0, 100]");
  check(keyframe_parallax_px > 0 && keyframe_parallax_px <= 200, "keyframe_parallax_px", "in (0, 200] px");
  check(keyframe_tracked_ratio > 0 && keyframe_tracked_ratio < 1, "keyframe_tracked_ratio", "in (0, 1)");
  check(keyframe_max_interval > 0 && keyframe_max_interval <= 60, "keyframe_max_interval", "in (0, 60] s");
  check(window >= 2 && window <= 50, "window", "in [2, 50] keyframes");
  check(ba_iterations >= 0 && ba_iterations <= 100, "ba_iterations", "in [0, 100]");
  check(huber_px > 0 && huber_px <= 50, "huber_px", "in (0, 50] px");
  check(ground_max_depth > 0 && ground_max_depth <= 1000, "ground_max_depth", "in (0, 1000] m");
  check(ground_max_tilt_deg > 0 && ground_max_tilt_deg < 90, "ground_max_tilt_deg", "in (0, 90) deg");
  check(ground_inlier > 0 && ground_inlier <= 10, "ground_inlier", "in (0, 10] m");
  check(ground_min_points >= 3 && ground_min_points <= 1000, "ground_min_points", "in [3, 1000]");
  check(ground_min_parallax_deg >= 0 && ground_min_parallax_deg < 45, "ground_min_parallax_deg", "in [0, 45) deg");
  check(ground_filter_frames >= 1 && ground_filter_frames <= 100, "ground_filter_frames", "in [1, 100] keyframes");
  check(ground_max_step > 0 && ground_max_step <= 1, "ground_max_step", "in (0, 1]");
  check(ground_sigma > 0 && ground_sigma <= 10, "ground_sigma", "in (0, 10] m");
  check(wheel_sigma > 0 && wheel_sigma <= 10, "wheel_sigma", "in (0, 10]");
  check(min_frame_mean >= 0 && min_frame_mean < max_frame_mean && max_frame_mean <= 255, "min_frame_mean/max_frame_mean",
        "0 <= min < max <= 255");
  check(min_corners >= 0 && min_corners <= max_features, "min_corners", "in [0, max_features]");
  check(blur_ratio >= 0 && blur_ratio < 1, "blur_ratio", "in [0, 1)");
  check(dropped_gap > 1 && dropped_gap <= 100, "dropped_gap", "in (1, 100] frame periods");
}

}  // namespace ssma_vo
