#include "client/stereo/laser_prior.h"

#include <Eigen/Dense>
#include <cmath>
#include <opencv2/imgproc.hpp>

namespace paintbrush::client::stereo {
namespace {

// Plane through three points; false when they are (nearly) collinear.
bool PlaneThrough(const LaserPoint& p0, const LaserPoint& p1, const LaserPoint& p2,
                  DisparityPlane* plane) {
  Eigen::Matrix3d A;
  A << p0.u, p0.v, 1, p1.u, p1.v, 1, p2.u, p2.v, 1;
  const double det = A.determinant();
  if (std::abs(det) < 1e-6) return false;
  const Eigen::Vector3d x = A.inverse() * Eigen::Vector3d(p0.disparity, p1.disparity, p2.disparity);
  *plane = {x[0], x[1], x[2]};
  return true;
}

}  // namespace

bool FitLaserPlane(const std::vector<LaserPoint>& all, const std::vector<int>& points,
                   const LaserPlaneFitOptions& options, DisparityPlane* plane) {
  const int n = static_cast<int>(points.size());
  if (n < 3) return false;
  cv::RNG rng(options.seed);
  DisparityPlane best;
  int best_inliers = -1;
  const int iterations = n == 3 ? 1 : options.ransac_iterations;
  for (int it = 0; it < iterations; ++it) {
    int i0 = 0, i1 = 1, i2 = 2;
    if (n > 3) {
      i0 = rng.uniform(0, n);
      i1 = rng.uniform(0, n);
      i2 = rng.uniform(0, n);
      if (i0 == i1 || i1 == i2 || i0 == i2) continue;
    }
    DisparityPlane candidate;
    if (!PlaneThrough(all[points[i0]], all[points[i1]], all[points[i2]], &candidate)) continue;
    int inliers = 0;
    for (const int k : points) {
      const LaserPoint& p = all[k];
      inliers += std::abs(candidate.At(p.u, p.v) - p.disparity) <= options.inlier_threshold_px;
    }
    if (inliers > best_inliers) {
      best_inliers = inliers;
      best = candidate;
    }
  }
  if (best_inliers < 3) return false;
  // Least squares on the inliers (centred for conditioning).
  double mu = 0, mv = 0;
  std::vector<int> inliers;
  for (const int k : points) {
    const LaserPoint& p = all[k];
    if (std::abs(best.At(p.u, p.v) - p.disparity) <= options.inlier_threshold_px) {
      inliers.push_back(k);
      mu += p.u;
      mv += p.v;
    }
  }
  mu /= inliers.size();
  mv /= inliers.size();
  // Normal equations in fixed-size matrices (centred coordinates keep them well conditioned).
  Eigen::Matrix3d AtA = Eigen::Matrix3d::Zero();
  Eigen::Vector3d Atd = Eigen::Vector3d::Zero();
  for (const int k : inliers) {
    const LaserPoint& p = all[k];
    const Eigen::Vector3d row(p.u - mu, p.v - mv, 1.0);
    AtA += row * row.transpose();
    Atd += row * static_cast<double>(p.disparity);
  }
  const Eigen::Vector3d x = AtA.ldlt().solve(Atd);
  if (!x.allFinite() || AtA.determinant() < 1e-9) {
    *plane = best;
    return true;
  }
  *plane = {x[0], x[1], x[2] - x[0] * mu - x[1] * mv};
  return true;
}

std::vector<int> PointsInsideLaserHull(const LaserPrior& laser,
                                       const std::vector<cv::Point2f>& pixels) {
  std::vector<int> inside;
  if (laser.points.size() < 3) return inside;
  std::vector<cv::Point2f> dots;
  dots.reserve(laser.points.size());
  for (const LaserPoint& p : laser.points) dots.emplace_back(p.u, p.v);
  std::vector<cv::Point2f> hull;
  cv::convexHull(dots, hull);
  if (hull.size() < 3 || std::abs(cv::contourArea(hull)) < 1e-3) return inside;
  const cv::Rect2f box = cv::boundingRect(hull);
  for (int i = 0; i < static_cast<int>(pixels.size()); ++i) {
    const cv::Point2f& p = pixels[i];
    if (p.x < box.x - 1 || p.y < box.y - 1 || p.x > box.x + box.width + 1 ||
        p.y > box.y + box.height + 1) {
      continue;
    }
    if (cv::pointPolygonTest(hull, p, false) >= 0) inside.push_back(i);
  }
  return inside;
}

}  // namespace paintbrush::client::stereo
