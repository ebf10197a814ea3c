#include "common/geometry.h"

#include <cmath>
#include <string>

namespace paintbrush {

Status ValidateCamera(const PinholeCamera& c) {
  constexpr int kMaxSide = 8192;
  if (c.width <= 0 || c.height <= 0 || c.width > kMaxSide || c.height > kMaxSide) {
    return {StatusCode::kInvalidFrameSize, "image size " + std::to_string(c.width) + "x" +
                                               std::to_string(c.height) + " is outside 1.." +
                                               std::to_string(kMaxSide)};
  }
  if (!(std::isfinite(c.fx) && std::isfinite(c.fy) && c.fx > 0 && c.fy > 0 && std::isfinite(c.cx) &&
        std::isfinite(c.cy))) {
    return {StatusCode::kInvalidFrameSize,
            "intrinsics must be finite with positive focal lengths (fx=" + std::to_string(c.fx) +
                ", fy=" + std::to_string(c.fy) + ")"};
  }
  return Status::Ok();
}

Status ValidateRigid(const Eigen::Isometry3d& T, double tolerance) {
  if (!T.matrix().allFinite()) return {StatusCode::kInvalidPose, "pose has NaN or infinite values"};
  const Eigen::Matrix3d R = T.linear();
  const double orthonormal_error = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
  if (orthonormal_error > tolerance) {
    return {StatusCode::kInvalidPose, "rotation is not orthonormal (|R^T R - I| = " +
                                          std::to_string(orthonormal_error) + ")"};
  }
  if (R.determinant() < 0) return {StatusCode::kInvalidPose, "rotation is a reflection (det < 0)"};
  return Status::Ok();
}

Result<Eigen::Isometry3d> RigidFromRowMajor(const double* values, int count) {
  if (count != 12) {
    return Status(StatusCode::kInvalidPose,
                  "pose needs 12 values (row-major [R|t]), got " + std::to_string(count));
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) T.matrix()(r, c) = values[r * 4 + c];
  if (Status s = ValidateRigid(T); !s.ok()) return s;
  return T;
}

void RigidToRowMajor(const Eigen::Isometry3d& T, double out[12]) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out[r * 4 + c] = T.matrix()(r, c);
}

}  // namespace paintbrush
