// The map side of the visual odometry: initialisation, keyframes, triangulation, the
// ground plane and the window's upkeep.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <unordered_set>

#include "ground_plane.h"
#include "two_view.h"
#include "vo_impl.h"

namespace ssma_vo {

namespace {
const bool kDebug = std::getenv("SSMA_VO_DEBUG") != nullptr;
}  // namespace

using detail::Keyframe;
using detail::MapPoint;
using detail::Track;

double VisualOdometry::Impl::medianFlowSince(bool since_reference) const {
  std::vector<double> flow;
  for (const Track& t : tracker.tracks()) {
    if (since_reference && t.birth_kf != -1) continue;
    const Eigen::Vector2d uv = tracker.undistort(t.px);
    flow.push_back((uv - (since_reference ? t.birth_uv : t.kf_uv)).norm());
  }
  if (flow.empty()) return 0;
  std::nth_element(flow.begin(), flow.begin() + flow.size() / 2, flow.end());
  return flow[flow.size() / 2];
}

void VisualOdometry::Impl::resetMap(const Eigen::Isometry3d& reference) {
  has_map = false;
  window.clear();
  points.clear();
  heights.clear();
  tracker.clear();
  tracker.detect(-1);
  reference_pose = reference;
  reference_odometer = odometer;
  reference_tracks = static_cast<int>(tracker.tracks().size());
  last_kf_points = 0;
  initialiseOnGround(last_stamp);
}

double VisualOdometry::Impl::initialScale(const std::vector<Eigen::Vector3d>& pts, double wheel_distance) {
  const bool ground = config.scale_source == ScaleSource::kGround || config.scale_source == ScaleSource::kBoth;
  const bool wheel = config.scale_source == ScaleSource::kWheel || config.scale_source == ScaleSource::kBoth;
  if (config.scale_source == ScaleSource::kNone) return 1.0;
  if (ground) {
    // A coarse scale from the median height of the points below the camera, so that the
    // plane fit can use metric thresholds; then the fitted plane's height sets it.
    std::vector<double> heights;
    for (const Eigen::Vector3d& p : pts)
      if (p.z() > 0 && nominal_down.dot(p.normalized()) > 0.05) heights.push_back(nominal_down.dot(p));
    if (static_cast<int>(heights.size()) >= config.ground_min_points) {
      std::nth_element(heights.begin(), heights.begin() + heights.size() / 2, heights.end());
      const double coarse = config.camera_height / heights[heights.size() / 2];
      std::vector<Eigen::Vector3d> metric;
      for (const Eigen::Vector3d& p : pts) metric.push_back(coarse * p);
      const detail::GroundPlane plane = detail::fitGroundPlane(metric, nominal_down, config.ground_max_depth,
                                                               config.ground_max_tilt_deg, config.ground_inlier,
                                                               config.ground_min_points);
      if (plane.ok) return coarse * config.camera_height / plane.height;
    }
  }
  if (wheel && wheel_seen && wheel_distance > 0.1) return wheel_distance;
  return std::numeric_limits<double>::quiet_NaN();
}

bool VisualOdometry::Impl::initialiseOnGround(double stamp) {
  if (config.scale_source != ScaleSource::kGround && config.scale_source != ScaleSource::kBoth) return false;
  // Each corner below the horizon is where its ray meets the ground plane at the camera's
  // height: a metric map from one frame. Corners that are not on the ground (a rock, a
  // trunk) are PnP outliers on the next frames, and the adjustment moves the rest.
  Keyframe k0;
  k0.id = next_kf;
  k0.stamp = stamp;
  k0.odom_to_camera = reference_pose;
  k0.odometer = wheel_seen ? odometer : std::numeric_limits<double>::quiet_NaN();
  std::vector<std::pair<int, Eigen::Vector3d>> ground;
  auto& tracks = tracker.tracks();
  for (int i = 0; i < static_cast<int>(tracks.size()); ++i) {
    const Eigen::Vector3d r = detail::ray(camera, tracks[i].birth_uv);
    const double c = nominal_down.dot(r);
    if (c <= 0) continue;
    const Eigen::Vector3d p = r * (config.camera_height / c);
    if (p.z() > 0.5 * config.ground_max_depth) continue;
    ground.emplace_back(i, p);
  }
  if (kDebug) std::fprintf(stderr, "ground init: %zu candidates\n", ground.size());
  if (static_cast<int>(ground.size()) < config.init_min_points / 2) return false;
  ++next_kf;
  for (const auto& [i, p] : ground) {
    MapPoint mp;
    mp.X = reference_pose * p;
    const int id = next_point++;
    points.emplace(id, mp);
    tracks[i].point = id;
    k0.observations.push_back({id, tracks[i].birth_uv});
  }
  for (Track& t : tracks)
    if (t.birth_kf == -1) t.birth_kf = k0.id;
  window.push_back(k0);
  fitGround(window.back());
  finishKeyframe();
  has_map = true;
  ++stats.initialisations;
  if (kDebug) std::fprintf(stderr, "init on the ground: %zu points\n", ground.size());
  return true;
}

bool VisualOdometry::Impl::tryInitialise(double stamp, Eigen::Isometry3d* now) {
  auto& tracks = tracker.tracks();
  std::vector<Eigen::Vector2d> uv_ref, uv_cur;
  std::vector<int> which;
  for (int i = 0; i < static_cast<int>(tracks.size()); ++i) {
    if (tracks[i].birth_kf != -1) continue;
    uv_ref.push_back(tracks[i].birth_uv);
    uv_cur.push_back(tracker.undistort(tracks[i].px));
    which.push_back(i);
  }
  // Too few of the reference's corners left: start again from this frame.
  if (kDebug) std::fprintf(stderr, "init: %zu ref tracks of %d, flow %.1f\n", which.size(), reference_tracks, medianFlowSince(true));
  if (static_cast<int>(which.size()) < config.init_min_points || which.size() < 0.4 * reference_tracks) {
    resetMap(pose);
    return false;
  }
  const double flow = medianFlowSince(true);
  if (flow < config.init_parallax_px * px_scale) return false;
  const detail::TwoViewResult tv =
      detail::initialise(uv_ref, uv_cur, camera, config.ransac_px * px_scale, config.min_triangulation_deg);
  if (kDebug) std::fprintf(stderr, "init: two-view ok %d inliers %d points %zu parallax %.2f\n", tv.ok, tv.inliers, tv.points.size(), tv.median_parallax_deg);
  if (!tv.ok || static_cast<int>(tv.points.size()) < config.init_min_points) {
    // Much motion and still no geometry (a turn on the spot, a flat view): a fresh reference.
    if (flow > 4 * config.init_parallax_px * px_scale) resetMap(pose);
    return false;
  }
  const double wheels = odometer - reference_odometer;
  const double scale = initialScale(tv.points, wheels);
  if (kDebug) std::fprintf(stderr, "init: two-view ok %d points %zu parallax %.2f scale %.3f\n", tv.ok, tv.points.size(), tv.median_parallax_deg, scale);
  // The wheels slip, so they may say more than the ground moved, never much less: a start
  // whose scaled motion is far beyond the wheels' distance has a wrong scale (eval-32 of
  // run 22: a two-view start at 0.9 deg of parallax, 20 times the ground's motion after it).
  const double moved = scale * tv.first_to_second.translation().norm();
  const bool beyond_wheels = config.init_wheel_ratio > 0 && wheel_seen && moved > config.init_wheel_ratio * wheels + 0.2;
  if (kDebug && beyond_wheels) std::fprintf(stderr, "init: scaled motion %.2f m beyond the wheels' %.2f m\n", moved, wheels);
  if (!std::isfinite(scale) || scale <= 0 || beyond_wheels) {
    if (beyond_wheels) ++stats.starts_beyond_wheels;
    if (flow > 4 * config.init_parallax_px * px_scale) resetMap(pose);
    return false;
  }
  Keyframe k0, k1;
  k0.id = next_kf++;
  k0.stamp = stamp;
  k0.odom_to_camera = reference_pose;
  k0.odometer = wheel_seen ? reference_odometer : std::numeric_limits<double>::quiet_NaN();
  k1.id = next_kf++;
  k1.stamp = stamp;
  Eigen::Isometry3d rel = tv.first_to_second;
  rel.translation() *= scale;
  k1.odom_to_camera = reference_pose * rel;
  k1.odometer = wheel_seen ? odometer : std::numeric_limits<double>::quiet_NaN();
  for (size_t j = 0; j < tv.points.size(); ++j) {
    Track& t = tracks[which[tv.index[j]]];
    MapPoint mp;
    mp.X = reference_pose * (scale * tv.points[j]);
    const int id = next_point++;
    points.emplace(id, mp);
    t.point = id;
    k0.observations.push_back({id, uv_ref[tv.index[j]]});
    k1.observations.push_back({id, uv_cur[tv.index[j]]});
  }
  window.push_back(k0);
  window.push_back(k1);
  fitGround(window[0]);
  fitGround(window[1]);
  const detail::BaSummary ba = detail::adjustWindow(window, points, camera, config);
  last_scale_correction = ba.scale_before > 0 ? ba.scale_after / ba.scale_before : 1;
  // The reference's corners that did not make points are candidates of keyframe 0.
  for (Track& t : tracks)
    if (t.birth_kf == -1) t.birth_kf = k0.id;
  *now = window.back().odom_to_camera;
  finishKeyframe();
  has_map = true;
  ++stats.initialisations;
  return true;
}

bool VisualOdometry::Impl::needKeyframe(double stamp, double flow_since_kf, int tracked_points) const {
  if (window.empty()) return true;
  if (flow_since_kf >= config.keyframe_parallax_px * px_scale) return true;
  if (tracked_points < config.keyframe_tracked_ratio * last_kf_points) return true;
  return stamp - window.back().stamp > config.keyframe_max_interval && flow_since_kf > 4 * config.still_px * px_scale;
}

void VisualOdometry::Impl::rescaleWindow(double s) {
  // About the newest keyframe's centre: the current pose stays, the map and the older
  // keyframes move, and the motion from here on has the corrected scale.
  const Eigen::Vector3d c = window.back().odom_to_camera.translation();
  for (Keyframe& k : window) k.odom_to_camera.translation() = c + s * (k.odom_to_camera.translation() - c);
  for (auto& [id, p] : points) p.X = c + s * (p.X - c);
}

double VisualOdometry::Impl::fitGround(Keyframe& kf) {
  std::vector<Eigen::Vector3d> cam;
  std::vector<int> ids;
  const Eigen::Isometry3d c2w = kf.odom_to_camera.inverse();
  for (const auto& o : kf.observations) {
    auto it = points.find(o.point);
    // Points from narrow ray angles have depths too uncertain for the plane (they bias it).
    if (it == points.end() || it->second.parallax_deg < config.ground_min_parallax_deg) continue;
    cam.push_back(c2w * it->second.X);
    ids.push_back(o.point);
  }
  const detail::GroundPlane plane = detail::fitGroundPlane(cam, nominal_down, config.ground_max_depth,
                                                           config.ground_max_tilt_deg, config.ground_inlier,
                                                           config.ground_min_points);
  kf.has_ground = plane.ok;
  last_ground_points = plane.ok ? static_cast<int>(plane.inliers.size()) : 0;
  if (!plane.ok) return std::numeric_limits<double>::quiet_NaN();
  kf.ground_down = plane.down;
  for (int i : plane.inliers) {
    MapPoint& mp = points[ids[i]];
    mp.ground = true;
    mp.ground_kf = kf.id;
  }
  return plane.height;
}

void VisualOdometry::Impl::addKeyframe(double stamp, Eigen::Isometry3d* now) {
  Keyframe kf;
  kf.id = next_kf++;
  kf.stamp = stamp;
  kf.odom_to_camera = *now;
  kf.odometer = wheel_seen ? odometer : std::numeric_limits<double>::quiet_NaN();
  auto& tracks = tracker.tracks();
  const double max_px = 2.0 * config.ransac_px * px_scale;
  for (Track& t : tracks) {
    const Eigen::Vector2d uv = tracker.undistort(t.px);
    if (t.point >= 0) {
      kf.observations.push_back({t.point, uv});
      continue;
    }
    auto birth = std::find_if(window.begin(), window.end(), [&](const Keyframe& k) { return k.id == t.birth_kf; });
    if (birth == window.end()) continue;
    Eigen::Vector3d X;
    double parallax = 0;
    if (!detail::triangulate(birth->odom_to_camera, *now, t.birth_uv, uv, camera, config.min_triangulation_deg, max_px, &X,
                             &parallax))
      continue;
    const int id = next_point++;
    MapPoint mp;
    mp.X = X;
    mp.parallax_deg = parallax;
    points.emplace(id, mp);
    t.point = id;
    birth->observations.push_back({id, t.birth_uv});
    kf.observations.push_back({id, uv});
  }
  window.push_back(kf);
  const bool ground = config.scale_source == ScaleSource::kGround || config.scale_source == ScaleSource::kBoth;
  fitGround(window.back());
  VoConfig ba_config = config;
  ba_config.ground_residuals = ground && config.ground_residuals;
  const detail::BaSummary ba = detail::adjustWindow(window, points, camera, ba_config);
  last_scale_correction = ba.scale_before > 0 ? ba.scale_after / ba.scale_before : 1;
  if (ground) {
    // The ground plane through the adjusted points: a robust, rate-limited scale correction.
    const double height = fitGround(window.back());
    if (std::isfinite(height)) {
      heights.push_back(config.camera_height / height);
      while (static_cast<int>(heights.size()) > config.ground_filter_frames) heights.pop_front();
      std::deque<double> h = heights;
      std::nth_element(h.begin(), h.begin() + h.size() / 2, h.end());
      const double s = std::clamp(h[h.size() / 2], 1.0 - config.ground_max_step, 1.0 + config.ground_max_step);
      rescaleWindow(s);
      for (double& x : heights) x /= s;
      last_scale_correction *= s;
    }
  }
  *now = window.back().odom_to_camera;
  if (kDebug)
    std::fprintf(stderr, "kf %d: obs %zu ground %d (res %d) scale x%.3f outliers %d points %zu\n", kf.id,
                 window.back().observations.size(), last_ground_points, ba.ground_residuals, last_scale_correction,
                 ba.outliers_removed, points.size());
  // Tracks whose observation the adjustment found an outlier leave.
  std::unordered_set<int> seen;
  for (const auto& o : window.back().observations) seen.insert(o.point);
  tracks.erase(std::remove_if(tracks.begin(), tracks.end(), [&](const Track& t) { return t.point >= 0 && !seen.count(t.point); }),
               tracks.end());
  while (static_cast<int>(window.size()) > config.window) window.pop_front();
  finishKeyframe();
}

void VisualOdometry::Impl::finishKeyframe() {
  pruneMap();
  const int kf_id = window.back().id;
  for (Track& t : tracker.tracks()) {
    const Eigen::Vector2d uv = tracker.undistort(t.px);
    t.kf_uv = uv;
    // Candidates whose keyframe left the window are reborn here.
    if (t.point < 0 && std::none_of(window.begin(), window.end(), [&](const Keyframe& k) { return k.id == t.birth_kf; })) {
      t.birth_kf = kf_id;
      t.birth_uv = uv;
    }
  }
  tracker.detect(kf_id);
  last_kf_points = 0;
  for (const Track& t : tracker.tracks()) last_kf_points += t.point >= 0;
  ++stats.keyframes;
}

void VisualOdometry::Impl::pruneMap() {
  std::unordered_set<int> used;
  for (const Keyframe& k : window) {
    // Observations of points that no longer exist leave with them.
    for (const auto& o : k.observations) used.insert(o.point);
  }
  for (const Track& t : tracker.tracks())
    if (t.point >= 0) used.insert(t.point);
  for (auto it = points.begin(); it != points.end();) it = used.count(it->first) ? std::next(it) : points.erase(it);
  for (Track& t : tracker.tracks())
    if (t.point >= 0 && !points.count(t.point)) t.point = -1;
}

}  // namespace ssma_vo
