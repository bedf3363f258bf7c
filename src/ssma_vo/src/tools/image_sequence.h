// Image folders of the offline tools: the KITTI odometry layout and the TUM RGB-D layout,
// their frames, and the camera mount a simulator export writes beside them. ROS-free.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <stdexcept>
#include <string>
#include <vector>

namespace ssma_vo {

/// A missing or malformed input (folder, list, image); what() names it. vo_run exits 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The frames of one image folder, in order.
struct ImageSequence {
  std::string layout;               //!< "kitti" or "tum"
  std::string image_dir;            //!< DIR/image_0, DIR/image_2 or DIR/rgb
  int camera = 0;                   //!< KITTI: the calib.txt line (P0 for image_0/, P2 for image_2/)
  std::vector<std::string> images;  //!< paths
  std::vector<double> stamps;       //!< s, one per image, increasing
};

/// Reads `dir`: KITTI (image_0/ or image_2/ with NNNNNN.png, times.txt with one stamp per
/// image) or TUM (rgb.txt: `stamp rgb/NAME.png` lines, `#` comments). Throws InputError.
ImageSequence openImageSequence(const std::string& dir);

/// Wheel speeds (m/s) at `stamps` from DIR/wheel_speed.txt (`stamp speed` lines, as
/// `ssma vo-export` writes them), interpolated; NaN outside its span. Empty when the file is
/// absent; throws InputError naming the line when it is malformed.
std::vector<double> readWheelSpeeds(const std::string& dir, const std::vector<double>& stamps);

/// Mean gyro rates (rad/s, base_link) between each frame's stamp and the one before from
/// DIR/imu.txt (`stamp wx wy wz` lines, as `ssma vo-export` writes them); NaN for the first
/// frame and where no sample falls between. Empty when the file is absent; throws InputError
/// naming the line when it is malformed.
std::vector<Eigen::Vector3d> readGyroRates(const std::string& dir, const std::vector<double>& stamps);

/// One frame as CV_8UC1, or CV_8UC3 in OpenCV's BGR order (`*bgr` true); a 4-channel image
/// loses its alpha. Throws InputError naming the file when it is unreadable or not 8-bit.
cv::Mat readFrame(const std::string& path, bool* bgr);

/// base_to_camera of a simulator export's camera.yaml (`base_to_camera: {translation:
/// [x, y, z], rotation: [qx, qy, qz, qw]}`). False when the file has no such key; throws
/// InputError when it is malformed.
bool readCameraMount(const std::string& path, Eigen::Isometry3d* base_to_camera);

/// camera_optical_frame (z forward, x right, y down) in a base frame (x forward, y left,
/// z up) on the ground below the camera: `height` m above it, pitched down `pitch_deg`.
Eigen::Isometry3d pitchedCameraMount(double height, double pitch_deg);

}  // namespace ssma_vo
