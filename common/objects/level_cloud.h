// The input of the structural object detectors: a point cloud in a level sensor frame S (x
// forward, y left, z up, origin at the sensor), as a VLP-16 scan or the glasses' depth gives it,
// with the sensor's height above the floor. Each point's azimuth, horizontal range, elevation and
// height are computed once and shared by every detector that runs on the cloud.
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

#include "common/lidar_scan.h"

namespace paintbrush::objects {

// One usable return with the quantities the segmentations read. Plain value type.
struct CloudPoint {
  Eigen::Vector2f xy_S = Eigen::Vector2f::Zero();
  float range_xy_m = 0;   // distance on the XY plane
  float azimuth_deg = 0;  // [0, 360), counter-clockwise from x seen from above
  float elevation_deg = 0;
  float height_m = 0;  // above the floor
};

// A cloud ready for detection. Value type; NOT thread safe to modify, safe to read concurrently.
struct LevelCloud {
  std::vector<CloudPoint> points;
  float sensor_height_m = 0;
};

// The finite points of `points_S` (non-finite ones and the origin, a no-return, are dropped).
LevelCloud MakeLevelCloud(std::span<const Eigen::Vector3f> points_S, float sensor_height_m);
// The returns of a scan (range 0 and non-finite points dropped; both returns of a dual-return
// scan are kept: each layer keeps the nearest per direction).
LevelCloud MakeLevelCloud(const LidarScan& scan, float sensor_height_m);

}  // namespace paintbrush::objects
