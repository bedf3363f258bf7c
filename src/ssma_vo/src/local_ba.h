// Sliding-window bundle adjustment of keyframes and their points (Ceres, Huber loss), with
// the ground-height and wheel-distance residuals that hold the metric scale. Internal.
#pragma once

#include <deque>
#include <unordered_map>

#include "ssma_vo/visual_odometry.h"
#include "vo_types.h"

namespace ssma_vo::detail {

struct BaSummary {
  int residuals = 0;
  int ground_residuals = 0;
  int wheel_residuals = 0;
  int outliers_removed = 0;  //!< observations dropped after the solve (error > 3 huber_px)
  double scale_before = 0;   //!< mean keyframe step before / after (1: no scale change)
  double scale_after = 0;
};

/// Adjusts the poses of `window` (the oldest one, or two when no residual holds the scale,
/// stay fixed) and the points they observe; drops observations whose reprojection error
/// stays large afterwards.
BaSummary adjustWindow(std::deque<Keyframe>& window, std::unordered_map<int, MapPoint>& points,
                       const PinholeCamera& camera, const VoConfig& config);

}  // namespace ssma_vo::detail
