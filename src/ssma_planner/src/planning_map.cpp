#include "ssma_planner/planning_map.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <string>

#include "ssma_planner/vehicle_model.h"

namespace ssma_planner {

const char* className(int c) {
  switch (c) {
    case kLow: return "low";
    case kMedium: return "medium";
    case kHigh: return "high";
    default: return "unknown";
  }
}

bool GridGeometry::cellOf(double x, double y, int* col, int* row) const {
  if (!std::isfinite(x) || !std::isfinite(y)) return false;
  const double c = std::floor((x - origin_x) / resolution), r = std::floor((y - origin_y) / resolution);
  if (c < 0 || r < 0 || c >= width || r >= height) return false;
  *col = static_cast<int>(c);
  *row = static_cast<int>(r);
  return true;
}

bool GridGeometry::contains(double x, double y) const {
  int c, r;
  return cellOf(x, y, &c, &r);
}

PlanningMap::PlanningMap(const GridGeometry& geometry, const CostParams& cost, const VehicleParams& vehicle,
                         const TiltConfig& tilt, bool slope_obstacles)
    : geo_(geometry), cost_params_(cost), vehicle_(vehicle), tilt_(tilt), slope_obstacles_(slope_obstacles) {
  if (!(geo_.resolution > 0) || geo_.width <= 0 || geo_.height <= 0)
    throw std::invalid_argument("PlanningMap: empty or zero-resolution grid");
  const size_t n = geo_.size();
  cost_.assign(n, -1);
  obstacle_.assign(n, 0);
  marks_.assign(n, 0);
  height_.assign(n, std::numeric_limits<float>::quiet_NaN());
  for (int c = 0; c < 3; ++c) steepest_[c] = steepestTilt(vehicle_, cost_params_.ground[c], tilt_.min_accel);
  // Ground that cannot hold the vehicle on the flat is its traction's problem, not its slope's:
  // such ground is steep only beyond what the motor climbs anywhere.
  const double torque_limit = *std::max_element(steepest_.begin(), steepest_.end());
  for (double& s : steepest_)
    if (s < 0) s = torque_limit;
  for (int cost = -1; cost <= 100; ++cost) {
    class_of_cost_[cost + 1] = static_cast<int8_t>(classOfCost(cost));
    penalty_of_cost_[cost + 1] = penaltyOfCost(cost);
  }
  rebuild();
}

template <typename T>
void PlanningMap::paste(const GridGeometry& w, const std::vector<T>& src, std::vector<T>* dst, const char* what) {
  if (src.size() != w.size())
    throw std::invalid_argument(std::string("PlanningMap: ") + what + ": " + std::to_string(src.size()) +
                                " values for " + std::to_string(w.width) + "x" + std::to_string(w.height) + " cells");
  if (std::abs(w.resolution - geo_.resolution) > 1e-6 * geo_.resolution)
    throw std::invalid_argument(std::string("PlanningMap: ") + what + ": resolution " + std::to_string(w.resolution) +
                                " m, the planner's lattice has " + std::to_string(geo_.resolution) + " m");
  const double fc = (w.origin_x - geo_.origin_x) / geo_.resolution, fr = (w.origin_y - geo_.origin_y) / geo_.resolution;
  const double rc = std::round(fc), rr = std::round(fr);
  if (std::abs(fc - rc) > 0.01 || std::abs(fr - rr) > 0.01)
    throw std::invalid_argument(std::string("PlanningMap: ") + what + ": origin off the planner's lattice");
  const int dc = static_cast<int>(rc), dr = static_cast<int>(rr);
  for (int r = 0; r < w.height; ++r) {
    const int gr = r + dr;
    if (gr < 0 || gr >= geo_.height) continue;
    for (int c = 0; c < w.width; ++c) {
      const int gc = c + dc;
      if (gc < 0 || gc >= geo_.width) continue;
      (*dst)[static_cast<size_t>(gr) * geo_.width + gc] = src[static_cast<size_t>(r) * w.width + c];
    }
  }
}

void PlanningMap::pasteCosts(const GridGeometry& w, const std::vector<int8_t>& cost) { paste(w, cost, &cost_, "costs"); }
void PlanningMap::clearCosts() { std::fill(cost_.begin(), cost_.end(), int8_t(-1)); }
void PlanningMap::replaceCosts(const GridGeometry& w, const std::vector<int8_t>& cost) {
  std::vector<int8_t> next(cost_.size(), int8_t(-1));
  if (w.size() > 0) paste(w, cost, &next, "costs");  // throws before anything changes
  cost_.swap(next);
}
void PlanningMap::pasteObstacles(const GridGeometry& w, const std::vector<uint8_t>& o) {
  paste(w, o, &obstacle_, "obstacles");
}
void PlanningMap::pasteHeights(const GridGeometry& w, const std::vector<float>& h) { paste(w, h, &height_, "heights"); }

void PlanningMap::markObstacle(double x, double y) {
  int c, r;
  if (geo_.cellOf(x, y, &c, &r)) obstacle_[static_cast<size_t>(r) * geo_.width + c] = 1;
}

void PlanningMap::markSteep(double x, double y) {
  int c, r;
  if (geo_.cellOf(x, y, &c, &r)) marks_[static_cast<size_t>(r) * geo_.width + c] = 1;
}

void PlanningMap::clearMarks() { std::fill(marks_.begin(), marks_.end(), uint8_t(0)); }

void PlanningMap::clearMarksNear(double x, double y, double radius) {
  int c0, r0;
  if (!geo_.cellOf(x, y, &c0, &r0)) return;
  const int k = static_cast<int>(std::ceil(radius / geo_.resolution));
  for (int r = std::max(0, r0 - k); r <= std::min(geo_.height - 1, r0 + k); ++r)
    for (int c = std::max(0, c0 - k); c <= std::min(geo_.width - 1, c0 + k); ++c)
      if (std::hypot(c - c0, r - r0) * geo_.resolution <= radius) marks_[static_cast<size_t>(r) * geo_.width + c] = 0;
}

int PlanningMap::classOfCost(int cost) const {
  if (cost < 0) return cost_params_.unknown_class;
  int best = 0;
  for (int c = 1; c < 3; ++c)
    if (std::abs(cost - cost_params_.class_cost[c]) < std::abs(cost - cost_params_.class_cost[best])) best = c;
  return best;
}

float PlanningMap::penaltyOfCost(int cost) const {
  if (!cost_params_.use_mobility) return 0.0f;
  const CostParams& p = cost_params_;
  const double c = cost < 0 ? p.unknown_cost : std::min(cost, 100);
  const auto power = [&p](double v) { return p.weight * std::pow(v / 100.0, p.exponent); };
  // Between two class costs the map's cost is the mean of theirs weighted by the classes'
  // probabilities: the penalty is the same mean of the classes' penalties (linear in the cost).
  for (int k = 0; k < 2; ++k) {
    const double hi = p.class_cost[k], lo = p.class_cost[k + 1];
    if (c <= hi && c >= lo) {
      const double f = (c - lo) / std::max(1e-9, hi - lo);
      return static_cast<float>(power(lo) + f * (power(hi) - power(lo)));
    }
  }
  return static_cast<float>(power(c));  // beyond the lowest or the highest class's cost
}

std::vector<int8_t> PlanningMap::filledCosts() const {
  const double reach = cost_params_.unknown_fill;
  if (!cost_params_.use_mobility || reach <= 0) return cost_;
  const size_t n = geo_.size();
  size_t known = 0;
  for (int8_t c : cost_) known += c >= 0;
  if (known == 0 || known == n) return cost_;
  // Distance of each unexplored cell to the nearest explored one, and which one it is.
  cv::Mat unexplored(geo_.height, geo_.width, CV_8U);
  for (size_t i = 0; i < n; ++i) unexplored.data[i] = cost_[i] >= 0 ? 0 : 255;
  cv::Mat dist, labels;
  cv::distanceTransform(unexplored, dist, labels, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
  std::vector<int8_t> of_label(known + 1, -1);
  const int* lab = labels.ptr<int>(0);
  for (size_t i = 0; i < n; ++i)
    if (cost_[i] >= 0 && lab[i] >= 0 && static_cast<size_t>(lab[i]) <= known) of_label[lab[i]] = cost_[i];
  std::vector<int8_t> out = cost_;
  const float* d = dist.ptr<float>(0);
  const float cells = static_cast<float>(reach / geo_.resolution);
  for (size_t i = 0; i < n; ++i)
    if (cost_[i] < 0 && d[i] <= cells && lab[i] >= 0 && static_cast<size_t>(lab[i]) <= known) out[i] = of_label[lab[i]];
  return out;
}

void PlanningMap::rebuild() {
  const size_t n = geo_.size();
  const int W = geo_.width, H = geo_.height;
  class_.resize(n);
  penalty_.resize(n);
  slope_.assign(n, std::numeric_limits<float>::quiet_NaN());
  lethal_.assign(n, 0);
  obstacle_cells_ = steep_cells_ = marked_cells_ = 0;
  filled_ = filledCosts();
  for (size_t i = 0; i < n; ++i) {
    const int at = filled_[i] < 0 ? 0 : 1 + std::min<int>(filled_[i], 100);  // class_of_cost_'s index
    class_[i] = cost_params_.use_mobility ? class_of_cost_[at] : static_cast<int8_t>(cost_params_.unaware_class);
    penalty_[i] = penalty_of_cost_[at];
    if (obstacle_[i]) {
      lethal_[i] = 1;
      ++obstacle_cells_;
    } else if (marks_[i]) {
      lethal_[i] = 1;
      ++marked_cells_;
    }
  }
  // The vehicle centred on a cell has its wheels up to hypot(wheelbase, track) / 2 away: a
  // path along a patch's edge puts them in it. Cost and class are the worst within that radius
  // (grey dilation of the cost, erosion of the class: low is 0).
  {
    const double reach = 0.5 * std::hypot(vehicle_.wheelbase, vehicle_.track);
    const int k = static_cast<int>(std::ceil(reach / geo_.resolution));
    if (k > 0) {
      cv::Mat disc = cv::Mat::zeros(2 * k + 1, 2 * k + 1, CV_8U);
      for (int dy = -k; dy <= k; ++dy)
        for (int dx = -k; dx <= k; ++dx)
          if (std::hypot(dx, dy) * geo_.resolution <= reach + 1e-9) disc.at<uint8_t>(dy + k, dx + k) = 1;
      cv::Mat pen(H, W, CV_32F, penalty_.data());
      cv::dilate(pen, pen, disc, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
      cv::Mat cls(H, W, CV_8S, class_.data());
      cv::Mat cls8;
      cls.convertTo(cls8, CV_8U);
      cv::erode(cls8, cls8, disc, cv::Point(-1, -1), 1, cv::BORDER_REPLICATE);
      for (size_t i = 0; i < n; ++i) class_[i] = static_cast<int8_t>(cls8.data[i]);
    }
  }
  // Slopes from central differences where both neighbours' heights are known.
  const double r2 = 2.0 * geo_.resolution;
  for (int r = 1; r + 1 < H; ++r) {
    for (int c = 1; c + 1 < W; ++c) {
      const size_t i = static_cast<size_t>(r) * W + c;
      const float hx0 = height_[i - 1], hx1 = height_[i + 1], hy0 = height_[i - W], hy1 = height_[i + W];
      if (!std::isfinite(hx0) || !std::isfinite(hx1) || !std::isfinite(hy0) || !std::isfinite(hy1)) continue;
      const double gx = (hx1 - hx0) / r2, gy = (hy1 - hy0) / r2;
      slope_[i] = static_cast<float>(std::atan(std::hypot(gx, gy)));
      if (slope_obstacles_ && !lethal_[i] && slope_[i] > steepest_[class_[i]]) {
        lethal_[i] = 1;
        ++steep_cells_;
      }
    }
  }
  // Distance of every cell centre to the nearest lethal cell centre, less half a cell: to its edge.
  cv::Mat free_mask(H, W, CV_8U);
  for (size_t i = 0; i < n; ++i) free_mask.data[i] = lethal_[i] ? 0 : 255;
  cv::Mat dist;
  const float cap = static_cast<float>(std::hypot(W, H) * geo_.resolution);
  clearance_.resize(n);
  if (obstacle_cells_ + steep_cells_ + marked_cells_ == 0) {
    std::fill(clearance_.begin(), clearance_.end(), cap);
    return;
  }
  cv::distanceTransform(free_mask, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  for (int r = 0; r < H; ++r) {
    const float* d = dist.ptr<float>(r);
    for (int c = 0; c < W; ++c) {
      const size_t i = static_cast<size_t>(r) * W + c;
      clearance_[i] = lethal_[i] ? 0.0f : std::min(cap, std::max(0.0f, (d[c] - 0.5f)) * static_cast<float>(geo_.resolution));
    }
  }
}

double PlanningMap::clearanceAt(double x, double y) const {
  int c, r;
  if (!geo_.cellOf(x, y, &c, &r)) return 0.0;
  return clearance_[static_cast<size_t>(r) * geo_.width + c];
}

double PlanningMap::penaltyAt(double x, double y) const {
  int c, r;
  if (!geo_.cellOf(x, y, &c, &r)) return penaltyOfCost(-1);
  return penalty_[static_cast<size_t>(r) * geo_.width + c];
}

bool PlanningMap::exploredAt(double x, double y) const {
  int c, r;
  return geo_.cellOf(x, y, &c, &r) && filled_[static_cast<size_t>(r) * geo_.width + c] >= 0;
}

int PlanningMap::classAt(double x, double y) const {
  int c, r;
  if (!geo_.cellOf(x, y, &c, &r)) return cost_params_.use_mobility ? cost_params_.unknown_class : cost_params_.unaware_class;
  return class_[static_cast<size_t>(r) * geo_.width + c];
}

double PlanningMap::heightAt(double x, double y) const {
  int c, r;
  if (!geo_.cellOf(x, y, &c, &r)) return std::numeric_limits<double>::quiet_NaN();
  // Bilinear between the four cell centres around (x, y) when all are known, else the cell's.
  const double fc = (x - geo_.origin_x) / geo_.resolution - 0.5, fr = (y - geo_.origin_y) / geo_.resolution - 0.5;
  const int c0 = static_cast<int>(std::floor(fc)), r0 = static_cast<int>(std::floor(fr));
  if (c0 >= 0 && r0 >= 0 && c0 + 1 < geo_.width && r0 + 1 < geo_.height) {
    const size_t i = static_cast<size_t>(r0) * geo_.width + c0;
    const double h00 = height_[i], h01 = height_[i + 1], h10 = height_[i + geo_.width], h11 = height_[i + geo_.width + 1];
    if (std::isfinite(h00) && std::isfinite(h01) && std::isfinite(h10) && std::isfinite(h11)) {
      const double tc = fc - c0, tr = fr - r0;
      return (1 - tr) * ((1 - tc) * h00 + tc * h01) + tr * ((1 - tc) * h10 + tc * h11);
    }
  }
  return height_[static_cast<size_t>(r) * geo_.width + c];
}

}  // namespace ssma_planner
