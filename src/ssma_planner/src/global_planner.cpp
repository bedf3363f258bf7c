#include "ssma_planner/global_planner.h"

#include <algorithm>
#include <cmath>
#include <queue>
#include <utility>

namespace ssma_planner {

namespace {
constexpr float kInf = std::numeric_limits<float>::infinity();
constexpr double kSample = 0.25;  // m between the points a primitive is checked at

double wrap(double a) { return std::atan2(std::sin(a), std::cos(a)); }

/// The pose `s` m along an arc of curvature `k` from `p`.
Pose2 alongArc(const Pose2& p, double k, double s) {
  Pose2 q;
  if (std::abs(k) < 1e-9) {
    q.x = p.x + s * std::cos(p.yaw);
    q.y = p.y + s * std::sin(p.yaw);
    q.yaw = p.yaw;
  } else {
    q.yaw = p.yaw + k * s;
    q.x = p.x + (std::sin(q.yaw) - std::sin(p.yaw)) / k;
    q.y = p.y - (std::cos(q.yaw) - std::cos(p.yaw)) / k;
  }
  return q;
}
}  // namespace

std::vector<FootprintCircle> footprintCircles(const VehicleParams& v) {
  const double third = v.length / 3.0;
  const double r = std::hypot(third / 2.0, v.width / 2.0);
  return {{-third, r}, {0.0, r}, {third, r}};
}

double footprintClearance(const PlanningMap& map, const std::vector<FootprintCircle>& fp, const Pose2& p) {
  double worst = std::numeric_limits<double>::infinity();
  const double c = std::cos(p.yaw), s = std::sin(p.yaw);
  for (const FootprintCircle& f : fp)
    worst = std::min(worst, map.clearanceAt(p.x + f.offset * c, p.y + f.offset * s) - f.radius);
  return worst;
}

GlobalPlanner::GlobalPlanner(const GlobalConfig& config, const VehicleParams& vehicle)
    : config_(config), vehicle_(vehicle), footprint_(footprintCircles(vehicle)) {
  const int n = std::max(1, config_.steering_samples);
  const double kmax = 1.0 / config_.min_turning_radius;
  for (int i = 0; i < n; ++i) curvatures_.push_back(n == 1 ? 0.0 : -kmax + 2.0 * kmax * i / (n - 1));
}

std::string GlobalPlanner::checkGoal(const PlanningMap& map, double gx, double gy) const {
  if (!std::isfinite(gx) || !std::isfinite(gy)) return "the goal is not a finite position";
  if (!map.geometry().contains(gx, gy)) return "the goal is outside the map";
  const double clear = map.clearanceAt(gx, gy);
  if (clear <= 0.0) return "the goal is inside an obstacle";
  if (clear < vehicle_.width / 2.0) return "the goal is too close to an obstacle for the vehicle";
  return "";
}

void GlobalPlanner::heuristic(const PlanningMap& map, double gx, double gy) {
  const GridGeometry& g = map.geometry();
  const int W = g.width, H = g.height;
  h_.assign(g.size(), kInf);
  int gc, gr;
  if (!g.cellOf(gx, gy, &gc, &gr)) return;
  // Cells the vehicle's centre cannot be in, whatever its heading: nearer a lethal cell than
  // its half-width plus the clearance, less a cell of slack for the lattice.
  const float blocked = static_cast<float>(vehicle_.width / 2.0 + config_.clearance - g.resolution);
  using Item = std::pair<float, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  const int goal = gr * W + gc;
  h_[goal] = 0.0f;
  open.push({0.0f, goal});
  static const int dc[8] = {1, -1, 0, 0, 1, 1, -1, -1}, dr[8] = {0, 0, 1, -1, 1, -1, 1, -1};
  const float step[8] = {1, 1, 1, 1, float(M_SQRT2), float(M_SQRT2), float(M_SQRT2), float(M_SQRT2)};
  const float res = static_cast<float>(g.resolution);
  while (!open.empty()) {
    const auto [d, i] = open.top();
    open.pop();
    if (d > h_[i]) continue;
    const int r = i / W, c = i % W;
    for (int k = 0; k < 8; ++k) {
      const int nc = c + dc[k], nr = r + dr[k];
      if (nc < 0 || nr < 0 || nc >= W || nr >= H) continue;
      const int j = nr * W + nc;
      if (map.clearance(j) < blocked) continue;
      const float nd = d + step[k] * res * (1.0f + 0.5f * (map.penalty(i) + map.penalty(j)));
      if (nd < h_[j]) {
        h_[j] = nd;
        open.push({nd, j});
      }
    }
  }
}

double GlobalPlanner::h(const PlanningMap& map, double x, double y) const {
  int c, r;
  if (!map.geometry().cellOf(x, y, &c, &r)) return kInf;
  return h_[static_cast<size_t>(r) * map.geometry().width + c];
}

bool GlobalPlanner::sweep(const PlanningMap& map, const Node& from, int k, bool escaping, Node* to,
                          double* penalty) const {
  const double kappa = curvatures_[k];
  const int samples = std::max(1, static_cast<int>(std::ceil(config_.step / kSample - 1e-9)));
  Pose2 p{from.x, from.y, from.yaw};
  double pen = 0.0;
  for (int i = 1; i <= samples; ++i) {
    const Pose2 q = alongArc(p, kappa, config_.step * i / samples);
    const double clear = footprintClearance(map, footprint_, q);
    // Leaving a start that is already too near an obstacle: anything short of touching it.
    if (clear < (escaping ? 0.0 : config_.clearance)) return false;
    pen += map.penaltyAt(q.x, q.y);
    if (i == samples) {
      to->x = q.x;
      to->y = q.y;
      to->yaw = wrap(q.yaw);
    }
  }
  *penalty = pen / samples;
  return true;
}

GlobalPlan GlobalPlanner::plan(const PlanningMap& map, const Pose2& start, double gx, double gy) {
  GlobalPlan out;
  if (!std::isfinite(start.x) || !std::isfinite(start.y) || !std::isfinite(start.yaw)) {
    out.reason = "the start pose is not finite";
    return out;
  }
  if (!map.geometry().contains(start.x, start.y)) {
    out.reason = "the vehicle is outside the map";
    return out;
  }
  out.reason = checkGoal(map, gx, gy);
  if (!out.reason.empty()) return out;
  heuristic(map, gx, gy);
  // The start's own cell may be too near an obstacle for the heuristic: look around it.
  double h0 = kInf;
  for (double dx = -1.0; dx <= 1.0; dx += 0.25)
    for (double dy = -1.0; dy <= 1.0; dy += 0.25) h0 = std::min(h0, h(map, start.x + dx, start.y + dy));
  if (!std::isfinite(h0)) {
    out.reason = "no path: the goal cannot be reached from here (obstacles or steep ground in between)";
    return out;
  }

  // Closed set: bins of bin_size x bin_size x 360/headings deg over the map.
  const GridGeometry& g = map.geometry();
  GridGeometry b;
  b.resolution = config_.bin_size;
  b.origin_x = g.origin_x;
  b.origin_y = g.origin_y;
  b.width = static_cast<int>(std::ceil(g.width * g.resolution / b.resolution));
  b.height = static_cast<int>(std::ceil(g.height * g.resolution / b.resolution));
  const size_t nbins = b.size() * static_cast<size_t>(config_.headings);
  if (best_g_.size() != nbins || bins_.width != b.width || bins_.height != b.height) {
    best_g_.assign(nbins, kInf);
    generation_.assign(nbins, 0);
    closed_.assign(nbins, 0);
    gen_ = 0;
  }
  bins_ = b;
  ++gen_;
  auto bin = [&](double x, double y, double yaw) -> long {
    int c, r;
    if (!b.cellOf(x, y, &c, &r)) return -1;
    int t = static_cast<int>(std::floor((wrap(yaw) + M_PI) / (2 * M_PI) * config_.headings));
    t = std::min(std::max(t, 0), config_.headings - 1);
    return (static_cast<long>(r) * b.width + c) * config_.headings + t;
  };
  auto seen = [&](long i) { return generation_[i] == gen_; };
  auto touch = [&](long i) {
    if (!seen(i)) {
      generation_[i] = gen_;
      best_g_[i] = kInf;
      closed_[i] = 0;
    }
  };

  std::vector<Node> nodes;
  nodes.reserve(1 << 16);
  nodes.push_back({start.x, start.y, wrap(start.yaw), 0.0, -1, -1});
  const bool start_blocked = footprintClearance(map, footprint_, start) < config_.clearance;
  using Item = std::pair<double, int>;
  std::priority_queue<Item, std::vector<Item>, std::greater<Item>> open;
  open.push({config_.heuristic_weight * h0, 0});
  const double goal_tol2 = config_.goal_tolerance * config_.goal_tolerance;
  const double escape = 2.0;  // m a blocked start may drive while it gets clear
  int goal_node = -1;
  while (!open.empty() && out.expansions < config_.max_expansions) {
    const int id = open.top().second;
    open.pop();
    const Node cur = nodes[id];
    const long cb = bin(cur.x, cur.y, cur.yaw);
    if (cb >= 0) {
      touch(cb);
      if (closed_[cb] && id != 0) continue;
      closed_[cb] = 1;
    }
    ++out.expansions;
    if ((cur.x - gx) * (cur.x - gx) + (cur.y - gy) * (cur.y - gy) <= goal_tol2) {
      goal_node = id;
      break;
    }
    const bool escaping = start_blocked && std::hypot(cur.x - start.x, cur.y - start.y) < escape;
    for (int k = 0; k < static_cast<int>(curvatures_.size()); ++k) {
      Node nx;
      double pen;
      if (!sweep(map, cur, k, escaping, &nx, &pen)) continue;
      const double hn = h(map, nx.x, nx.y);
      if (!std::isfinite(hn)) continue;
      double step_cost = config_.step * (1.0 + pen);
      if (curvatures_[k] != 0.0) step_cost *= 1.0 + config_.steering_penalty;
      if (cur.curvature >= 0 && cur.curvature != k) step_cost += config_.steering_change_penalty * config_.step;
      nx.g = cur.g + step_cost;
      nx.parent = id;
      nx.curvature = k;
      const long nb = bin(nx.x, nx.y, nx.yaw);
      if (nb < 0) continue;
      touch(nb);
      if (closed_[nb] || nx.g >= best_g_[nb]) continue;
      best_g_[nb] = static_cast<float>(nx.g);
      nodes.push_back(nx);
      open.push({nx.g + config_.heuristic_weight * hn, static_cast<int>(nodes.size()) - 1});
    }
  }
  if (goal_node < 0) {
    out.reason = out.expansions >= config_.max_expansions
                     ? "no path found within " + std::to_string(config_.max_expansions) + " expansions"
                     : "no path: every way to the goal is blocked for the vehicle's footprint and turning radius";
    return out;
  }
  out.ok = true;
  out.cost = nodes[goal_node].g;
  out.poses = trace(nodes, goal_node);
  for (size_t i = 1; i < out.poses.size(); ++i)
    out.length += std::hypot(out.poses[i].x - out.poses[i - 1].x, out.poses[i].y - out.poses[i - 1].y);
  return out;
}

std::vector<Pose2> GlobalPlanner::trace(const std::vector<Node>& nodes, int last) const {
  std::vector<int> chain;
  for (int i = last; i >= 0; i = nodes[i].parent) chain.push_back(i);
  std::reverse(chain.begin(), chain.end());
  std::vector<Pose2> poses;
  const Node& s = nodes[chain.front()];
  poses.push_back({s.x, s.y, s.yaw});
  const int samples = std::max(1, static_cast<int>(std::ceil(config_.step / kSample - 1e-9)));
  for (size_t j = 1; j < chain.size(); ++j) {
    const Node& a = nodes[chain[j - 1]];
    const Node& n = nodes[chain[j]];
    for (int i = 1; i <= samples; ++i) {
      Pose2 q = alongArc({a.x, a.y, a.yaw}, curvatures_[n.curvature], config_.step * i / samples);
      q.yaw = wrap(q.yaw);
      poses.push_back(q);
    }
  }
  return poses;
}

double GlobalPlanner::pathCost(const PlanningMap& map, const std::vector<Pose2>& path, size_t from) const {
  double cost = 0.0;
  for (size_t i = from; i < path.size(); ++i) {
    if (footprintClearance(map, footprint_, path[i]) < 0.0) return std::numeric_limits<double>::infinity();
    if (i == from) continue;
    const double d = std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
    cost += d * (1.0 + map.penaltyAt(path[i].x, path[i].y));
  }
  return cost;
}

size_t GlobalPlanner::firstBlocked(const PlanningMap& map, const std::vector<Pose2>& path, size_t from,
                                   double length) const {
  double along = 0.0;
  for (size_t i = from; i < path.size(); ++i) {
    if (i > from) along += std::hypot(path[i].x - path[i - 1].x, path[i].y - path[i - 1].y);
    if (along > length) break;
    if (footprintClearance(map, footprint_, path[i]) < config_.clearance) return i;
  }
  return npos;
}

double GlobalPlanner::backoffCurvature(const PlanningMap& map, const Pose2& pose, double distance, double goal_x,
                                       double goal_y, double look_ahead) {
  if (!(distance > 0.0) || !std::isfinite(pose.x) || !std::isfinite(pose.y) || !std::isfinite(pose.yaw)) return 0.0;
  if (!map.geometry().contains(goal_x, goal_y)) return 0.0;
  heuristic(map, goal_x, goal_y);
  const double k = 1.0 / config_.min_turning_radius;
  const int samples = std::max(1, static_cast<int>(std::ceil(distance / kSample - 1e-9)));
  const GridGeometry& g = map.geometry();
  // A turning arc leaves the track the vehicle came along: its footprint's circles only over
  // cells of their own cost (seen, not filled) and not low (next to mud unseen ground is mud).
  auto seen = [&](const Pose2& q) {
    for (const FootprintCircle& f : footprint_) {
      int c, r;
      if (!g.cellOf(q.x + f.offset * std::cos(q.yaw), q.y + f.offset * std::sin(q.yaw), &c, &r)) return false;
      const size_t i = static_cast<size_t>(r) * g.width + c;
      if (map.cost(i) < 0 || map.mobilityClass(i) == kLow) return false;
    }
    return true;
  };
  double best = 0.0, best_cost = std::numeric_limits<double>::infinity();
  for (const double kappa : {0.0, k, -k}) {  // straight first: it wins a tie
    double cost = 0.0;
    bool clear = true;
    Pose2 q = pose;
    for (int i = 1; i <= samples && clear; ++i) {
      q = alongArc(pose, kappa, -distance * i / samples);
      clear = footprintClearance(map, footprint_, q) >= 0.0 && (kappa == 0.0 || seen(q));
      cost += distance / samples * (1.0 + map.penaltyAt(q.x, q.y));
    }
    if (!clear) continue;
    const double ahead = h(map, q.x + look_ahead * std::cos(q.yaw), q.y + look_ahead * std::sin(q.yaw));
    if (cost + ahead < best_cost) {
      best_cost = cost + ahead;
      best = kappa;
    }
  }
  return best;
}

}  // namespace ssma_planner
