#include "ssma_vo/trajectory_io.h"

#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <ostream>
#include <stdexcept>

#include "ssma_config/atomic_file.h"

namespace ssma_vo {

namespace {

// The unit quaternion of a pose's rotation, w >= 0 so that one rotation has one spelling.
Eigen::Quaterniond unitQuaternion(const Eigen::Isometry3d& pose) {
  Eigen::Quaterniond q(pose.linear());
  q.normalize();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  return q;
}

bool finitePose(const Eigen::Isometry3d& pose) { return pose.matrix().allFinite(); }

[[noreturn]] void fail(const std::string& path, int line, const std::string& fault) {
  throw std::runtime_error(path + ":" + std::to_string(line) + ": " + fault);
}

}  // namespace

bool writeTumTrajectory(const std::string& path, const std::vector<StampedPose>& poses, std::string* error) {
  for (size_t i = 0; i < poses.size(); ++i) {
    if (!std::isfinite(poses[i].stamp) || !finitePose(poses[i].pose)) {
      if (error) *error = "pose " + std::to_string(i) + " of " + path + " is not finite";
      return false;
    }
  }
  return ssma_config::writeFileAtomically(
      path,
      [&poses](std::ostream& out) {
        char line[256];
        for (const StampedPose& p : poses) {
          const Eigen::Vector3d t = p.pose.translation();
          const Eigen::Quaterniond q = unitQuaternion(p.pose);
          std::snprintf(line, sizeof(line), "%.9f %.6f %.6f %.6f %.9f %.9f %.9f %.9f\n", p.stamp, t.x(), t.y(), t.z(),
                        q.x(), q.y(), q.z(), q.w());
          out << line;
        }
        return static_cast<bool>(out);
      },
      error);
}

std::vector<StampedPose> readTumTrajectory(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open the trajectory");
  std::vector<StampedPose> poses;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    const size_t first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    double v[8];
    int n = 0;
    const char* s = line.c_str() + first;
    while (true) {
      while (*s == ' ' || *s == '\t' || *s == '\r') ++s;
      if (!*s) break;
      char* end = nullptr;
      errno = 0;
      const double x = std::strtod(s, &end);
      if (end == s || (*end && *end != ' ' && *end != '\t' && *end != '\r') || errno == ERANGE) {
        const char* stop = s;
        while (*stop && *stop != ' ' && *stop != '\t') ++stop;
        fail(path, line_no, "'" + std::string(s, stop) + "' is not a number");
      }
      if (n < 8) v[n] = x;
      ++n;
      s = end;
    }
    if (n != 8) fail(path, line_no, "expected 8 numbers (stamp tx ty tz qx qy qz qw), got " + std::to_string(n));
    for (double x : v) {
      if (!std::isfinite(x)) fail(path, line_no, "a value is not finite");
    }
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    if (q.norm() < 1e-6) fail(path, line_no, "the quaternion is zero");
    q.normalize();
    StampedPose p;
    p.stamp = v[0];
    p.pose.linear() = q.toRotationMatrix();
    p.pose.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    if (!poses.empty() && p.stamp < poses.back().stamp) {
      fail(path, line_no, "stamp " + std::to_string(p.stamp) + " is before the previous line's");
    }
    poses.push_back(p);
  }
  return poses;
}

}  // namespace ssma_vo
