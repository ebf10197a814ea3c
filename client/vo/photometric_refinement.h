// Final pose refinement of the visual odometry, at full resolution, on small patches around the
// RANSAC inliers. Every patch pixel of the reference image carries its own depth, so its warp into
// the current image is the exact perspective warp of the surface seen there (no translation-only
// or affine patch model). Two terms, in one Gauss–Newton problem:
//  * photometric: grey level of the warped pixel against the reference (per-patch offset removed);
//  * depth: point-to-plane distance of the warped point to the current depth surface.
// Pixels near depth discontinuities are left out in both images (blur mixes two surfaces there,
// which move apart with the parallax). Why both terms: on point-sampled renders (aliased texture)
// and with any blur, the photometric optimum alone is biased along the optical axis when the
// camera moves along it (the blur is in pixels, so it is not the same on the surface when the
// scale changes); the depth term has no such bias and, weighted by the measured spread of its
// residuals, pins the motion where the surfaces constrain it while the photometric term holds the
// rest. With a Kinect's depth its spread is larger and it counts for less.
#pragma once

#include <Eigen/Geometry>
#include <vector>

#include <opencv2/core.hpp>

#include "common/geometry.h"

namespace paintbrush::client::vo {

struct PhotometricRefinementOptions {
  // Patches of (2·patch_radius + 1)² level-0 pixels around every anchor (every other one used).
  int patch_radius = 3;
  // At most this many anchors (the VisualOdometry takes the inliers evenly when there are more):
  // the cost grows with them, the accuracy hardly beyond a few dozen patches.
  int max_anchors = 64;
  // Gauss–Newton iterations per scale round (inverse compositional, Huber-weighted).
  int max_iterations = 4;
  // Residuals (grey levels, after removing each patch's mean) beyond this are down-weighted.
  double huber_grey = 6.0;
  // A pixel is used only where the depths around it agree within this fraction (reference: its
  // gradient is that of one surface; current: the warped point is not occluded nor disoccluded).
  double max_relative_depth_step = 0.03;
  // DepthEdgeMask() parameters of the frames: discontinuity threshold (1/m, above the depth noise
  // of a Kinect) and the margin around discontinuities (px, the blur's reach).
  double edge_inverse_depth_curvature = 0.02;
  int edge_margin_px = 3;
  // Fewer usable pixels than this: no refinement.
  int min_pixels = 200;
  // Catmull–Rom interpolation of the current image (else bilinear).
  bool bicubic = false;
  // Add the point-to-plane distance of the warped reference pixels to the current depth surface
  // (weighted by the measured spreads of both terms; see RefinePosePhotometric).
  bool use_depth = true;
  // Floor of the depth term's scale (relative distance): float depth and curved surfaces.
  double min_depth_sigma_relative = 2e-5;
  // The scales are re-measured at most this many times (each followed by Gauss–Newton steps).
  int scale_rounds = 2;
  // Stop when the update moves the scene by less than this (level-0 px, at the median depth).
  double converged_px = 5e-3;
};

// What RefinePosePhotometric() did.
struct PhotometricRefinementSummary {
  bool applied = false;  // T_C_R was changed
  int iterations = 0;
  int pixels = 0;            // pixels of the photometric term in the last iteration
  int geometric_pixels = 0;  // pixels of the depth term
  double initial_rms = 0;    // grey levels, patch means removed
  double final_rms = 0;
  // Standard deviations of the translation (m, reference frame of the step) and the rotation
  // (rad) if the final residuals were independent noise: σ² H⁻¹.
  Eigen::Vector3d translation_sigma_m = Eigen::Vector3d::Zero();
  Eigen::Vector3d rotation_sigma_rad = Eigen::Vector3d::Zero();
};

// CV_8UC1 mask (255) of the pixels within `radius_px` of a depth discontinuity or of an invalid
// depth (≤ 0 or non-finite): a blurred image mixes two surfaces there, which move apart with the
// parallax. A discontinuity is a second difference of inverse depth (1/m; zero on any plane) above
// `max_inverse_depth_curvature` along a row or a column. Thread safe.
cv::Mat DepthEdgeMask(const cv::Mat& depth_m, double max_inverse_depth_curvature, int radius_px);

// Refines T_C_R (reference to current camera) by minimising the photometric difference between
// the reference pixels around `anchors_R` (level-0 integer pixels in the reference image) and the
// current image at their warped positions. `grey_*` CV_32FC1 (smoothed) and `depth_*` CV_32FC1
// (metres along the axis, ≤ 0 or non-finite invalid), all of the camera's size; `edges_*` the
// DepthEdgeMask()s of the depths: pixels there (reference) or warped there (current) are not
// used. T_C_R is left as it is when too few pixels are usable or no step lowers the cost.
// Deterministic (the result does not depend on the number of threads). Thread safe (no state).
PhotometricRefinementSummary RefinePosePhotometric(const PinholeCamera& camera,
                                                   const cv::Mat& grey_R, const cv::Mat& depth_R,
                                                   const cv::Mat& edges_R, const cv::Mat& grey_C,
                                                   const cv::Mat& depth_C, const cv::Mat& edges_C,
                                                   const std::vector<cv::Point>& anchors_R,
                                                   const PhotometricRefinementOptions& options,
                                                   Eigen::Isometry3d* T_C_R);

}  // namespace paintbrush::client::vo
