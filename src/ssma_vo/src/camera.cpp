#include "ssma_vo/camera.h"

#include <yaml-cpp/yaml.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <vector>

namespace ssma_vo {

namespace {

std::string number(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

[[noreturn]] void fail(const std::string& path, const std::string& fault) {
  throw IntrinsicsError(path + ": " + fault);
}

// One token as a double; the whole token must be the number ("1.5px" is not one).
bool parseNumber(const std::string& token, double* v) {
  if (token.empty()) return false;
  char* end = nullptr;
  errno = 0;
  *v = std::strtod(token.c_str(), &end);
  return end == token.c_str() + token.size() && errno != ERANGE;
}

// KITTI odometry calib.txt: `P<n>: ` and the 12 numbers of a 3x4 projection, row-major.
PinholeCamera readKitti(const std::string& path, const std::string& text, int camera) {
  const std::string key = "P" + std::to_string(camera);
  std::istringstream lines(text);
  std::string line;
  std::vector<double> p;
  int line_no = 0, found_at = 0;
  while (std::getline(lines, line)) {
    ++line_no;
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    std::istringstream name_stream(line.substr(0, colon));
    std::string name;
    name_stream >> name;
    if (name != key) continue;
    if (found_at) {
      fail(path, "two " + key + " lines (" + std::to_string(found_at) + " and " + std::to_string(line_no) + ")");
    }
    found_at = line_no;
    std::istringstream values(line.substr(colon + 1));
    std::string token;
    while (values >> token) {
      double v = 0;
      if (!parseNumber(token, &v)) {
        fail(path, key + ": '" + token + "' is not a number (line " + std::to_string(line_no) + ")");
      }
      p.push_back(v);
    }
  }
  if (!found_at) {
    fail(path, "no " + key + " line (a KITTI calib.txt has 'P0: ' .. 'P3: ' lines; camera " + std::to_string(camera) +
                   " reads " + key + ")");
  }
  if (p.size() != 12) {
    fail(path, key + ": expected 12 numbers (a 3x4 projection), got " + std::to_string(p.size()) + " (line " +
                   std::to_string(found_at) + ")");
  }
  PinholeCamera cam;
  cam.fx = p[0];
  cam.cx = p[2];
  cam.fy = p[5];
  cam.cy = p[6];
  // A rectified projection has no skew and [0 0 1] as its last row's rotation part.
  if (p[1] != 0 || p[4] != 0 || p[8] != 0 || p[9] != 0 || p[10] != 1) {
    fail(path, key + ": not a rectified pinhole projection (expected P[0][1] = P[1][0] = 0 and a last row 0 0 1 *)");
  }
  return cam;
}

double yamlNumber(const std::string& path, const YAML::Node& node, const std::string& key) {
  if (!node.IsScalar()) fail(path, key + ": expected a number");
  double v = 0;
  if (!parseNumber(node.Scalar(), &v)) {
    // YAML's own spellings of the specials (.nan, .inf) are numbers too.
    try {
      v = node.as<double>();
    } catch (const YAML::Exception&) {
      fail(path, key + ": expected a number, got '" + node.Scalar() + "'");
    }
  }
  return v;
}

std::vector<double> yamlNumbers(const std::string& path, const YAML::Node& node, const std::string& key) {
  if (!node.IsSequence()) fail(path, key + ": expected a list of numbers");
  std::vector<double> out;
  for (size_t i = 0; i < node.size(); ++i) {
    out.push_back(yamlNumber(path, node[i], key + "[" + std::to_string(i) + "]"));
  }
  return out;
}

int yamlSize(const std::string& path, const YAML::Node& node, const std::string& key) {
  const double v = yamlNumber(path, node, key);
  if (!(v >= 1 && v <= 100000) || v != std::floor(v)) {
    fail(path, key + ": expected a size in pixels, got " + node.Scalar());
  }
  return static_cast<int>(v);
}

// Up to five plumb-bob coefficients; a longer list (rational model) only when the rest are 0.
void readDistortion(const std::string& path, const YAML::Node& node, const std::string& key, PinholeCamera* cam) {
  const std::vector<double> d = yamlNumbers(path, node, key);
  for (size_t i = 0; i < d.size(); ++i) {
    if (i < cam->dist.size()) {
      cam->dist[i] = d[i];
    } else if (d[i] != 0) {
      fail(path, key + ": " + std::to_string(d.size()) +
                     " coefficients; only plumb bob (k1 k2 p1 p2 k3) is supported, and coefficient " +
                     std::to_string(i) + " is " + number(d[i]));
    }
  }
}

// ROS camera_info YAML, as camera_calibration writes it.
PinholeCamera readCameraInfo(const std::string& path, const YAML::Node& root) {
  PinholeCamera cam;
  const YAML::Node matrix = root["camera_matrix"];
  if (!matrix.IsMap() || !matrix["data"]) fail(path, "camera_matrix: expected a map with 'data: [9 numbers]'");
  const std::vector<double> k = yamlNumbers(path, matrix["data"], "camera_matrix/data");
  if (k.size() != 9) fail(path, "camera_matrix/data: expected 9 numbers, got " + std::to_string(k.size()));
  cam.fx = k[0];
  cam.cx = k[2];
  cam.fy = k[4];
  cam.cy = k[5];
  if (root["image_width"] || root["image_height"]) {
    if (!root["image_width"] || !root["image_height"]) fail(path, "image_width and image_height go together");
    cam.width = yamlSize(path, root["image_width"], "image_width");
    cam.height = yamlSize(path, root["image_height"], "image_height");
  }
  if (const YAML::Node model = root["distortion_model"]) {
    const std::string name = model.IsScalar() ? model.Scalar() : "";
    if (name != "plumb_bob" && name != "rational_polynomial" && name != "radtan") {
      fail(path, "distortion_model: '" + name + "' is not supported (plumb_bob)");
    }
  }
  if (const YAML::Node dist = root["distortion_coefficients"]) {
    if (!dist.IsMap() || !dist["data"]) fail(path, "distortion_coefficients: expected a map with 'data: [...]'");
    readDistortion(path, dist["data"], "distortion_coefficients/data", &cam);
  }
  return cam;
}

// Plain YAML: fx fy cx cy [width height] [dist].
PinholeCamera readPlainYaml(const std::string& path, const YAML::Node& root) {
  PinholeCamera cam;
  for (const char* key : {"fx", "fy", "cx", "cy"}) {
    if (!root[key]) {
      fail(path, std::string("no '") + key + "' (expected fx, fy, cx, cy or a camera_info camera_matrix)");
    }
  }
  cam.fx = yamlNumber(path, root["fx"], "fx");
  cam.fy = yamlNumber(path, root["fy"], "fy");
  cam.cx = yamlNumber(path, root["cx"], "cx");
  cam.cy = yamlNumber(path, root["cy"], "cy");
  if (root["width"] || root["height"]) {
    if (!root["width"] || !root["height"]) fail(path, "width and height go together");
    cam.width = yamlSize(path, root["width"], "width");
    cam.height = yamlSize(path, root["height"], "height");
  }
  if (root["dist"]) readDistortion(path, root["dist"], "dist", &cam);
  return cam;
}

PinholeCamera readYaml(const std::string& path, const std::string& text) {
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    fail(path, "not valid YAML (line " + std::to_string(e.mark.line + 1) + ": " + e.msg + ")");
  }
  if (!root.IsMap()) fail(path, "expected a YAML map of intrinsics (fx, fy, cx, cy) or a KITTI calib.txt");
  if (root["camera_matrix"]) return readCameraInfo(path, root);
  return readPlainYaml(path, root);
}

}  // namespace

void PinholeCamera::validate(const std::string& what) const {
  const auto bad = [&what](const std::string& fault) { throw IntrinsicsError(what + ": " + fault); };
  for (const auto& [name, v] : {std::pair<const char*, double>{"fx", fx}, {"fy", fy}, {"cx", cx}, {"cy", cy}}) {
    if (!std::isfinite(v)) bad(std::string(name) + " is " + number(v) + " (not a finite number)");
  }
  for (size_t i = 0; i < dist.size(); ++i) {
    if (!std::isfinite(dist[i])) bad("distortion coefficient " + std::to_string(i) + " is " + number(dist[i]));
  }
  if (fx <= 0) bad("fx must be > 0, is " + number(fx));
  if (fy <= 0) bad("fy must be > 0, is " + number(fy));
  if (width < 0 || height < 0 || (width == 0) != (height == 0)) {
    bad("image size " + std::to_string(width) + "x" + std::to_string(height) + " is not a size");
  }
  if (width > 0 && !(cx >= 0 && cx < width && cy >= 0 && cy < height)) {
    bad("principal point (" + number(cx) + ", " + number(cy) + ") is outside the " + std::to_string(width) + "x" +
        std::to_string(height) + " image");
  }
}

Eigen::Matrix3d PinholeCamera::K() const {
  Eigen::Matrix3d k;
  k << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return k;
}

PinholeCamera loadIntrinsics(const std::string& path, int camera) {
  if (camera < 0 || camera > 9) fail(path, "camera " + std::to_string(camera) + " is not 0..9");
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) fail(path, "no such file");
  if (std::filesystem::is_directory(path, ec)) fail(path, "is a directory, not an intrinsics file");
  std::ifstream in(path);
  if (!in) fail(path, "cannot read the intrinsics file");
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();
  if (text.find_first_not_of(" \t\r\n") == std::string::npos) fail(path, "the file is empty");

  // KITTI by its `P<n>:` lines, or by the name it always has.
  static const std::regex kKittiLine(R"((^|\n)[ \t]*P[0-9][ \t]*:)");
  const bool kitti = std::regex_search(text, kKittiLine) ||
                     (path.size() >= 4 && path.compare(path.size() - 4, 4, ".txt") == 0);
  PinholeCamera cam = kitti ? readKitti(path, text, camera) : readYaml(path, text);
  cam.validate(path);
  return cam;
}

}  // namespace ssma_vo
