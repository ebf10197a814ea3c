// The walk through the street world (client/sim/street_world.h): a person wearing the glasses
// walks a closed loop along one pavement, over a zebra crossing, back along the other pavement
// and over the other crossing, at 1.25–1.45 m/s, with head bob, sway and the head turning to look
// at facades, the road and the ground.
//
// Conventions: world frame W z up; rig frame H is the glasses' frame, centred between the two
// cameras, with camera axes (x right, y down, z forward). Poses are T_W_H.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>

namespace paintbrush::client::sim {

// Immutable after construction: thread safe.
class StreetWalk {
 public:
  static constexpr double kMeanSpeedMps = 1.35;
  static constexpr double kEyeHeightM = 1.62;  // above the ground under the walker

  explicit StreetWalk(uint32_t seed);

  // Rig pose at time t_s (any real value; smooth in t).
  Eigen::Isometry3d PoseAt(double t_s) const;
  // Where the walker's feet are at time t_s (on the pavement, road or crossing), and the heading
  // of the path there (radians about z, 0 = +x).
  Eigen::Vector3d FeetAt(double t_s, double* heading = nullptr) const;
  // Length of the loop (m) and arc length walked at time t_s (unwrapped).
  double LoopLengthM() const;
  double DistanceAt(double t_s) const;
  // Height of the ground (pavement top, road, kerb ramp) under the walkway at lateral y.
  static double GroundHeight(double y);

 private:
  // Point and heading at arc length s along the loop (s wraps).
  Eigen::Vector2d PathPoint(double s, double* heading) const;

  double s0_ = 0;  // arc length at t = 0
  double phase_[8] = {};
};

}  // namespace paintbrush::client::sim
