// The steps the three segmentations share: a layer (the nearest selected point per horizontal
// step, in azimuth order) and its clusters (runs of consecutive layer points whose XY distance
// stays within Dmax), with each cluster's width (across the line of sight) and centroid.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "common/objects/level_cloud.h"

namespace paintbrush::objects {

// One point of a layer. Plain value type.
struct LayerPoint {
  Eigen::Vector2f xy_S = Eigen::Vector2f::Zero();
  float range_xy_m = 0;
  int bin = 0;  // the horizontal step it was kept for
};

// A run of consecutive layer points. Plain value type.
struct Cluster {
  Eigen::Vector2f first = Eigen::Vector2f::Zero(), last = Eigen::Vector2f::Zero();
  Eigen::Vector2f centroid = Eigen::Vector2f::Zero();
  // From the first point to the last, across the line of sight to the centroid.
  float width_m = 0;
  int begin = 0;  // index of the first point in the layer (the points run on cyclically)
  int count = 0;
};

// Scratch buffers reused between calls. NOT thread safe: one per thread.
struct LayerScratch {
  std::vector<float> best_range;
  std::vector<int> best_index;
};

// The points of `cloud` that `keep(const CloudPoint&)` accepts, reduced to the nearest (on XY)
// per step of `resolution_deg`, in increasing azimuth. `resolution_deg` must be > 0.
template <typename Keep>
std::vector<LayerPoint> ExtractLayer(const LevelCloud& cloud, float resolution_deg,
                                     const Keep& keep, LayerScratch* scratch) {
  const int bins = std::max(1, static_cast<int>(std::ceil(360.0f / resolution_deg)));
  scratch->best_range.assign(bins, std::numeric_limits<float>::infinity());
  scratch->best_index.assign(bins, -1);
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    const CloudPoint& p = cloud.points[i];
    if (!keep(p)) continue;
    const int bin = std::min(bins - 1, static_cast<int>(p.azimuth_deg / resolution_deg));
    if (p.range_xy_m < scratch->best_range[bin]) {
      scratch->best_range[bin] = p.range_xy_m;
      scratch->best_index[bin] = static_cast<int>(i);
    }
  }
  std::vector<LayerPoint> layer;
  for (int bin = 0; bin < bins; ++bin) {
    const int i = scratch->best_index[bin];
    if (i >= 0) layer.push_back({cloud.points[i].xy_S, cloud.points[i].range_xy_m, bin});
  }
  return layer;
}

// The cluster of the `count` consecutive layer points from index `start` (cyclically).
Cluster MakeCluster(const std::vector<LayerPoint>& layer, size_t start, size_t count);

// Clusters of a layer (a full turn: the last and first points are consecutive), each cluster's
// points in azimuth order; a layer without any gap over `max_gap_m` is one cluster.
std::vector<Cluster> ClusterLayer(const std::vector<LayerPoint>& layer, float max_gap_m);

// Per horizontal step of `resolution_deg`, the highest return of `cloud` within `depth_m` (on XY)
// of `layer_range[step]` (a layer's ranges, as ExtractLayer leaves them in its scratch; -inf
// where nothing is that near), and the cloud's highest elevation in `max_elevation_deg`. With
// `mean_range`, also the mean XY range of those returns per step (0 where none): unlike the
// nearest, it carries no bias from the range noise.
std::vector<float> TopHeights(const LevelCloud& cloud, float resolution_deg,
                              const std::vector<float>& layer_range, float depth_m,
                              float* max_elevation_deg, std::vector<float>* mean_range = nullptr);

// The height the sensor sees up to at horizontal distance `range_m` (its highest elevation).
float VisibleHeight(const LevelCloud& cloud, float range_m, float max_elevation_deg);

// Clusters whose width is within [min_width_m, max_width_m].
std::vector<Cluster> FilterByWidth(std::vector<Cluster> clusters, float min_width_m,
                                   float max_width_m);

}  // namespace paintbrush::objects
