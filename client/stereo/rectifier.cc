#include "client/stereo/rectifier.h"

#include <string>

#include <opencv2/imgproc.hpp>

namespace paintbrush::client::stereo {

Result<Rectifier> Rectifier::Create(const StereoRig& rig) {
  for (const cv::Mat* map : {&rig.map1x, &rig.map1y, &rig.map2x, &rig.map2y}) {
    if (map->empty() || map->size() != rig.image_size || map->type() != CV_32FC1) {
      return Status(StatusCode::kInvalidArgument,
                    "rectifier: the rig's rectification maps are missing or not CV_32FC1 of the "
                    "rig's image size (calibrate or load the rig first)");
    }
  }
  Rectifier rectifier(rig);
  cv::convertMaps(rig.map1x, rig.map1y, rectifier.left_map1_, rectifier.left_map2_, CV_16SC2);
  cv::convertMaps(rig.map2x, rig.map2y, rectifier.right_map1_, rectifier.right_map2_, CV_16SC2);
  return rectifier;
}

Result<RectifiedImages> Rectifier::Apply(const cv::Mat& raw_left, const cv::Mat& raw_right) const {
  if (raw_left.empty() || raw_right.empty()) {
    return Status(StatusCode::kInvalidArgument, "rectifier: empty image");
  }
  for (const cv::Mat* image : {&raw_left, &raw_right}) {
    if (image->size() != rig_.image_size) {
      return Status(StatusCode::kInvalidFrameSize,
                    "rectifier: image is " + std::to_string(image->cols) + "x" +
                        std::to_string(image->rows) + ", the rig was calibrated at " +
                        std::to_string(rig_.image_size.width) + "x" +
                        std::to_string(rig_.image_size.height));
    }
  }
  RectifiedImages out;
  cv::remap(raw_left, out.left, left_map1_, left_map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  cv::remap(raw_right, out.right, right_map1_, right_map2_, cv::INTER_LINEAR, cv::BORDER_CONSTANT);
  return out;
}

std::vector<cv::Point2f> Rectifier::Points(StereoSide side,
                                           const std::vector<cv::Point2f>& raw) const {
  return RectifyPoints(rig_, side, raw);
}

}  // namespace paintbrush::client::stereo
