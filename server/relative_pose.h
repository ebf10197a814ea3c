// Relative pose between a pose-only member's odometry and the shared map: a keyframe of the
// member's glasses (sparse stereo points with their grey values) is registered against the map's
// raycast at the predicted pose (projective point-to-plane ICP with a photometric term on the
// points' grey, coarse to fine), verified (enough inliers, a small residual, appearance that
// agrees with the map, a correction the drift since the previous estimate can explain), and
// applied smoothly (bounded steps between consecutive views).
// Plain types only; the raycast comes from TsdfMap.
#pragma once

#include <span>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"

namespace paintbrush::server {

// One keyframe point: a stereo point in the camera frame and its grey value (0..255).
struct KeyframePoint {
  Eigen::Vector3f p_C;
  float grey = 0;
};

struct RegistrationOptions {
  int iterations = 24;
  // Point-to-map distances beyond this (first iteration; shrinking to inlier_m over the
  // iterations) are not matched.
  double max_distance_m = 0.4;
  double inlier_m = 0.05;  // a point within this of the map's plane is an inlier
  // The photometric term: each matched point's grey against the map's at its projection (an
  // affine brightness change allowed), coarse to fine over the map's grey smoothed by each of
  // these (pixels of a 320-pixel-wide image, scaled with the width; the iterations are shared
  // out among them). It holds what the geometry leaves free: along a street, ground and facades
  // do not fix how far along it the keyframe is. The registration runs with and without it and
  // keeps the end with more inliers times grey NCC. Empty: geometry alone.
  std::vector<double> grey_blur_px = {6, 3, 1.5, 0.7};
  double geometry_sigma_m = 0.01;  // residual scales that weigh the two terms
  double grey_sigma = 8;
  // The raycast's colours carry its Lambertian shade (0.25 + 0.75 |cos| of the normal and the
  // viewing ray, as the raycaster renders them); the grey compared is the colour without it.
  bool map_colour_shaded = false;
};

// What registering one keyframe found.
struct Registration {
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();  // the keyframe's pose in the map
  int points = 0;                                           // keyframe points with depth
  int inliers = 0;       // within inlier_m of the map's surface at the estimate
  double rms_m = 0;      // point-to-plane residual of the inliers
  double grey_ncc = -1;  // normalised cross-correlation of the inliers' grey with the map's
};

// Registers `points` against the map's raycast (depth and shaded colour) rendered at
// `T_W_C_predicted` with `camera`. Thread safe (pure).
Registration RegisterKeyframe(const cv::Mat& map_depth_m, const cv::Mat& map_bgr,
                              const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C_predicted,
                              std::span<const KeyframePoint> points,
                              const RegistrationOptions& options = {});

struct VerifyOptions {
  int min_inliers = 150;
  double min_inlier_share = 0.5;  // of the points with depth
  double max_rms_m = 0.03;
  double min_grey_ncc = 0.25;  // the map's colours are shaded, the glasses' grey is not
  // The correction from the predicted pose (the previous estimate carried by the odometry) that
  // drift can explain; more is not believed.
  double max_correction_m = 0.3;
  double max_correction_deg = 5.0;
};

// How far odometry drifts: the correction it can explain grows with the distance walked since
// the last accepted estimate (stereo odometry drifts by a share of the distance, not by a fixed
// amount; a bound that does not grow rejects every right estimate once the member has walked far).
struct DriftModel {
  double share_of_distance = 0.15;  // metres of drift per metre walked
  double deg_per_m = 1.0;           // degrees of drift per metre walked
};

// `base` with its correction bounds widened for `walked_m` metres since the last accepted
// estimate (0 before the first). Thread safe (pure).
VerifyOptions BoundsAfterWalking(double walked_m, const VerifyOptions& base = {},
                                 const DriftModel& drift = {});

struct Verdict {
  bool accepted = false;
  std::string reason;  // why not, or what was accepted
  double correction_m = 0, correction_deg = 0;
};

// Accepts or rejects a registration against its predicted pose. Thread safe (pure).
Verdict VerifyRegistration(const Registration& registration,
                           const Eigen::Isometry3d& T_W_C_predicted,
                           const VerifyOptions& options = {});

// Translation (metres) and rotation angle (degrees) between two poses.
double TranslationBetween(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);
double DegreesBetween(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b);

// `from` moved towards `to` by at most max_m and max_deg (interpolated together), so that a
// correction reaches the views in steps no one notices as a jump.
Eigen::Isometry3d StepTowards(const Eigen::Isometry3d& from, const Eigen::Isometry3d& to,
                              double max_m, double max_deg);

}  // namespace paintbrush::server
