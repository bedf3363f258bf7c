#include "image_sequence.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

namespace ssma_vo {

namespace fs = std::filesystem;

namespace {

bool parseNumber(const std::string& token, double* v) {
  if (token.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtod(token.c_str(), &end);
  return end == token.c_str() + token.size() && errno != ERANGE && std::isfinite(*v);
}

std::string lineRef(const std::string& path, int line) { return path + ":" + std::to_string(line); }

void checkIncreasing(const std::string& path, int line, const std::vector<double>& stamps) {
  if (stamps.size() >= 2 && !(stamps.back() > stamps[stamps.size() - 2])) {
    throw InputError(lineRef(path, line) + ": stamp " + std::to_string(stamps.back()) +
                     " is not after the previous one");
  }
}

bool isImageName(const fs::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".png" || ext == ".jpg" || ext == ".jpeg";
}

// KITTI odometry: image_0/ (grey, P0) or image_2/ (colour, P2), times.txt.
ImageSequence openKitti(const fs::path& dir) {
  ImageSequence seq;
  seq.layout = "kitti";
  seq.camera = fs::is_directory(dir / "image_0") ? 0 : 2;
  seq.image_dir = (dir / ("image_" + std::to_string(seq.camera))).string();
  for (const fs::directory_entry& e : fs::directory_iterator(seq.image_dir)) {
    if (e.is_regular_file() && isImageName(e.path())) seq.images.push_back(e.path().string());
  }
  // By number when the names are numbers (0.png, 1.png, ..., 10.png), else by name.
  const auto stem = [](const std::string& p) { return fs::path(p).stem().string(); };
  const bool numbered = std::all_of(seq.images.begin(), seq.images.end(), [&stem](const std::string& p) {
    const std::string s = stem(p);
    return !s.empty() && s.size() < 19 && s.find_first_not_of("0123456789") == std::string::npos;
  });
  std::sort(seq.images.begin(), seq.images.end(), [&](const std::string& a, const std::string& b) {
    return numbered ? std::stoll(stem(a)) < std::stoll(stem(b)) : a < b;
  });
  if (seq.images.empty()) throw InputError(seq.image_dir + ": no .png images");

  const std::string times = (dir / "times.txt").string();
  std::ifstream in(times);
  if (!in) throw InputError(times + ": no such file (a KITTI folder has one stamp a line per image)");
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream tokens(line);
    std::string token, extra;
    if (!(tokens >> token)) continue;
    double stamp = 0;
    if (!parseNumber(token, &stamp) || (tokens >> extra)) {
      throw InputError(lineRef(times, line_no) + ": expected one stamp, got '" + line + "'");
    }
    seq.stamps.push_back(stamp);
    checkIncreasing(times, line_no, seq.stamps);
  }
  if (seq.stamps.size() != seq.images.size()) {
    throw InputError(times + ": " + std::to_string(seq.stamps.size()) + " stamps for " +
                     std::to_string(seq.images.size()) + " images in " + seq.image_dir);
  }
  return seq;
}

// TUM RGB-D: rgb.txt of `stamp rgb/NAME.png` lines.
ImageSequence openTum(const fs::path& dir) {
  ImageSequence seq;
  seq.layout = "tum";
  seq.image_dir = (dir / "rgb").string();
  const std::string list = (dir / "rgb.txt").string();
  std::ifstream in(list);
  if (!in) throw InputError(list + ": cannot read");
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream tokens(line);
    std::string token, name, extra;
    if (!(tokens >> token) || token[0] == '#') continue;
    double stamp = 0;
    if (!parseNumber(token, &stamp) || !(tokens >> name) || (tokens >> extra)) {
      throw InputError(lineRef(list, line_no) + ": expected 'stamp rgb/NAME.png', got '" + line + "'");
    }
    const fs::path image = dir / name;
    if (!fs::is_regular_file(image)) throw InputError(lineRef(list, line_no) + ": no image " + image.string());
    seq.images.push_back(image.string());
    seq.stamps.push_back(stamp);
    checkIncreasing(list, line_no, seq.stamps);
  }
  if (seq.images.empty()) throw InputError(list + ": lists no images");
  return seq;
}

std::vector<double> numbers(const std::string& path, const YAML::Node& node, const std::string& key, size_t n) {
  if (!node.IsSequence() || node.size() != n) {
    throw InputError(path + ": " + key + ": expected a list of " + std::to_string(n) + " numbers");
  }
  std::vector<double> out(n);
  for (size_t i = 0; i < n; ++i) {
    if (!node[i].IsScalar() || !parseNumber(node[i].Scalar(), &out[i])) {
      throw InputError(path + ": " + key + "[" + std::to_string(i) + "]: expected a finite number");
    }
  }
  return out;
}

}  // namespace

ImageSequence openImageSequence(const std::string& dir_name) {
  const fs::path dir(dir_name);
  std::error_code ec;
  if (!fs::exists(dir, ec)) throw InputError(dir_name + ": no such folder");
  if (!fs::is_directory(dir, ec)) throw InputError(dir_name + ": not a folder");
  try {
    if (fs::is_directory(dir / "image_0") || fs::is_directory(dir / "image_2")) return openKitti(dir);
    if (fs::is_regular_file(dir / "rgb.txt")) return openTum(dir);
  } catch (const fs::filesystem_error& e) {
    throw InputError(dir_name + ": " + e.what());
  }
  throw InputError(dir_name + ": no image folder (KITTI: image_0/ or image_2/ with times.txt; TUM: rgb.txt and rgb/)");
}

