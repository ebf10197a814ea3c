// The laser pointer as a stereo prior (paper: "Disparity correction"): tracked laser dots with
// their disparities become support points, every ordinary support point inside their convex hull
// is dropped (matches on homogeneous surfaces are often wrong), and each connected group of
// all-laser triangles shares one plane fitted to its laser points (RANSAC + least squares), which
// regularises the noisy dots on planar surfaces.
#pragma once

#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace paintbrush::client::stereo {

// One tracked laser dot on the rectified left image.
struct LaserPoint {
  float u = 0, v = 0;   // left pixel (pixel-centre convention, as the rectified images)
  float disparity = 0;  // u_left − u_right, pixels
};

// The laser points of one frame. Plain value type.
struct LaserPrior {
  std::vector<LaserPoint> points;
};

// A disparity plane d(u, v) = a·u + b·v + c on the left image.
struct DisparityPlane {
  double a = 0, b = 0, c = 0;
  double At(double u, double v) const { return a * u + b * v + c; }
};

struct LaserPlaneFitOptions {
  int ransac_iterations = 200;       // minimal samples tried (deterministic sequence)
  double inlier_threshold_px = 1.0;  // |d − plane| of an inlier
  uint32_t seed = 7;                 // of the sample sequence, so that results are repeatable
};

// Plane through `points` (indices into `all`), RANSAC on three-point samples and a least-squares
// refit on the inliers of the best sample. False when fewer than three points or all samples are
// degenerate (collinear). Thread safe.
bool FitLaserPlane(const std::vector<LaserPoint>& all, const std::vector<int>& points,
                   const LaserPlaneFitOptions& options, DisparityPlane* plane);

// Indices of `pixels` strictly inside or on the convex hull of the laser points; empty with
// fewer than three non-collinear laser points. Thread safe.
std::vector<int> PointsInsideLaserHull(const LaserPrior& laser,
                                       const std::vector<cv::Point2f>& pixels);

}  // namespace paintbrush::client::stereo
