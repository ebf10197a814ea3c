// Internal to server/map/raycast: the constants one Raycast() call shares between all its rays.
// No OpenVDB here.
#pragma once

#include <limits>

#include <Eigen/Core>

namespace paintbrush::map::raycast {

// Pixel rows per band of parallel work; also the spacing of the tile corners (every kBandRows-th
// column and row).
constexpr int kBandRows = 8;
// "No surface yet" for depths and interval ends.
constexpr float kFar = std::numeric_limits<float>::max();

// The camera and map constants of one Raycast() call. Rays are parametrised by depth t along the
// optical axis: the ray of pixel (u, v) is at origin_i + t * Direction(u, v), in voxel index units.
struct RayFrame {
  float fx, fy, cx, cy;
  float voxel, trunc, near_clip, far_clip, min_weight;
  float max_step_m;          // largest step a sample in the band takes
  Eigen::Vector3f origin_i;  // camera centre in voxel index units
  // Index-space direction per unit depth of pixel (u, v): ray_a + u ray_du + v ray_dv.
  Eigen::Vector3f ray_a, ray_du, ray_dv;

  Eigen::Vector3f Direction(int u, int v) const {
    return ray_a + static_cast<float>(u) * ray_du + static_cast<float>(v) * ray_dv;
  }
};

}  // namespace paintbrush::map::raycast
