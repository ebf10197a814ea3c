// A slanted, uniformly coloured plane fused from three poses, and the frames that make it: the
// scene of the label layer's tests (label_grid_test) and of the map's colour source
// (tests/server/map_colour_source_test).
#pragma once

#include <cmath>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/rgbd_frame.h"
#include "server/map/tsdf_map.h"

namespace paintbrush::map::testing {

inline PinholeCamera Camera320() { return PinholeCamera::Centred(320, 240, 260.0); }

// Depth of the plane n·p_W = offset seen from T_W_C (0 where it is behind), with a colour image
// whose left half (u < split_u) is `left_bgr` and the rest `right_bgr`.
inline RgbdFrame PlaneFrame(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
                            const Eigen::Vector3d& n_W, double offset, cv::Vec3b left_bgr,
                            cv::Vec3b right_bgr, int split_u) {
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = T_W_C;
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  frame.colour_bgr = cv::Mat(cam.height, cam.width, CV_8UC3);
  const Eigen::Vector3d o = T_W_C.translation();
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      frame.colour_bgr.at<cv::Vec3b>(v, u) = u < split_u ? left_bgr : right_bgr;
      const Eigen::Vector3d dir_W = T_W_C.linear() * cam.Unproject(u, v, 1.0);
      const double denom = n_W.dot(dir_W);
      if (std::abs(denom) < 1e-9) continue;
      const double t = (offset - n_W.dot(o)) / denom;
      if (t > 0) frame.depth_m.at<float>(v, u) = static_cast<float>(t);
    }
  }
  return frame;
}

inline Eigen::Isometry3d PoseAt(const Eigen::Vector3d& position, double yaw_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitY()).toRotationMatrix();
  T.translation() = position;
  return T;
}

// A slanted plane about 2.5 m in front of the origin, fused from three poses.
struct FusedPlane {
  Eigen::Vector3d n = Eigen::Vector3d(0.2, -0.1, -1.0).normalized();  // towards the camera
  double offset = n.dot(Eigen::Vector3d(0.013, 0.007, 2.5));
  TsdfMap map{TsdfMapOptions{}};
  FusedPlane() {
    for (int i = 0; i < 3; ++i) {
      const Eigen::Isometry3d T_W_C = PoseAt(Eigen::Vector3d(0.05 * i, 0.0, 0.0), 0.03 * i);
      map.Fuse(PlaneFrame(Camera320(), T_W_C, n, offset, {40, 120, 200}, {40, 120, 200}, 0));
    }
  }
};

}  // namespace paintbrush::map::testing
