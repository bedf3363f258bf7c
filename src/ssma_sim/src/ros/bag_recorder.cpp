#include "bag_recorder.h"

#include <cstdio>
#include <filesystem>
#include <utility>

namespace ssma_sim {

BagRecorder::BagRecorder(const std::string& path, bool lz4, std::string callerid)
    : path_(path), active_(path + ".active"), callerid_(std::move(callerid)) {
  const std::filesystem::path p(path_);
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path());
  bag_.open(active_, rosbag::bagmode::Write);
  bag_.setCompression(lz4 ? rosbag::compression::LZ4 : rosbag::compression::Uncompressed);
  open_ = true;
}

BagRecorder::~BagRecorder() {
  // A node stopped by an exception still leaves an indexed bag under its .active name.
  if (open_) bag_.close();
}

boost::shared_ptr<ros::M_string> BagRecorder::header(bool latched) const {
  auto h = boost::make_shared<ros::M_string>();
  (*h)["callerid"] = callerid_;
  (*h)["latching"] = latched ? "1" : "0";
  return h;
}

void BagRecorder::close() {
  if (!open_) return;
  bag_.close();
  open_ = false;
  std::filesystem::rename(active_, path_);
}

}  // namespace ssma_sim
