// Depth from disparity for the frame the client sends: z = b·f / d on the left rectified
// camera, with a per-pixel confidence, packed into the RgbdFrame the map fuses (depth 0 where
// there is no trustworthy depth).
#pragma once

#include <opencv2/core.hpp>

#include "common/geometry.h"
#include "common/rgbd_frame.h"
#include "common/status.h"

namespace paintbrush::client::stereo {

struct DisparityDepthOptions {
  double min_disparity_px = 0.5;  // smaller disparities (too far, or invalid) give no depth
  double max_depth_m = 40;        // deeper points give no depth (0 = no limit)
  float min_confidence = 0;       // pixels below this confidence give no depth

  std::string Check() const;  // empty when usable
};

struct DepthImage {
  cv::Mat depth_m;     // CV_32FC1, metres along the optical axis, 0 = no depth
  cv::Mat confidence;  // CV_32FC1 in [0, 1], 0 where there is no depth
};

// Depth of every pixel of `disparity` (CV_32FC1, negative or non-finite = invalid) for a rig of
// focal length `fx_px` and baseline `baseline_m`. `confidence` is CV_32FC1 of the same size or
// empty (then 1 wherever there is depth). INVALID_ARGUMENT for bad options, a non-positive focal
// length or baseline, a wrong type; INVALID_FRAME_SIZE when the sizes differ. Thread safe.
Result<DepthImage> DepthFromDisparity(const cv::Mat& disparity, const cv::Mat& confidence,
                                      double fx_px, double baseline_m,
                                      const DisparityDepthOptions& options = {});

// The frame the client sends for one stereo pair: the depth image on the rectified left camera
// with its colour (CV_8UC3, may be empty), stamp and pose. Errors as ValidateFrame. Thread safe.
Result<RgbdFrame> StereoDepthFrame(const DepthImage& depth, const cv::Mat& left_bgr,
                                   const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                                   uint64_t frame_index, int64_t stamp_ns);

}  // namespace paintbrush::client::stereo
