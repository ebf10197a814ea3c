#include "common/rgbd_frame.h"

#include <string>

namespace paintbrush {
namespace {
std::string SizeText(const cv::Mat& m) {
  return std::to_string(m.cols) + "x" + std::to_string(m.rows);
}
}  // namespace

Status ValidateFrame(const RgbdFrame& frame) {
  if (Status s = ValidateCamera(frame.camera); !s.ok()) return s;
  const std::string camera_size =
      std::to_string(frame.camera.width) + "x" + std::to_string(frame.camera.height);
  if (frame.depth_m.type() != CV_32FC1 || frame.depth_m.cols != frame.camera.width ||
      frame.depth_m.rows != frame.camera.height) {
    return {StatusCode::kInvalidFrameSize,
            "depth is " + SizeText(frame.depth_m) + " but the intrinsics say " + camera_size};
  }
  if (!frame.colour_bgr.empty() &&
      (frame.colour_bgr.type() != CV_8UC3 || frame.colour_bgr.size() != frame.depth_m.size())) {
    return {StatusCode::kInvalidFrameSize,
            "colour is " + SizeText(frame.colour_bgr) + " but the intrinsics say " + camera_size};
  }
  return ValidateRigid(frame.T_W_C);
}

}  // namespace paintbrush
