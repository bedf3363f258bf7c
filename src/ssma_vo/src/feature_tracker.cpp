#include "feature_tracker.h"

#include <algorithm>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

namespace ssma_vo::detail {

FeatureTracker::FeatureTracker(const PinholeCamera& camera, const VoConfig& config)
    : camera_(camera), config_(config), px_scale_(camera.width > 0 ? camera.width / 320.0 : 1.0) {
  K_ = (cv::Mat_<double>(3, 3) << camera.fx, 0, camera.cx, 0, camera.fy, camera.cy, 0, 0, 1);
  D_ = cv::Mat(1, 5, CV_64F);
  for (int i = 0; i < 5; ++i) D_.at<double>(i) = camera.dist[i];
}

void FeatureTracker::reset() {
  tracks_.clear();
  prev_pyr_.clear();
  cur_pyr_.clear();
  cur_.release();
}

Eigen::Vector2d FeatureTracker::undistort(const cv::Point2f& px) const {
  if (!camera_.distorted()) return {px.x, px.y};
  std::vector<cv::Point2f> in{px}, out;
  cv::undistortPoints(in, out, K_, D_, cv::noArray(), K_);
  return {out[0].x, out[0].y};
}

double FeatureTracker::track(const cv::Mat& grey) {
  const cv::Size win(config_.klt_window, config_.klt_window);
  std::swap(prev_pyr_, cur_pyr_);
  cur_ = grey;
  cv::buildOpticalFlowPyramid(grey, cur_pyr_, win, config_.klt_levels);
  if (prev_pyr_.empty() || tracks_.empty()) {
    if (prev_pyr_.empty()) tracks_.clear();
    return 0;
  }
  std::vector<cv::Point2f> p0, p1, back;
  p0.reserve(tracks_.size());
  for (const Track& t : tracks_) p0.push_back(t.px);
  p1 = p0;
  std::vector<uchar> ok, ok_back;
  std::vector<float> err;
  const cv::TermCriteria stop(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 20, 0.03);
  cv::calcOpticalFlowPyrLK(prev_pyr_, cur_pyr_, p0, p1, ok, err, win, config_.klt_levels, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  back = p0;
  cv::calcOpticalFlowPyrLK(cur_pyr_, prev_pyr_, p1, back, ok_back, err, win, config_.klt_levels, stop,
                           cv::OPTFLOW_USE_INITIAL_FLOW);
  const double max_fb = config_.klt_max_fb_error * px_scale_;
  const float border = 2.0f;
  std::vector<Track> kept;
  std::vector<double> flow;
  kept.reserve(tracks_.size());
  for (size_t i = 0; i < tracks_.size(); ++i) {
    if (!ok[i] || !ok_back[i]) continue;
    const cv::Point2f& q = p1[i];
    if (q.x < border || q.y < border || q.x > grey.cols - 1 - border || q.y > grey.rows - 1 - border) continue;
    if (cv::norm(back[i] - p0[i]) > max_fb) continue;
    flow.push_back(cv::norm(q - p0[i]));
    Track t = tracks_[i];
    t.px = q;
    kept.push_back(t);
  }
  tracks_.swap(kept);
  if (flow.empty()) return 0;
  std::nth_element(flow.begin(), flow.begin() + flow.size() / 2, flow.end());
  return flow[flow.size() / 2];
}

int FeatureTracker::detect(int birth_kf) {
  if (cur_.empty()) return 0;
  const int min_dist = std::max(1, static_cast<int>(std::lround(config_.min_feature_distance * px_scale_)));
  // A grid of cells, each with its share of the corners: the strongest corners of a frame
  // crowd on the trees and rocks, while the ground below, whose points give the scale, has
  // weaker ones.
  const int cols = 4, rows = 4;
  const int quota = (3 * config_.max_features) / (2 * cols * rows);
  std::vector<int> in_cell(cols * rows, 0);
  cv::Mat mask(cur_.size(), CV_8U, cv::Scalar(255));
  auto cellOf = [&](const cv::Point2f& p) {
    const int cx = std::clamp(static_cast<int>(p.x * cols / cur_.cols), 0, cols - 1);
    const int cy = std::clamp(static_cast<int>(p.y * rows / cur_.rows), 0, rows - 1);
    return cy * cols + cx;
  };
  for (const Track& t : tracks_) {
    cv::circle(mask, t.px, min_dist, cv::Scalar(0), -1);
    ++in_cell[cellOf(t.px)];
  }
  // Corner strength relative to the whole frame's strongest, so that a cell of sky or of
  // smooth ground does not offer its noise as corners.
  cv::Mat eig;
  cv::cornerMinEigenVal(cur_, eig, 3);
  double frame_max = 0;
  cv::minMaxLoc(eig, nullptr, &frame_max);
  int found = static_cast<int>(tracks_.size()), added = 0;
  // Bottom rows first: the cells of sky leave their share to the ground.
  for (int cy = rows - 1; cy >= 0; --cy) {
    for (int cx = 0; cx < cols; ++cx) {
      const cv::Rect cell(cx * cur_.cols / cols, cy * cur_.rows / rows, (cx + 1) * cur_.cols / cols - cx * cur_.cols / cols,
                          (cy + 1) * cur_.rows / rows - cy * cur_.rows / rows);
      const int room = config_.max_features - static_cast<int>(tracks_.size());
      const int want = std::min(room, quota - in_cell[cy * cols + cx]);
      double cell_max = 0;
      cv::minMaxLoc(eig(cell), nullptr, &cell_max);
      if (frame_max <= 0 || cell_max < config_.corner_quality * frame_max) continue;
      const double quality = std::min(0.99, config_.corner_quality * frame_max / cell_max);
      std::vector<cv::Point2f> corners;
      // One more than wanted: the count also says whether the frame has texture at all.
      cv::goodFeaturesToTrack(cur_(cell), corners, std::max(want, 0) + 1, quality, min_dist, mask(cell), 3, false);
      found += static_cast<int>(corners.size());
      if (want <= 0 || corners.empty()) continue;
      if (static_cast<int>(corners.size()) > want) corners.resize(want);
      for (cv::Point2f& c : corners) c += cv::Point2f(static_cast<float>(cell.x), static_cast<float>(cell.y));
      cv::cornerSubPix(cur_, corners, cv::Size(3, 3), cv::Size(-1, -1),
                       cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 10, 0.03));
      for (const cv::Point2f& c : corners) {
        Track t;
        t.id = next_id_++;
        t.px = c;
        t.birth_kf = birth_kf;
        t.birth_uv = undistort(c);
        t.kf_uv = t.birth_uv;
        tracks_.push_back(t);
        ++added;
      }
    }
  }
  last_detected_ = found;
  return added;
}

}  // namespace ssma_vo::detail
