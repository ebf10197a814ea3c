#include "common/objects/scan_layers.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace paintbrush::objects {

Cluster MakeCluster(const std::vector<LayerPoint>& layer, size_t start, size_t count) {
  Cluster c;
  c.count = static_cast<int>(count);
  c.begin = static_cast<int>(start % layer.size());
  c.first = layer[start % layer.size()].xy_S;
  c.last = layer[(start + count - 1) % layer.size()].xy_S;
  Eigen::Vector2f sum = Eigen::Vector2f::Zero();
  for (size_t k = 0; k < count; ++k) sum += layer[(start + k) % layer.size()].xy_S;
  c.centroid = sum / static_cast<float>(count);
  // Across the line of sight: the side faces an object shows add depth, not width.
  const float range = c.centroid.norm();
  const Eigen::Vector2f across =
      range > 0 ? Eigen::Vector2f(-c.centroid.y() / range, c.centroid.x() / range)
                : Eigen::Vector2f::UnitY();
  c.width_m = std::abs((c.last - c.first).dot(across));
  return c;
}

std::vector<Cluster> ClusterLayer(const std::vector<LayerPoint>& layer, float max_gap_m) {
  std::vector<Cluster> clusters;
  const size_t n = layer.size();
  if (n == 0) return clusters;
  const auto gap_after = [&](size_t i) {
    return (layer[(i + 1) % n].xy_S - layer[i].xy_S).norm() > max_gap_m;
  };
  // Start right after a gap, so that a cluster across azimuth 0 stays whole.
  size_t start = n;
  for (size_t i = 0; i < n && start == n; ++i) {
    if (gap_after(i)) start = (i + 1) % n;
  }
  if (start == n) {
    clusters.push_back(MakeCluster(layer, 0, n));
    return clusters;
  }
  size_t run_start = start, run = 0;
  for (size_t k = 0; k < n; ++k) {
    const size_t i = (start + k) % n;
    ++run;
    if (gap_after(i)) {
      clusters.push_back(MakeCluster(layer, run_start, run));
      run_start = (i + 1) % n;
      run = 0;
    }
  }
  return clusters;
}

std::vector<float> TopHeights(const LevelCloud& cloud, float resolution_deg,
                              const std::vector<float>& layer_range, float depth_m,
                              float* max_elevation_deg, std::vector<float>* mean_range) {
  const int bins = static_cast<int>(layer_range.size());
  std::vector<float> top(bins, -std::numeric_limits<float>::infinity());
  std::vector<int> count;
  if (mean_range != nullptr) mean_range->assign(bins, 0.0f), count.assign(bins, 0);
  *max_elevation_deg = -90;
  for (const CloudPoint& p : cloud.points) {
    *max_elevation_deg = std::max(*max_elevation_deg, p.elevation_deg);
    const int bin = std::min(bins - 1, static_cast<int>(p.azimuth_deg / resolution_deg));
    if (std::abs(p.range_xy_m - layer_range[bin]) > depth_m) continue;
    top[bin] = std::max(top[bin], p.height_m);
    if (mean_range != nullptr) (*mean_range)[bin] += p.range_xy_m, ++count[bin];
  }
  for (int bin = 0; mean_range != nullptr && bin < bins; ++bin) {
    if (count[bin] > 0) (*mean_range)[bin] /= static_cast<float>(count[bin]);
  }
  return top;
}

float VisibleHeight(const LevelCloud& cloud, float range_m, float max_elevation_deg) {
  return cloud.sensor_height_m +
         range_m * std::tan(max_elevation_deg * std::numbers::pi_v<float> / 180);
}

std::vector<Cluster> FilterByWidth(std::vector<Cluster> clusters, float min_width_m,
                                   float max_width_m) {
  std::erase_if(clusters, [&](const Cluster& c) {
    return c.width_m < min_width_m || c.width_m > max_width_m;
  });
  return clusters;
}

}  // namespace paintbrush::objects
