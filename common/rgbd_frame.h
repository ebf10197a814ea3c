// The plain in-memory depth frame that sources produce and the map fuses.
#pragma once

#include <cstdint>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"

namespace paintbrush {

// One registered depth + colour frame with its pose. Value type; cv::Mat shares pixel buffers.
struct RgbdFrame {
  uint64_t frame_index = 0;
  int64_t stamp_ns = 0;
  PinholeCamera camera;
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  cv::Mat depth_m;     // CV_32FC1, metres along the optical axis; 0 or non-finite = invalid
  cv::Mat colour_bgr;  // CV_8UC3 of the same size, or empty
};

// Sizes of depth and colour agree with the camera; types are as documented; the pose is rigid.
Status ValidateFrame(const RgbdFrame& frame);

}  // namespace paintbrush
