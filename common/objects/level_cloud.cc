#include "common/objects/level_cloud.h"

#include <cmath>
#include <numbers>

namespace paintbrush::objects {
namespace {

constexpr float kDegPerRad = 180.0f / std::numbers::pi_v<float>;

bool AddPoint(const Eigen::Vector3f& p_S, float sensor_height_m, LevelCloud* cloud) {
  if (!p_S.allFinite() || p_S.isZero()) return false;
  CloudPoint c;
  c.xy_S = p_S.head<2>();
  c.range_xy_m = c.xy_S.norm();
  float azimuth = std::atan2(p_S.y(), p_S.x()) * kDegPerRad;
  if (azimuth < 0) azimuth += 360.0f;
  c.azimuth_deg = azimuth >= 360.0f ? 0.0f : azimuth;
  c.elevation_deg = std::atan2(p_S.z(), c.range_xy_m) * kDegPerRad;
  c.height_m = p_S.z() + sensor_height_m;
  cloud->points.push_back(c);
  return true;
}

}  // namespace

LevelCloud MakeLevelCloud(std::span<const Eigen::Vector3f> points_S, float sensor_height_m) {
  LevelCloud cloud;
  cloud.sensor_height_m = sensor_height_m;
  cloud.points.reserve(points_S.size());
  for (const Eigen::Vector3f& p : points_S) AddPoint(p, sensor_height_m, &cloud);
  return cloud;
}

LevelCloud MakeLevelCloud(const LidarScan& scan, float sensor_height_m) {
  LevelCloud cloud;
  cloud.sensor_height_m = sensor_height_m;
  cloud.points.reserve(scan.points.size());
  for (const LidarPoint& p : scan.points) {
    if (p.range_m > 0 && std::isfinite(p.range_m)) AddPoint(p.p_S, sensor_height_m, &cloud);
  }
  return cloud;
}

}  // namespace paintbrush::objects
