// Stereo rig calibration from chessboard image pairs, rectification of image pairs (and points)
// with the result, and the rig's calibration file.
//
// Conventions:
// - Camera 1 is the left camera, camera 2 the right one. R, T map left-camera points to
//   right-camera points: X_2 = R·X_1 + T (OpenCV's stereoCalibrate), in the units of the square
//   size (metres if the square size is given in metres).
// - Rectification uses CALIB_ZERO_DISPARITY: both rectified views share fx, fy, cx, cy
//   (`rectified`), the right view is translated by `baseline` along the rectified x axis, and a
//   point at depth Z has disparity x_left − x_right = fx·baseline / Z.
// - Every cv::Mat of a StereoRig is CV_64F except the maps (CV_32FC1, for cv::remap).
// - Calibration file: OpenCV FileStorage YAML (the format OpenCV's own calibration tools write,
//   readable from Python and C++ without our protos), with "format: paintbrush.stereo_rig" and
//   "version: 1"; the maps are not stored but rebuilt on load, bit for bit.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <utility>
#include <vector>

#include "common/geometry.h"
#include "common/status.h"

namespace paintbrush::client {

struct StereoCalibrationOptions {
  // Fewer pairs with the board found in both images than this is an error.
  int min_pairs = 3;
  // stereoRectify's alpha: 0 crops the rectified images to valid pixels only, 1 keeps every
  // source pixel (with black borders), in between scales.
  double rectify_alpha = 0;
  // cornerSubPix half window in pixels (the search window is 2·w + 1 wide); 0: a third of the
  // smallest corner spacing found, within 2..11, so that the window never reaches a
  // neighbouring corner (OpenCV's sample uses 11, which on its own small squares reaches the
  // neighbours and leaves rectified rows pixels apart).
  int subpixel_half_window = 0;

  // Empty when the options are usable, else what is wrong.
  std::string Check() const;
};

// What a calibration did, for logs and for deciding whether to trust it.
struct StereoCalibrationSummary {
  int pairs_given = 0;
  int pairs_used = 0;
  int pairs_skipped = 0;             // board not found in one or both images
  std::vector<std::string> skipped;  // "left03.jpg + right03.jpg: no 9x6 board in the right image"
  double rms_left_px = 0;            // calibrateCamera RMS reprojection error, left camera alone
  double rms_right_px = 0;           // … right camera alone
  double rms_stereo_px = 0;          // stereoCalibrate RMS over both cameras
};

// A calibrated, rectified stereo rig. Plain value type (copies share the matrices' data; clone
// for an independent copy). Thread-compatible: const use from several threads is safe.
struct StereoRig {
  cv::Size image_size;        // of the raw and of the rectified images
  cv::Mat K1, D1, K2, D2;     // intrinsics (3×3) and distortion (1×N, OpenCV order) per camera
  cv::Mat R, T, E, F;         // X_2 = R·X_1 + T; essential and fundamental matrices
  cv::Mat R1, R2, P1, P2, Q;  // stereoRectify: rectifying rotations, projections, disparity → 3D
  cv::Rect valid_roi1, valid_roi2;     // valid pixels of the rectified left and right images
  PinholeCamera rectified;             // both rectified views
  double baseline = 0;                 // right camera centre at +baseline along rectified x
  cv::Mat map1x, map1y, map2x, map2y;  // rectified pixel → raw pixel, for cv::remap
  StereoCalibrationSummary summary;
};

enum class StereoSide { kLeft, kRight };

// The (left, right) image pairs of an OpenCV image list file (stereo_calib.xml: <imagelist> with
// left and right names alternating), resolved against the list's folder. NOT_FOUND for a missing
// file; INVALID_ARGUMENT naming the file when it cannot be parsed, holds no <imagelist> or an odd
// number of names. Thread safe.
Result<std::vector<std::pair<std::string, std::string>>> ReadStereoImageList(
    const std::string& path);

// Chessboard inner corners of a grey (or colour) image, refined to subpixel, in OpenCV's order
// (row by row); empty when the board is not found. `board` is the number of inner corners per
// row and per column (9×6 for the OpenCV sample); `subpixel_half_window` as in the options.
// Thread safe.
std::vector<cv::Point2f> FindChessboardCorners(const cv::Mat& image, cv::Size board,
                                               int subpixel_half_window = 0);

// Detects the board in every (left, right) pair, calibrates each camera, then the pair, then
// rectifies. Pairs without the board in both images are skipped and listed in the summary.
// NOT_FOUND naming a missing image; INVALID_ARGUMENT naming an image that cannot be decoded, for
// bad options, a board under 2×2 or a square size not positive, fewer usable pairs than
// options.min_pairs, or a rig that is not horizontal left–right; INVALID_FRAME_SIZE naming an
// image whose size differs from the first; INTERNAL when OpenCV fails. Takes a few seconds.
// Thread safe.
Result<StereoRig> CalibrateStereo(const std::vector<std::pair<std::string, std::string>>& pairs,
                                  cv::Size board, double square,
                                  const StereoCalibrationOptions& options = {});

// Both raw images remapped to the rectified views (bilinear). INVALID_FRAME_SIZE when an image
// is not rig.image_size; INVALID_ARGUMENT for an empty image. Thread safe.
struct RectifiedImages {
  cv::Mat left, right;
};
Result<RectifiedImages> Rectify(const StereoRig& rig, const cv::Mat& left, const cv::Mat& right);

// Raw pixel positions of one camera to their rectified positions (undistortPoints with R1/P1 or
// R2/P2), e.g. for a laser dot found in the raw image. Thread safe.
std::vector<cv::Point2f> RectifyPoints(const StereoRig& rig, StereoSide side,
                                       const std::vector<cv::Point2f>& raw_points);

// Writes the calibration (not the maps) to `path` as YAML, atomically (temp file + rename).
// UNAVAILABLE naming the path when it cannot be written. Thread safe.
Status SaveStereoRig(const StereoRig& rig, const std::string& path);
// Reads a file written by SaveStereoRig and rebuilds the maps. NOT_FOUND for a missing file;
// INVALID_ARGUMENT naming the file and the field for anything missing, misshapen or not finite.
// Thread safe.
Result<StereoRig> LoadStereoRig(const std::string& path);

}  // namespace paintbrush::client
