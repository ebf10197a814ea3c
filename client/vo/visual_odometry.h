// Visual odometry in the manner of FOVIS (Huang et al., ISRR 2011): a grey image plus registered
// depth per frame gives the camera pose T_W_C. Per frame: Gaussian smoothing and a three-level
// pyramid (one octave per level); FAST corners with a per-level adaptive threshold, bucketed over
// a grid so that features spread over space and scale; an initial rotation from a photometric
// alignment of tiny images (small-motion prior that centres the search windows); 9×9 brightness-
// normalised patch descriptors matched by SAD within local windows with a mutual-consistency
// check; sub-pixel refinement of the matches; RANSAC on 3D–3D correspondences (both depths) with
// a 3D–2D reprojection inlier test; Gauss–Newton refinement of the reprojection error on the
// inliers, then a full-resolution photometric + point-to-plane alignment of patches around the
// inliers with per-pixel depth (photometric_refinement.h), which is far more accurate than the
// matched corners (a fraction of a pixel at best) wherever the depth is good. Motion is
// estimated against a keyframe, which is replaced only when too few of its features are still
// matched, so that drift does not grow while the view changes little.
//
// Lost state: when a frame cannot be registered (too few features or inliers) the estimate says
// `lost`, T_W_C stays at the last registered pose (no guess), and the next frames are matched
// against the keyframe again; after `reinit_after_lost_frames` such frames a frame with enough
// depth features becomes the new keyframe at the last registered pose (`reinitialised`).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "client/vo/photometric_refinement.h"
#include "common/geometry.h"
#include "common/status.h"

namespace paintbrush::client::vo {

struct VoOptions {
  // Standard deviation (level-0 px) of the Gaussian applied before the pyramid.
  double blur_sigma = 0.85;
  // Pyramid levels, one octave apart (FOVIS uses 3).
  int pyramid_levels = 3;
  // Bucketing: the image is split into bucket_cols × bucket_rows cells at every level and at
  // most max_features_per_bucket >> level strongest corners (at least 2) are kept per cell.
  int bucket_cols = 10;
  int bucket_rows = 8;
  int max_features_per_bucket = 12;
  // Adaptive FAST threshold: per level it moves towards giving target_raw_features >> (2·level)
  // raw corners per frame, within [fast_threshold_min, fast_threshold_max].
  int fast_threshold_initial = 20;
  int fast_threshold_min = 5;
  int fast_threshold_max = 80;
  int target_raw_features = 2000;
  // Search window radius (level-0 px) around the predicted position of a keyframe feature; at
  // level l the radius is max(search_radius_px / 2^l, 6).
  double search_radius_px = 40.0;
  // Largest mean absolute difference per descriptor element (the descriptor is scaled so that one
  // standard deviation of the patch is 32 levels).
  double max_descriptor_mad = 16.0;
  // Sub-pixel refinement (translation-only alignment of the keyframe's 9×9 patch): matches whose
  // aligned patches correlate less than this (normalised cross-correlation) are dropped.
  double min_patch_ncc = 0.9;
  // Depth range of usable features (m), and the largest relative depth spread in the 3×3
  // neighbourhood (larger: the corner is on a depth edge and is left without depth).
  double min_depth_m = 0.2;
  double max_depth_m = 40.0;
  double max_depth_spread = 0.03;
  // RANSAC hypotheses and the inlier reprojection threshold (level-0 px at level 0; doubled per
  // pyramid level of the feature).
  int ransac_iterations = 300;
  double inlier_reprojection_px = 1.5;
  // Gauss–Newton iterations of the reprojection refinement on the inliers.
  int refine_iterations = 8;
  // Then a direct alignment (grey levels and point-to-plane depth) of full-resolution patches
  // around the inliers, with the per-pixel depth of both frames (photometric_refinement.h):
  // accurate where the matched corners are not (aliased texture, patches across depth edges).
  bool photometric_refinement = true;
  PhotometricRefinementOptions photometric;
  // Fewer inliers than this: the frame is not registered (lost).
  int min_inliers = 20;
  // Registered with fewer inliers than this: the frame becomes the new keyframe.
  int keyframe_min_inliers = 120;
  // Photometric initial rotation on images of (width >> rotation_image_shift) before matching.
  bool estimate_initial_rotation = true;
  int rotation_image_shift = 3;
  // Lost frames in a row before a frame is accepted as a new keyframe at the last pose.
  int reinit_after_lost_frames = 2;

