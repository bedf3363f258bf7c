#include "ssma_sim/ground_truth_io.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <stdexcept>

namespace ssma_sim {

namespace {

void writeAtomically(const std::filesystem::path& path, const std::function<bool(const std::string&)>& write) {
  const std::filesystem::path tmp = path.string() + ".tmp" + path.extension().string();
  if (!write(tmp.string())) throw std::runtime_error("cannot write " + tmp.string());
  std::filesystem::rename(tmp, path);
}

cv::Mat toImage(const World& w, const std::vector<int8_t>& grid) {
  cv::Mat img(w.ny, w.nx, CV_8UC1);
  for (int iy = 0; iy < w.ny; ++iy)
    for (int ix = 0; ix < w.nx; ++ix)
      img.at<uint8_t>(w.ny - 1 - iy, ix) = static_cast<uint8_t>(grid[static_cast<size_t>(iy) * w.nx + ix]);
  return img;
}

/// 16-bit image of the heightfield (without micro-roughness): (h - offset) / kHeightScale,
/// row 0 at the largest y as the class images.
constexpr double kHeightScale = 0.001;  // m per unit: mm

cv::Mat heightImage(const World& w, double* offset) {
  const auto [lo, hi] = std::minmax_element(w.heights.begin(), w.heights.end());
  *offset = w.heights.empty() ? 0.0 : std::floor(*lo / kHeightScale) * kHeightScale;
  if (!w.heights.empty() && (*hi - *offset) / kHeightScale > 65535.0)
    throw std::runtime_error("heights span more than 65.5 m: not representable in terrain_height.png");
  cv::Mat img(w.ny, w.nx, CV_16UC1);
  for (int iy = 0; iy < w.ny; ++iy)
    for (int ix = 0; ix < w.nx; ++ix) {
      const double h = w.heights[static_cast<size_t>(iy) * w.nx + ix];
      img.at<uint16_t>(w.ny - 1 - iy, ix) = static_cast<uint16_t>(std::lround((h - *offset) / kHeightScale));
    }
  return img;
}

}  // namespace

void saveGroundTruth(const World& w, const std::string& dir_name) {
  const std::filesystem::path dir(dir_name);
  std::filesystem::create_directories(dir);
  const cv::Mat cls = toImage(w, w.classGrid());
  const cv::Mat type = toImage(w, w.typeGrid());
  cv::Mat color(cls.size(), CV_8UC3);
  for (int r = 0; r < cls.rows; ++r) {
    for (int c = 0; c < cls.cols; ++c) {
      const uint8_t v = cls.at<uint8_t>(r, c);
      cv::Vec3b bgr(0, 0, 0);
      if (v == 0) bgr = {40, 40, 220};
      if (v == 1) bgr = {40, 210, 230};
      if (v == 2) bgr = {60, 180, 60};
      color.at<cv::Vec3b>(r, c) = bgr;
    }
  }
  writeAtomically(dir / "terrain_class.png", [&](const std::string& p) { return cv::imwrite(p, cls); });
  writeAtomically(dir / "terrain_class_color.png", [&](const std::string& p) { return cv::imwrite(p, color); });
  writeAtomically(dir / "terrain_type.png", [&](const std::string& p) { return cv::imwrite(p, type); });
  double height_offset = 0.0;
  const cv::Mat height = heightImage(w, &height_offset);
  writeAtomically(dir / "terrain_height.png", [&](const std::string& p) { return cv::imwrite(p, height); });
  writeAtomically(dir / "terrain.yaml", [&](const std::string& p) {
    std::ofstream out(p);
    out << "# Ground truth of one SSMA world. Image row 0 is the largest y (map_server layout);\n"
        << "# cell (col, row) is centred at (origin_x + col * resolution, origin_y + (height - 1 - row) * resolution).\n";
    out << "seed: " << w.seed << "\n";
    out << "fingerprint: \"" << std::hex << w.fingerprint() << std::dec << "\"\n";
    out << "resolution: " << w.resolution << "\n";
    out << "origin_x: " << w.origin_x << "\norigin_y: " << w.origin_y << "\n";
    out << "width: " << w.nx << "\nheight: " << w.ny << "\n";
    out << "class_image: terrain_class.png\ntype_image: terrain_type.png\n";
    out << "# terrain_height.png: 16-bit, height (m, without micro-roughness) = height_offset + value * height_scale\n";
    out << "height_image: terrain_height.png\nheight_offset: " << height_offset << "\nheight_scale: " << kHeightScale
        << "\n";
    out << "classes: {0: low, 1: medium, 2: high, 100: obstacle}\n";
    out << "types:\n";
    for (size_t i = 0; i < w.types.size(); ++i)
      out << "  - {id: " << i << ", name: " << w.types[i].name << ", mobility: " << mobilityName(w.types[i].mobility)
          << "}\n";
    out << "obstacles: " << w.obstacles.size() << "\n";
    return static_cast<bool>(out.flush());
  });
}

}  // namespace ssma_sim