cv::Mat readFrame(const std::string& path, bool* bgr) {
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw InputError("unreadable image " + path);
  if (raw.depth() != CV_8U) {
    throw InputError("image " + path + ": " + std::to_string(8 * raw.elemSize1()) +
                     "-bit samples; 8-bit grey or colour images only");
  }
  *bgr = false;
  switch (raw.channels()) {
    case 1:
      return raw;
    case 3:
      *bgr = true;
      return raw;
    case 4: {
      cv::Mat colour;
      cv::cvtColor(raw, colour, cv::COLOR_BGRA2BGR);
      *bgr = true;
      return colour;
    }
    default:
      throw InputError("image " + path + ": " + std::to_string(raw.channels()) +
                       " channels; grey (1), colour (3) or colour with alpha (4) only");
  }
}

bool readCameraMount(const std::string& path, Eigen::Isometry3d* base_to_camera) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    throw InputError(path + ": not valid YAML (" + e.msg + ")");
  }
  const YAML::Node mount = root.IsMap() ? root["base_to_camera"] : YAML::Node();
  if (!mount) return false;
  if (!mount.IsMap()) throw InputError(path + ": base_to_camera: expected {translation: [...], rotation: [...]}");
  const std::vector<double> t = numbers(path, mount["translation"], "base_to_camera/translation", 3);
  const std::vector<double> r = numbers(path, mount["rotation"], "base_to_camera/rotation", 4);
  Eigen::Quaterniond q(r[3], r[0], r[1], r[2]);
  if (std::abs(q.norm() - 1) > 1e-3) {
    throw InputError(path + ": base_to_camera/rotation: [qx, qy, qz, qw] of norm " + std::to_string(q.norm()) +
                     ", not a unit quaternion");
  }
  base_to_camera->setIdentity();
  base_to_camera->linear() = q.normalized().toRotationMatrix();
  base_to_camera->translation() = Eigen::Vector3d(t[0], t[1], t[2]);
  return true;
}

Eigen::Isometry3d pitchedCameraMount(double height, double pitch_deg) {
  // Columns: the optical axes x (right), y (down), z (forward) in the base frame, level.
  Eigen::Matrix3d level;
  level << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  // A positive turn about the base's y axis (left) tips its x axis down.
  const Eigen::AngleAxisd pitch(pitch_deg * M_PI / 180.0, Eigen::Vector3d::UnitY());
  Eigen::Isometry3d mount = Eigen::Isometry3d::Identity();
  mount.linear() = pitch.toRotationMatrix() * level;
  mount.translation() = Eigen::Vector3d(0, 0, height);
  return mount;
}

std::vector<double> readWheelSpeeds(const std::string& dir, const std::vector<double>& stamps) {
  const fs::path path = fs::path(dir) / "wheel_speed.txt";
  std::ifstream in(path);
  if (!in) return {};
  std::vector<std::pair<double, double>> rows;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double t, v;
    std::string extra;
    if (!(fields >> t >> v) || (fields >> extra) || !std::isfinite(t) || !std::isfinite(v) ||
        (!rows.empty() && t <= rows.back().first))
      throw InputError(path.string() + ": line " + std::to_string(number) + " is not 'stamp speed' after the line before");
    rows.emplace_back(t, v);
  }
  std::vector<double> out(stamps.size(), std::numeric_limits<double>::quiet_NaN());
  if (rows.empty()) return out;
  for (size_t i = 0; i < stamps.size(); ++i) {
    const double t = stamps[i];
    auto hi = std::lower_bound(rows.begin(), rows.end(), std::make_pair(t, -1e300));
    if (hi == rows.end()) continue;
    if (hi->first == t) {
      out[i] = hi->second;
      continue;
    }
    if (hi == rows.begin()) continue;
    const auto lo = std::prev(hi);
    const double a = (t - lo->first) / (hi->first - lo->first);
    out[i] = lo->second + a * (hi->second - lo->second);
  }
  return out;
}

std::vector<Eigen::Vector3d> readGyroRates(const std::string& dir, const std::vector<double>& stamps) {
  const fs::path path = fs::path(dir) / "imu.txt";
  std::ifstream in(path);
  if (!in) return {};
  std::vector<std::pair<double, Eigen::Vector3d>> rows;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    double t;
    Eigen::Vector3d w;
    std::string extra;
    if (!(fields >> t >> w.x() >> w.y() >> w.z()) || (fields >> extra) || !std::isfinite(t) || !w.allFinite() ||
        (!rows.empty() && t < rows.back().first))
      throw InputError(path.string() + ": line " + std::to_string(number) + " is not 'stamp wx wy wz' after the line before");
    rows.emplace_back(t, w);
  }
  const Eigen::Vector3d none = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
  std::vector<Eigen::Vector3d> out(stamps.size(), none);
  size_t j = 0;
  for (size_t i = 1; i < stamps.size(); ++i) {
    while (j < rows.size() && rows[j].first <= stamps[i - 1]) ++j;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
    for (size_t k = j; k < rows.size() && rows[k].first <= stamps[i]; ++k, ++n) sum += rows[k].second;
    if (n > 0) out[i] = sum / n;
  }
  return out;
}

}  // namespace ssma_vo
