#include "frame_checks.h"

#include <algorithm>
#include <opencv2/imgproc.hpp>

namespace ssma_vo::detail {

double median(std::deque<double> v) {
  if (v.empty()) return 0;
  auto mid = v.begin() + v.size() / 2;
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

std::string FrameChecker::check(const cv::Mat& grey) {
  cv::Scalar grey_mean, grey_sd;
  cv::meanStdDev(grey, grey_mean, grey_sd);
  const double mean = grey_mean[0];
  if (mean < config_.min_frame_mean) return "black frame";
  if (mean > config_.max_frame_mean) return "saturated frame";
  // One grey all over (a lens cap, a wall in fog): nothing to follow.
  if (grey_sd[0] < 1.0) return "textureless frame";
  // Sharpness on a half-size copy: cheap, and the sensor noise of the full size does not mask blur.
  cv::Mat half, lap;
  cv::resize(grey, half, cv::Size(), 0.5, 0.5, cv::INTER_AREA);
  cv::Laplacian(half, lap, CV_32F);
  cv::Scalar m, sd;
  cv::meanStdDev(lap, m, sd);
  const double sharpness = sd[0] * sd[0];
  const double typical = median(sharpness_);
  if (sharpness_.size() >= 5 && sharpness < config_.blur_ratio * typical) return "blurred frame";
  sharpness_.push_back(sharpness);
  if (sharpness_.size() > 30) sharpness_.pop_front();
  return "";
}

std::string FrameChecker::checkGap(double stamp) {
  std::string issue;
  if (last_stamp_ >= 0) {
    const double gap = stamp - last_stamp_;
    const double typical = median(gaps_);
    if (gaps_.size() >= 3 && gap > config_.dropped_gap * typical) issue = "frames dropped";
    else {
      gaps_.push_back(gap);
      if (gaps_.size() > 30) gaps_.pop_front();
    }
  }
  last_stamp_ = stamp;
  return issue;
}

}  // namespace ssma_vo::detail
