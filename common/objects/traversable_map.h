// A traversable map: a 2D grid over the map frame's floor saying where something standing on the
// floor can be (not inside walls or fixed furniture). The height segmentation uses it, as the
// paper does, to drop people detected where nobody can stand.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <cstdint>
#include <vector>

namespace paintbrush::objects {

// Value type; const methods are thread safe.
struct TraversableMap {
  Eigen::Vector2d origin_W = Eigen::Vector2d::Zero();  // corner of cell (0, 0)
  double resolution_m = 0.05;
  int width = 0, height = 0;         // cells along x and y
  std::vector<uint8_t> traversable;  // row-major (y, x); 1 = traversable

  // Outside the grid is not traversable.
  bool Traversable(const Eigen::Vector2d& p_W) const {
    const int x = static_cast<int>(std::floor((p_W.x() - origin_W.x()) / resolution_m));
    const int y = static_cast<int>(std::floor((p_W.y() - origin_W.y()) / resolution_m));
    if (x < 0 || y < 0 || x >= width || y >= height) return false;
    return traversable[static_cast<size_t>(y) * width + x] != 0;
  }
};

// Where the detectors run: the sensor's pose in the map frame and, optionally, the traversable
// map (not owned; null: no filtering). Plain value type.
struct DetectionContext {
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  const TraversableMap* traversable = nullptr;
};

}  // namespace paintbrush::objects
