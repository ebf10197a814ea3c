// Small helpers for the files that build worlds (street_world.cc, office_world.cc): rotations
// about the world's axes, scaled colours and materials in one expression. Header only.
#pragma once

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "client/sim/world.h"

namespace paintbrush::client::sim {

inline Eigen::Matrix3d RotationZ(double yaw) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}
inline Eigen::Matrix3d RotationY(double angle) {
  return Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

inline cv::Vec3b Scaled(const cv::Vec3b& c, double f) {
  return {cv::saturate_cast<uchar>(c[0] * f), cv::saturate_cast<uchar>(c[1] * f),
          cv::saturate_cast<uchar>(c[2] * f)};
}

// A material of `pattern` blending `base` and `accent` at `scale_m` (other fields default).
inline Material MakeMaterial(Pattern pattern, cv::Vec3b base, cv::Vec3b accent, float scale_m) {
  Material m;
  m.pattern = pattern;
  m.base_bgr = base;
  m.accent_bgr = accent;
  m.scale_m = scale_m;
  return m;
}

// A primitive of `shape` at `centre` (world frame) with `half` extents and rotation `R`.
inline Primitive MakePrimitive(Shape shape, const Eigen::Vector3d& centre,
                               const Eigen::Vector3d& half, const Eigen::Matrix3d& R,
                               uint8_t class_id, uint16_t object, uint16_t material) {
  Primitive p;
  p.shape = shape;
  p.centre_W = centre;
  p.half_extents = half;
  p.R_W_P = R;
  p.class_id = class_id;
  p.object_id = object;
  p.material = material;
  return p;
}

}  // namespace paintbrush::client::sim
