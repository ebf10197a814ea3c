#include "common/objects/height_segmentation.h"

#include <algorithm>

#include "common/objects/detector_options.h"
#include "common/objects/scan_layers.h"

namespace paintbrush::objects {
namespace {

// The clusters of one height range (low, high) that pass the width filter, within max_range_m.
// Farther points stay in the layer: the background seen between two legs is what separates them.
std::vector<Cluster> SectionClusters(const LevelCloud& cloud,
                                     const proto::HeightSegmentationOptions& o, float low,
                                     float high, float min_width, float max_width,
                                     LayerScratch* scratch) {
  std::vector<LayerPoint> layer = ExtractLayer(
      cloud, static_cast<float>(o.horizontal_resolution_deg()),
      [&](const CloudPoint& p) { return p.height_m > low && p.height_m < high; }, scratch);
  std::vector<Cluster> clusters = FilterByWidth(
      ClusterLayer(layer, static_cast<float>(o.cluster_max_gap_m())), min_width, max_width);
  const float max_range = static_cast<float>(o.max_range_m());
  std::erase_if(clusters, [&](const Cluster& c) { return c.centroid.norm() > max_range; });
  return clusters;
}

}  // namespace

Result<HeightSegmentation> HeightSegmentation::Create(
    const proto::HeightSegmentationOptions& options) {
  proto::HeightSegmentationOptions complete = DefaultHeightSegmentationOptions();
  complete.MergeFrom(options);
  proto::ObjectsOptions check;
  *check.add_height() = complete;
  if (Status s = ValidateObjectsOptions(check); !s.ok()) return s;
  HeightSegmentation detector;
  detector.options_ = std::move(complete);
  return detector;
}

std::vector<Detection> HeightSegmentation::Detect(const LevelCloud& cloud,
                                                  const DetectionContext& context) const {
  const proto::HeightSegmentationOptions& o = options_;
  LayerScratch scratch;
  // Section bounds, heights above the floor (the paper's S1, LSh, S2, HSh).
  const float ls_low = static_cast<float>(o.s1_m());
  const float ls_high = ls_low + static_cast<float>(o.ls_height_m());
  const float hs_low = ls_high + static_cast<float>(o.s2_m());
  const float hs_high = hs_low + static_cast<float>(o.hs_height_m());
  const std::vector<Cluster> legs =
      SectionClusters(cloud, o, ls_low, ls_high, static_cast<float>(o.ls_min_width_m()),
                      static_cast<float>(o.ls_max_width_m()), &scratch);
  const std::vector<Cluster> trunks =
      SectionClusters(cloud, o, hs_low, hs_high, static_cast<float>(o.hs_min_width_m()),
                      static_cast<float>(o.hs_max_width_m()), &scratch);

  // Matching: each trunk centroid with the leg centroids within leg_match_radius_m of it.
  std::vector<Detection> people;
  const float radius = static_cast<float>(o.leg_match_radius_m());
  for (const Cluster& trunk : trunks) {
    int near_legs = 0;
    for (const Cluster& leg : legs) {
      near_legs += (leg.centroid - trunk.centroid).norm() <= radius ? 1 : 0;
    }
    if (near_legs < o.min_leg_clusters()) continue;
    Detection d;
    d.label = o.label();
    const float range = trunk.centroid.norm();
    const float pushed = range + static_cast<float>(o.centre_depth_offset_m());
    d.position_S = range > 0 ? Eigen::Vector2f(trunk.centroid * (pushed / range)) : trunk.centroid;
    d.width_m = trunk.width_m;
    d.parts = std::min(near_legs, 2);
    if (context.traversable != nullptr) {
      const Eigen::Vector3d p_S(d.position_S.x(), d.position_S.y(), 0.0);
      if (!context.traversable->Traversable((context.T_W_S * p_S).head<2>())) continue;
    }
    people.push_back(std::move(d));
  }
  return people;
}

}  // namespace paintbrush::objects
