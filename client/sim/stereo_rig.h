// The simulated glasses: a rectified stereo RGB pair, an IR image per camera in which the laser
// pointer's dot appears, and the per-frame ground truth (SimFrame). The laser dot is a Gaussian
// blob whose size falls with distance and whose brightness is noisy; the IR images also hold the
// world's bright distractors (sun, specular glints, glowing lamps) and sensor noise.
//
// Frames: rig frame H is centred between the cameras with camera axes (x right, y down,
// z forward). The left camera is T_H_L = (−b/2, 0, 0), the right T_H_R = (+b/2, 0, 0); both have
// the same intrinsics and orientation (rectified), so a point at depth z has disparity f·b / z.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <opencv2/core.hpp>

#include "client/sim/world.h"
#include "common/geometry.h"

namespace paintbrush::client::sim {

struct RigOptions {
  int width = 640;
  int height = 480;
  double focal_px = 500.0;  // principal point at the image centre
  double baseline_m = 0.22;
  // The laser pointer's exit in the rig frame: between the cameras, 3 cm above them.
  Eigen::Vector3d pointer_origin_H = Eigen::Vector3d(0.0, -0.03, 0.02);
  // Dot: σ = max(dot_sigma_min_px, dot_sigma_1m_px / z) and peak radiance
  // dot_peak · clamp(dot_range_m / z, dot_min_falloff, 1) · (1 + dot_peak_noise · n).
  double dot_sigma_1m_px = 4.0;
  double dot_sigma_min_px = 0.8;
  double dot_peak = 1.6;
  double dot_range_m = 3.0;
  double dot_min_falloff = 0.35;
  double dot_peak_noise = 0.1;
  // Standard deviation of the IR sensor noise, in grey levels.
  double ir_noise_grey = 2.0;

  // Sizes in 16–8192, focal length and baseline positive and finite, dot parameters positive.
  Status Validate() const;
  PinholeCamera Camera() const;
};

// Ground truth of the laser pointer in one frame.
struct LaserTruth {
  bool on = false;             // the helper presses the pointer (inside a stroke)
  bool hit = false;            // the beam hits a surface (not the sky); point_W etc. are valid
  int stroke = -1;             // index of the stroke, −1 between strokes
  uint16_t target_object = 0;  // WorldObject id the stroke paints (0: the ground ahead)
  Eigen::Vector3d origin_W = Eigen::Vector3d::Zero();
  Eigen::Vector3d point_W = Eigen::Vector3d::Zero();
  uint8_t class_id = 0;    // of the surface hit
  uint16_t object_id = 0;  // of the primitive hit (0: a primitive of no object, e.g. the road)
  // Per camera (0 left, 1 right): the projection of point_W (pixel-centre convention), and
  // whether the dot is drawn there (in the image and not occluded from that camera).
  Eigen::Vector2d pixel[2] = {Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()};
  bool visible[2] = {false, false};
};

// One frame of the rig with its ground truth. Value type; cv::Mat shares pixel buffers.
struct SimFrame {
  uint64_t index = 0;
  int64_t stamp_ns = 0;
  PinholeCamera camera;  // of both cameras
  double baseline_m = 0;
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();  // left camera
  cv::Mat left_bgr, right_bgr;                              // CV_8UC3
  cv::Mat ir_left, ir_right;                                // CV_8UC1
  cv::Mat depth_m;        // CV_32FC1, left camera, metres along the axis, 0 = sky
  cv::Mat right_depth_m;  // the same for the right camera (empty after replay)
  cv::Mat class_id;       // CV_8UC1, left camera
  cv::Mat hard_mask;      // CV_8UC1, HardMaskBit, left camera
  cv::Mat surface_id;     // CV_16UC1, left camera (empty after replay)
  LaserTruth laser;

  // The right camera's pose: T_W_C · (baseline, 0, 0).
  Eigen::Isometry3d T_W_R() const;
};

// Renders SimFrames of a world. Immutable after construction: thread safe.
class StereoRig {
 public:
  // `options` must be valid (RigOptions::Validate).
  StereoRig(const World* world, RigOptions options, uint32_t seed);

  const RigOptions& options() const { return options_; }
  PinholeCamera camera() const { return camera_; }
  // Camera poses of rig pose T_W_H.
  Eigen::Isometry3d LeftPose(const Eigen::Isometry3d& T_W_H) const;
  Eigen::Isometry3d RightPose(const Eigen::Isometry3d& T_W_H) const;
  Eigen::Vector3d PointerOrigin(const Eigen::Isometry3d& T_W_H) const;

  // The laser beam from the pointer towards aim_W (when `aim_W` is given): hit point, class and
  // pixels in both cameras. `laser` carries on/stroke/target in and the rest out.
  void TraceLaser(const Eigen::Isometry3d& T_W_H, const Eigen::Vector3d* aim_W,
                  LaserTruth* laser) const;
  // Everything of one frame at rig pose T_W_H with the given laser state (from TraceLaser).
  SimFrame Render(uint64_t index, int64_t stamp_ns, const Eigen::Isometry3d& T_W_H,
                  const LaserTruth& laser) const;

 private:
  // IR image of camera `cam` from its radiance, with the dot and sensor noise.
  cv::Mat IrImage(const cv::Mat& radiance, const LaserTruth& laser, int cam, double dot_depth,
                  uint64_t index) const;

  const World* world_;  // not owned
  const RigOptions options_;
  const PinholeCamera camera_;
  const uint32_t seed_;
};

}  // namespace paintbrush::client::sim