  // INVALID_ARGUMENT naming the first bad field.
  Status Validate() const;
};

// One tracked frame (pyramid, features, lookup grids); defined in visual_odometry.cc.
struct VoFrame;

// What Track() says about one frame.
struct VoEstimate {
  int64_t stamp_ns = 0;
  // Camera-to-world pose; the last registered pose when `lost`.
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  // Motion since the previous Track() call (identity when lost).
  Eigen::Isometry3d T_prev_C = Eigen::Isometry3d::Identity();
  bool lost = false;               // this frame could not be registered
  bool reinitialised = false;      // a new keyframe was started at the last pose after a loss
  bool keyframe = false;           // this frame is now the keyframe
  int features = 0;                // corners kept after bucketing (all levels)
  int matches = 0;                 // mutually consistent matches with the keyframe
  int inliers = 0;                 // RANSAC inliers after refinement
  double reprojection_rms_px = 0;  // over the inliers, level-0 px
  // In [0, 1]: inlier fraction × min(1, inliers / keyframe_min_inliers); 0 when lost.
  double quality = 0;
};

// NOT thread safe (one instance per camera stream); runs ParallelFor internally.
class VisualOdometry {
 public:
  // INVALID_ARGUMENT for invalid options or camera.
  static Result<std::unique_ptr<VisualOdometry>> Create(const PinholeCamera& camera,
                                                        const VoOptions& options = {});
  ~VisualOdometry();
  VisualOdometry(const VisualOdometry&) = delete;
  VisualOdometry& operator=(const VisualOdometry&) = delete;

  // Registers one frame: `grey` CV_8UC1 and `depth_m` CV_32FC1 (metres along the axis, 0 or
  // non-finite invalid) of the camera's size. INVALID_ARGUMENT for wrong types or sizes, or a
  // stamp not after the previous one; an unregistrable frame is not an error (estimate.lost).
  // NOT thread safe.
  Result<VoEstimate> Track(const cv::Mat& grey, const cv::Mat& depth_m, int64_t stamp_ns);

  // Forgets all frames; the next frame becomes the keyframe at T_W_C. NOT thread safe.
  void Reset(const Eigen::Isometry3d& T_W_C = Eigen::Isometry3d::Identity());

  const VoOptions& options() const { return options_; }
  const PinholeCamera& camera() const { return camera_; }

 private:
  VisualOdometry(const PinholeCamera& camera, const VoOptions& options);

  // INVALID_ARGUMENT / INVALID_FRAME_SIZE for images or a stamp that Track() does not take.
  Status CheckInput(const cv::Mat& grey, const cv::Mat& depth_m, int64_t stamp_ns) const;
  // Smoothed pyramid, bucketed features with descriptors and depth, and their lookup grids;
  // adapts the FAST thresholds.
  std::shared_ptr<VoFrame> BuildFrame(const cv::Mat& grey, const cv::Mat& depth_m);
  // The first frame becomes the keyframe when it has enough features with depth.
  void StartTracking(const std::shared_ptr<VoFrame>& frame, VoEstimate* estimate);
  // Pose of `frame` in the keyframe (T_K_C) from the motion prior: against the keyframe, else
  // against the previous frame, which then becomes the keyframe. False when not registered.
  bool RegisterFrame(const std::shared_ptr<VoFrame>& frame, Eigen::Isometry3d* T_K_C,
                     VoEstimate* estimate);
  // Pose of `current` relative to `reference` (T_R_C) from a prior, with the search windows
  // scaled by `radius_scale`: matching, sub-pixel refinement, RANSAC, Gauss–Newton on the
  // reprojection error, photometric refinement. False when not registered. Fills matches,
  // inliers, quality.
  bool Register(const VoFrame& reference, const VoFrame& current,
                const Eigen::Isometry3d& prior_R_C, double radius_scale, Eigen::Isometry3d* T_R_C,
                VoEstimate* estimate) const;
  // Rotation R_prev_cur from the tiny images (identity when it does not improve the residual).
  Eigen::Matrix3d InitialRotation(const VoFrame& previous, const VoFrame& current) const;
  // A registered frame: the new pose and velocity; a new keyframe when too few inliers remain.
  void AcceptPose(const std::shared_ptr<VoFrame>& frame, const Eigen::Isometry3d& T_K_C,
                  VoEstimate* estimate);
  // An unregistered frame: the last pose holds; after reinit_after_lost_frames such frames a
  // frame with enough depth features becomes the keyframe at that pose.
  void HoldLostPose(const std::shared_ptr<VoFrame>& frame, VoEstimate* estimate);

  const PinholeCamera camera_;
  const VoOptions options_;
  int fast_threshold_[8] = {};
  std::shared_ptr<VoFrame> keyframe_, previous_;
  Eigen::Isometry3d T_W_K_ = Eigen::Isometry3d::Identity();     // keyframe pose
  Eigen::Isometry3d T_K_prev_ = Eigen::Isometry3d::Identity();  // previous frame in keyframe
  Eigen::Isometry3d T_W_prev_ = Eigen::Isometry3d::Identity();  // last registered pose
  Eigen::Isometry3d velocity_ = Eigen::Isometry3d::Identity();  // T_prev_cur of the last step
  Eigen::Isometry3d start_pose_ = Eigen::Isometry3d::Identity();
  int64_t last_stamp_ns_ = 0;
  bool has_stamp_ = false;
  bool previous_registered_ = false;
  int lost_in_row_ = 0;
};

}  // namespace paintbrush::client::vo
