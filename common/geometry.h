// Geometry shared by client and server: pinhole cameras and rigid transforms.
// Frames are in names: T_W_C maps camera points to world points; points_C are in the camera frame.
#pragma once

#include <Eigen/Geometry>

#include "common/status.h"

namespace paintbrush {

// Pinhole intrinsics of a rectified image. Plain value type, thread-compatible.
struct PinholeCamera {
  int width = 0;
  int height = 0;
  double fx = 0, fy = 0, cx = 0, cy = 0;

  // Pixel (u, v) of a camera-frame point (z > 0 assumed).
  Eigen::Vector2d Project(const Eigen::Vector3d& point_C) const {
    return {fx * point_C.x() / point_C.z() + cx, fy * point_C.y() / point_C.z() + cy};
  }
  // Camera-frame point at pixel (u, v) and depth z along the optical axis.
  Eigen::Vector3d Unproject(double u, double v, double z) const {
    return {(u - cx) / fx * z, (v - cy) / fy * z, z};
  }
  bool operator==(const PinholeCamera&) const = default;
  // The same camera at another image size (the same field of view): focal lengths and principal
  // point scaled with the image, pixel centres kept.
  PinholeCamera Resized(int new_width, int new_height) const {
    const double sx = static_cast<double>(new_width) / width;
    const double sy = static_cast<double>(new_height) / height;
    return {new_width, new_height, fx * sx, fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5};
  }

  // Square pixels (fx = fy = focal_px) with the principal point at the image centre.
  static PinholeCamera Centred(int width, int height, double focal_px) {
    return {width, height, focal_px, focal_px, 0.5 * (width - 1), 0.5 * (height - 1)};
  }
};

// Sizes positive and bounded (≤ 8192), focal lengths positive and finite, principal point finite.
Status ValidateCamera(const PinholeCamera& camera);

// Finite values, rotation orthonormal within tolerance and right-handed.
Status ValidateRigid(const Eigen::Isometry3d& T, double tolerance = 1e-3);

// From the 12 row-major values of [R | t]; INVALID_POSE unless exactly 12 values and rigid.
Result<Eigen::Isometry3d> RigidFromRowMajor(const double* values, int count);
// The 12 row-major values of [R | t].
void RigidToRowMajor(const Eigen::Isometry3d& T, double out[12]);

}  // namespace paintbrush
