// Corners followed from frame to frame with pyramidal Lucas-Kanade (OpenCV), checked
// forward and backward. Internal.
#pragma once

#include <opencv2/core.hpp>
#include <vector>

#include "ssma_vo/visual_odometry.h"
#include "vo_types.h"

namespace ssma_vo::detail {

class FeatureTracker {
 public:
  FeatureTracker(const PinholeCamera& camera, const VoConfig& config);

  /// Makes `grey` the current frame (builds its pyramid) and moves every track into it;
  /// tracks lost or failing the forward-backward check are removed. With no previous frame
  /// nothing is tracked. Returns the median displacement of the surviving tracks, px.
  double track(const cv::Mat& grey);

  /// Adds corners of the current frame away from the existing tracks, up to max_features;
  /// each new track is a candidate born at keyframe `birth_kf`. Returns how many were added.
  int detect(int birth_kf);

  /// Number of corners detectable in the current frame (for the textureless check).
  int cornersFound() const { return last_detected_; }

  /// Undistorted pixel of a raw pixel.
  Eigen::Vector2d undistort(const cv::Point2f& px) const;

  std::vector<Track>& tracks() { return tracks_; }
  const std::vector<Track>& tracks() const { return tracks_; }
  void clear() { tracks_.clear(); }
  /// Forgets the previous frame too (after a reset).
  void reset();

 private:
  const PinholeCamera& camera_;
  const VoConfig& config_;
  double px_scale_;  //!< image width / 320
  std::vector<cv::Mat> prev_pyr_, cur_pyr_;
  cv::Mat cur_;
  std::vector<Track> tracks_;
  long next_id_ = 0;
  int last_detected_ = 0;
  cv::Mat K_, D_;
};

}  // namespace ssma_vo::detail
