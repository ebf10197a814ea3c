// Rectification of raw stereo pairs (and of laser dots found in the raw images) with a
// calibrated rig (client/datasets/stereo_calibration.h), so that the matcher sees row-aligned
// images. The maps are converted once to OpenCV's fixed-point form, which remaps about twice as
// fast.
#pragma once

#include <vector>

#include <opencv2/core.hpp>

#include "client/datasets/stereo_calibration.h"
#include "common/status.h"

namespace paintbrush::client::stereo {

// Immutable after construction: thread safe.
class Rectifier {
 public:
  // INVALID_ARGUMENT when the rig has no maps or maps of another size than rig.image_size.
  static Result<Rectifier> Create(const StereoRig& rig);

  // Both raw images remapped (bilinear, black outside). INVALID_ARGUMENT for an empty image,
  // INVALID_FRAME_SIZE for a size other than the rig's.
  Result<RectifiedImages> Apply(const cv::Mat& raw_left, const cv::Mat& raw_right) const;
  // Raw pixels of one camera to rectified pixels (e.g. the tracked laser dot).
  std::vector<cv::Point2f> Points(StereoSide side, const std::vector<cv::Point2f>& raw) const;

  const StereoRig& rig() const { return rig_; }

 private:
  explicit Rectifier(const StereoRig& rig) : rig_(rig) {}
  StereoRig rig_;
  cv::Mat left_map1_, left_map2_, right_map1_, right_map2_;  // CV_16SC2 + CV_16UC1
};

}  // namespace paintbrush::client::stereo
