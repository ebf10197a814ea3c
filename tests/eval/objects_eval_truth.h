// The objects eval's truth of one scan as the diagnosis shares it (tests/eval/objects_eval.cc,
// tests/eval/objects_diagnosis.h): a true object, the parts of objects a height section shows,
// and the distance of a point from the nearest of a set.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <vector>

#include "client/sim/lidar_sim.h"

namespace paintbrush::bench::objects_eval {

namespace sim = client::sim;
constexpr double kMatchM = 0.3;  // a detection matches a true object this near

// A true object of one scan.
struct Truth {
  Eigen::Vector2d centre_W = Eigen::Vector2d::Zero();
  uint16_t id = 0;
  uint8_t class_id = 0;
  bool eligible = false;  // the scan can show it (see the header)
  bool open = false;      // doors
};

// The parts of the objects a scan shows in the height section [low, high], by object id (index
// 0 and ids over `objects` unused): the 0.1° steps whose nearest return (on XY, among the
// section's returns) is on the object, and their extent across the line of sight.
struct VisiblePart {
  int steps = 0;
  double width_m = 0;
};

inline std::vector<VisiblePart> VisibleParts(const sim::SimLidarScan& scan, size_t objects,
                                             double low, double high, double mount) {
  constexpr int kSteps = 3600;
  std::vector<float> best(kSteps, std::numeric_limits<float>::infinity());
  std::vector<int> index(kSteps, -1);
  for (size_t i = 0; i < scan.scan.points.size(); ++i) {
    const LidarPoint& p = scan.scan.points[i];
    const double h = p.p_S.z() + mount;
    if (p.range_m <= 0 || h <= low || h >= high) continue;
    const float r = p.p_S.head<2>().norm();
    double az = std::atan2(p.p_S.y(), p.p_S.x()) * 180 / M_PI;
    if (az < 0) az += 360;
    const int step = std::min(kSteps - 1, static_cast<int>(az / 0.1));
    if (r < best[step]) best[step] = r, index[step] = static_cast<int>(i);
  }
  std::vector<std::vector<Eigen::Vector2f>> points(objects + 1);
  for (int i : index) {
    if (i < 0) continue;
    const uint16_t id = scan.object_id[i];
    if (id > 0 && id <= objects) points[id].push_back(scan.scan.points[i].p_S.head<2>());
  }
  std::vector<VisiblePart> parts(objects + 1);
  for (size_t id = 1; id <= objects; ++id) {
    if (points[id].empty()) continue;
    Eigen::Vector2f mean = Eigen::Vector2f::Zero();
    for (const Eigen::Vector2f& p : points[id]) mean += p / static_cast<float>(points[id].size());
    const Eigen::Vector2f across = Eigen::Vector2f(-mean.y(), mean.x()).normalized();
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    for (const Eigen::Vector2f& p : points[id]) {
      lo = std::min(lo, p.dot(across));
      hi = std::max(hi, p.dot(across));
    }
    parts[id] = {static_cast<int>(points[id].size()), hi - lo};
  }
  return parts;
}

inline double NearestDistance(const std::vector<Eigen::Vector2d>& points,
                              const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector2d& q : points) best = std::min(best, (q - p).norm());
  return best;
}

}  // namespace paintbrush::bench::objects_eval
