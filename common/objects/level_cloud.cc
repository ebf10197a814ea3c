#include "common/objects/level_cloud.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace paintbrush::objects {
namespace {

constexpr float kDegPerRad = 180.0f / std::numbers::pi_v<float>;

// atan2 in degrees to within 0.012° (a minimax polynomial on [0, 1] and octant folding), several
// times faster than std::atan2: two per point are most of the cost of building a cloud, and the
// layers' horizontal steps are 0.1°.
float Atan2Deg(float y, float x) {
  const float ax = std::abs(x), ay = std::abs(y);
  const float hi = std::max(ax, ay);
  if (hi == 0) return 0;
  const float t = std::min(ax, ay) / hi;
  const float t2 = t * t;
  float a = ((-0.0464964749f * t2 + 0.15931422f) * t2 - 0.327622764f) * t2 * t + t;
  if (ay > ax) a = std::numbers::pi_v<float> / 2 - a;
  if (x < 0) a = std::numbers::pi_v<float> - a;
  if (y < 0) a = -a;
  return a * kDegPerRad;
}

bool AddPoint(const Eigen::Vector3f& p_S, float sensor_height_m, LevelCloud* cloud) {
  if (!p_S.allFinite() || p_S.isZero()) return false;
  CloudPoint c;
  c.xy_S = p_S.head<2>();
  c.range_xy_m = c.xy_S.norm();
  float azimuth = Atan2Deg(p_S.y(), p_S.x());
  if (azimuth < 0) azimuth += 360.0f;
  c.azimuth_deg = azimuth >= 360.0f ? 0.0f : azimuth;
  c.elevation_deg = Atan2Deg(p_S.z(), c.range_xy_m);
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
