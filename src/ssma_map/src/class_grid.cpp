#include "ssma_map/class_grid.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <opencv2/imgcodecs.hpp>
#include <sstream>
#include <stdexcept>

#include "ssma_config/atomic_file.h"

namespace ssma_map {

bool GridSpec::sameAs(const GridSpec& o) const {
  return width == o.width && height == o.height && std::fabs(resolution - o.resolution) < 1e-9 &&
         std::fabs(origin_x - o.origin_x) < 1e-6 && std::fabs(origin_y - o.origin_y) < 1e-6;
}

std::vector<int8_t> costGrid(const ClassGrid& g, const std::array<int, 3>& cost, bool expected) {
  std::vector<int8_t> out(g.classes.size(), -1);
  for (size_t i = 0; i < out.size(); ++i) {
    if (g.classes[i] < 0) continue;
    if (!expected) {
      out[i] = static_cast<int8_t>(cost[g.classes[i]]);
      continue;
    }
    const float* p = &g.probabilities[3 * i];
    const double c = p[0] * cost[0] + p[1] * cost[1] + p[2] * cost[2];
    out[i] = static_cast<int8_t>(std::lround(std::min(100.0, std::max(0.0, c))));
  }
  return out;
}

namespace {

// Image row 0 is the grid's last row (largest y), as map_server and the ground truth have it.
template <class T>
cv::Mat flipped(const GridSpec& s, const std::vector<T>& v, int type, const std::function<T(T)>& f) {
  cv::Mat img(s.height, s.width, type);
  for (int r = 0; r < s.height; ++r)
    for (int c = 0; c < s.width; ++c) img.at<T>(s.height - 1 - r, c) = f(v[static_cast<size_t>(r) * s.width + c]);
  return img;
}

void writeImage(const std::filesystem::path& path, const cv::Mat& img) {
  // cv::imwrite picks the codec from the extension, so the temporary keeps ".png" at the end.
  const std::string tmp = path.string() + ".tmp.png";
  if (!cv::imwrite(tmp, img)) throw std::runtime_error("cannot write " + tmp);
  std::string error;
  if (!ssma_config::commitTemporary(tmp, path.string(), &error)) throw std::runtime_error(error);
}

std::string npyHeader(int height, int width) {
  std::ostringstream h;
  h << "{'descr': '<f4', 'fortran_order': False, 'shape': (" << height << ", " << width << ", 3), }";
  std::string s = h.str();
  // Magic (6) + version (2) + length (2) + header + '\n' padded to a multiple of 64.
  while ((10 + s.size() + 1) % 64 != 0) s += ' ';
  s += '\n';
  std::string out("\x93NUMPY\x01\x00", 8);
  out += static_cast<char>(s.size() & 0xff);
  out += static_cast<char>((s.size() >> 8) & 0xff);
  return out + s;
}

}  // namespace

void saveClassGrid(const ClassGrid& g, const std::string& dir_name, const std::string& prefix) {
  const std::filesystem::path dir(dir_name);
  std::filesystem::create_directories(dir);
  const GridSpec& s = g.spec;
  std::vector<uint8_t> class_ids(g.classes.size());
  for (size_t i = 0; i < class_ids.size(); ++i)
    class_ids[i] = g.classes[i] < 0 ? 255 : static_cast<uint8_t>(g.classes[i]);
  const std::function<uint8_t(uint8_t)> same = [](uint8_t v) { return v; };
  writeImage(dir / (prefix + "_class.png"), flipped<uint8_t>(s, class_ids, CV_8UC1, same));
  const std::function<uint8_t(uint8_t)> mask = [](uint8_t v) { return static_cast<uint8_t>(v ? 255 : 0); };
  writeImage(dir / (prefix + "_explored.png"), flipped<uint8_t>(s, g.explored, CV_8UC1, mask));
  writeImage(dir / (prefix + "_sources.png"), flipped<uint8_t>(s, g.sources, CV_8UC1, same));
  cv::Mat color(s.height, s.width, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int r = 0; r < s.height; ++r) {
    for (int c = 0; c < s.width; ++c) {
      const int8_t v = g.classes[static_cast<size_t>(r) * s.width + c];
      cv::Vec3b bgr(0, 0, 0);  // same colours as the ground truth's terrain_class_color.png
      if (v == 0) bgr = {40, 40, 220};
      if (v == 1) bgr = {40, 210, 230};
      if (v == 2) bgr = {60, 180, 60};
      color.at<cv::Vec3b>(s.height - 1 - r, c) = bgr;
    }
  }
  writeImage(dir / (prefix + "_class_color.png"), color);
  const std::string npy = (dir / (prefix + "_probs.npy")).string();
  const auto write_npy = [&](std::ostream& out) {
    out << npyHeader(s.height, s.width);
    for (int r = s.height - 1; r >= 0; --r)
      out.write(reinterpret_cast<const char*>(&g.probabilities[static_cast<size_t>(r) * s.width * 3]),
                static_cast<std::streamsize>(sizeof(float) * 3 * s.width));
    return static_cast<bool>(out);
  };
  std::string error;
  if (!ssma_config::writeFileAtomically(npy, write_npy, &error)) throw std::runtime_error(error);
  const std::string yaml = (dir / (prefix + ".yaml")).string();
  const auto write_yaml = [&](std::ostream& out) {
    out << "# Mobility class grid of an SSMA map, frame 'map'. Image row 0 is the largest y (map_server\n"
        << "# layout, as the simulator's ground truth); cell (col, row) is centred at\n"
        << "# (origin_x + col * resolution, origin_y + (height - 1 - row) * resolution).\n";
    out.precision(10);
    out << "frame_id: map\nresolution: " << s.resolution << "\norigin_x: " << s.origin_x << "\norigin_y: " << s.origin_y
        << "\nwidth: " << s.width << "\nheight: " << s.height << "\n";
    out << "class_image: " << prefix << "_class.png\nexplored_image: " << prefix << "_explored.png\n"
        << "sources_image: " << prefix << "_sources.png\nprobabilities: " << prefix << "_probs.npy\n"
        << "classes: {0: low, 1: medium, 2: high, 255: unexplored}\n"
        << "sources: {1: visual, 2: proprioceptive, 3: both}\n";
    return static_cast<bool>(out);
  };
  if (!ssma_config::writeFileAtomically(yaml, write_yaml, &error)) throw std::runtime_error(error);
}

}  // namespace ssma_map
