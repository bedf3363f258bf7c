// Whether a camera frame can be tracked at all: black, saturated, blurred or textureless
// frames, and gaps in the stamps. Internal.
#pragma once

#include <deque>
#include <opencv2/core.hpp>
#include <string>

#include "ssma_vo/visual_odometry.h"

namespace ssma_vo::detail {

class FrameChecker {
 public:
  explicit FrameChecker(const VoConfig& config) : config_(config) {}

  /// Empty when `grey` is usable, else what is wrong ("black frame", "saturated frame",
  /// "textureless frame" (one grey all over), "blurred frame"). A blurred frame is one whose Laplacian variance fell below
  /// blur_ratio of the median of the recent usable frames (absolute sharpness depends on
  /// the scene, so only a drop says blur).
  std::string check(const cv::Mat& grey);

  /// "frames dropped" when the gap since the last stamp exceeds dropped_gap times the
  /// typical frame period (median of the recent gaps), else empty. Call with each accepted
  /// frame's stamp.
  std::string checkGap(double stamp);

 private:
  const VoConfig& config_;
  std::deque<double> sharpness_;
  std::deque<double> gaps_;
  double last_stamp_ = -1;
};

/// Median of `v` (copied; 0 when empty).
double median(std::deque<double> v);

}  // namespace ssma_vo::detail
