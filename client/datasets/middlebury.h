// Stereo pairs with ground-truth disparity from the Middlebury benchmark (2001 layout: two PNG
// views and an integer disparity image of the left view scaled by a constant), for testing and
// evaluating the stereo matcher on real images.
//
// Disparity convention: disparity_gt is CV_32FC1 in pixels on the left image's grid, so that the
// left pixel (x, y) shows the scene point seen at (x − d, y) in the right image. Unknown pixels
// (0 in the Middlebury files: occluded or not measured) are NaN, not 0, because disparity 0 is a
// valid value (a point at infinity) in other sources of StereoPair such as the simulator. Test
// with std::isfinite (or cv::checkRange / cv::patchNaNs) before using a value.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "common/status.h"

namespace paintbrush::client {

// A left/right image pair, optionally with ground truth. Plain value type (cv::Mat shares data
// on copy; clone() for an independent copy).
struct StereoPair {
  cv::Mat left, right;   // CV_8UC3 BGR, same size
  cv::Mat disparity_gt;  // CV_32FC1, size of left; NaN unknown; empty when there is no ground truth
  std::string name;      // "tsukuba", or the folder of the left image
};

// One of the Middlebury pairs shipped with the shared data.
struct MiddleburyPairFiles {
  std::string name;             // folder under stereo/middlebury
  std::string left, right, gt;  // file names in that folder
  double gt_scale = 1;          // disparity = value / gt_scale
};
// tsukuba (im3, im4, disp3 / 16) and venus (im2, im6, disp2 / 8).
const std::vector<MiddleburyPairFiles>& BuiltInMiddleburyPairs();

// Reads a pair and its ground truth: disparity = value / gt_scale, where 0 is unknown in an 8- or
// 16-bit image and non-finite values are unknown in a float image (PFM). Paths as
// given (resolve with DataPath first). NOT_FOUND naming a missing file; INVALID_ARGUMENT naming
// a file that cannot be decoded or a ground truth with more than one channel, or for gt_scale
// not positive and finite; INVALID_FRAME_SIZE naming the files whose sizes disagree.
// Thread safe.
Result<StereoPair> ReadMiddleburyPair(const std::string& left, const std::string& right,
                                      const std::string& gt, double gt_scale);

// A built-in pair by name, from `root` (default: DataPath("stereo/middlebury")).
// INVALID_ARGUMENT listing the known names for an unknown one; otherwise as above. Thread safe.
Result<StereoPair> ReadMiddlebury(const std::string& name, const std::string& root = "");

// Pixels of a disparity map whose value is known (finite). Thread safe.
int CountKnownDisparities(const cv::Mat& disparity);

}  // namespace paintbrush::client
