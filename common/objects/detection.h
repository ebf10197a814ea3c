// What the structural object detectors report: one object found in one cloud, in the level
// sensor frame of that cloud.
#pragma once

#include <Eigen/Core>
#include <string>

namespace paintbrush::objects {

// Plain value type.
struct Detection {
  std::string label;  // the configuration's class ("person", "chair", "door", ...)
  Eigen::Vector2f position_S = Eigen::Vector2f::Zero();  // XY in the level sensor frame
  float width_m = 0;                                     // trunk, chair back or gap width
  int parts = 0;  // leg clusters matched (height and angle segmentation); 0 for depth
  // Angle segmentation: the θh layer has returns over the object, so it is taller than the
  // class allows; on a chair known from earlier scans that rise means someone sits on it.
  bool top_layer_hit = false;
};

}  // namespace paintbrush::objects
