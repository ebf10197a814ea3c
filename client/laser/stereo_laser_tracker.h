// The laser pointer in 3D: one DotTracker per IR camera, a pair check against the epipolar
// constraint (a pair that violates it, or triangulates outside the depth range, is rejected; the
// dot is then re-detected jointly: dot-like blobs near each tracker's prediction and along the
// epipolar bands of the other camera's blobs, the consistent pair nearest the predictions; none:
// no point this frame and both trackers re-detect),
// linear triangulation of the pair (Hartley & Zisserman §12.2, inhomogeneous form) and the point mapped to the
// world with the visual-odometry pose of the left camera.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>

#include <opencv2/core.hpp>

#include "client/laser/dot_tracker.h"
#include "common/geometry.h"
#include "common/status.h"

namespace paintbrush::client::laser {

struct StereoLaserOptions {
  DotTrackerOptions tracker;
  // Largest distance (px) of the right dot from the epipolar line of the left one (and back).
  double max_epipolar_px = 1.5;
  // Triangulated depth range (m) in the left camera; outside it the pair is rejected too.
  double min_depth_m = 0.3;
  double max_depth_m = 80.0;

  Status Validate() const;  // INVALID_ARGUMENT naming the first bad field
};

// A stereo camera pair: intrinsics of each camera and the right camera's pose in the left one.
struct StereoGeometry {
  PinholeCamera left, right;
  Eigen::Isometry3d T_L_R = Eigen::Isometry3d::Identity();

  // A rectified pair with the right camera `baseline_m` along +x of the left one.
  static StereoGeometry Rectified(const PinholeCamera& camera, double baseline_m);
};

// Distance (px) of `right_px` from the epipolar line of `left_px`, averaged with the reverse.
double EpipolarDistancePx(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                          const Eigen::Vector2d& right_px);
// Linear (least-squares, inhomogeneous) triangulation of a pair: the point in the left camera.
Eigen::Vector3d TriangulateLinear(const StereoGeometry& geometry, const Eigen::Vector2d& left_px,
                                  const Eigen::Vector2d& right_px);

struct LaserMeasurement {
  int64_t stamp_ns = 0;
  DotObservation left, right;
  bool has_point = false;           // a consistent pair was triangulated
  bool epipolar_rejected = false;   // both cameras saw a dot but the pair was rejected
  double epipolar_px = 0;
  Eigen::Vector3d point_C = Eigen::Vector3d::Zero();  // left camera frame
  Eigen::Vector3d point_W = Eigen::Vector3d::Zero();  // T_W_C · point_C
};

// NOT thread safe.
class StereoLaserTracker {
 public:
  // INVALID_ARGUMENT for invalid options or cameras.
  static Result<StereoLaserTracker> Create(const StereoGeometry& geometry,
                                           const StereoLaserOptions& options = {});

  // One IR pair (CV_8UC1 each, the cameras' sizes) with the left camera's pose from VO.
  LaserMeasurement Track(const cv::Mat& ir_left, const cv::Mat& ir_right,
                         const Eigen::Isometry3d& T_W_C, int64_t stamp_ns);
  void Reset();

  const StereoGeometry& geometry() const { return geometry_; }

 private:
  StereoLaserTracker(const StereoGeometry& geometry, const StereoLaserOptions& options);
  // The pair satisfies the epipolar constraint and triangulates within the depth range.
  bool Consistent(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                  Eigen::Vector3d* point_C, double* epipolar_px) const;
  // Where the dot of `px` (left when into_right, else right) can be in the other image.
  cv::Rect EpipolarBand(bool into_right, const Eigen::Vector2d& px) const;

  StereoGeometry geometry_;
  StereoLaserOptions options_;
  DotTracker left_, right_;
};

}  // namespace paintbrush::client::laser
