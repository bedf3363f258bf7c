// In-process recording of sim_node's messages: every message it publishes (and every
// command it receives) goes into the bag as it is published, with its sim time as the
// bag's time, so the bag can lose nothing and holds the same bytes on any load. A
// `rosbag record` subscriber has no flow control: on a loaded machine it dropped seconds
// of messages (72.8 s of 600 s of odometry in one scenario run).
#pragma once

#include <ros/ros.h>
#include <rosbag/bag.h>

#include <algorithm>
#include <boost/make_shared.hpp>
#include <map>
#include <memory>
#include <string>

namespace ssma_sim {

class BagRecorder {
 public:
  /// Opens `path`.active for writing (LZ4 chunks when `lz4`); close() renames it to `path`,
  /// so a bag at `path` is always whole. Throws rosbag::BagException naming the file.
  BagRecorder(const std::string& path, bool lz4, std::string callerid);
  ~BagRecorder();

  /// Writes `msg` on `topic` at `time`; `latched` topics replay latched (rosbag play).
  template <class M>
  void write(const std::string& topic, const ros::Time& time, const M& msg, bool latched) {
    auto& h = headers_[topic];
    if (!h) {
      // What `rosbag record` stores from a subscriber's connection: readers need the type,
      // checksum and definition, `rosbag play` the latching flag.
      h = header(latched);
      (*h)["type"] = ros::message_traits::datatype<M>();
      (*h)["md5sum"] = ros::message_traits::md5sum<M>();
      (*h)["message_definition"] = ros::message_traits::definition<M>();
    }
    // A bag cannot hold time 0 (ros::TIME_MIN is 1 ns): what the sim publishes before its
    // first step goes in at 1 ns.
    bag_.write(topic, std::max(time, ros::TIME_MIN), msg, h);
  }
  /// Closes the bag and moves it to its final name.
  void close();
  const std::string& path() const { return path_; }

 private:
  boost::shared_ptr<ros::M_string> header(bool latched) const;

  rosbag::Bag bag_;
  std::string path_, active_, callerid_;
  std::map<std::string, boost::shared_ptr<ros::M_string>> headers_;
  bool open_ = false;
};

}  // namespace ssma_sim
