#include "common/objects/angle_segmentation.h"

#include <cmath>
#include <numbers>

#include "common/objects/detector_options.h"
#include "common/objects/scan_layers.h"

namespace paintbrush::objects {
namespace {

constexpr double kRadPerDeg = std::numbers::pi / 180.0;

// The chair's centre from its back's centroid and the mean of the leg centroids near it.
Eigen::Vector2f ChairCentre(const Eigen::Vector2f& back, const Eigen::Vector2f& legs_mean, int legs,
                            float back_to_centre) {
  if (legs < 2 || back_to_centre <= 0) return legs_mean;
  Eigen::Vector2f towards = legs_mean - back;
  // Legs seen under the back (a chair seen from behind): the seat lies away from the sensor.
  if (towards.norm() < 0.25f * back_to_centre) towards = back;
  return back + back_to_centre * towards.normalized();
}

}  // namespace

Result<AngleSegmentation> AngleSegmentation::Create(
    const proto::AngleSegmentationOptions& options) {
  proto::AngleSegmentationOptions complete = DefaultAngleSegmentationOptions();
  complete.MergeFrom(options);
  proto::ObjectsOptions check;
  *check.add_angle() = complete;
  if (Status s = ValidateObjectsOptions(check); !s.ok()) return s;
  AngleSegmentation detector;
  detector.options_ = std::move(complete);
  return detector;
}

bool AngleSegmentation::OnLayer(const CloudPoint& p, double angle_deg) const {
  const double tolerance = options_.angle_tolerance_deg();
  if (!options_.dynamic_distance()) return std::abs(p.elevation_deg - angle_deg) <= tolerance;
  // Dynamic D: the angle under which this point's distance sees the height that the reference
  // angle sees at D.
  if (p.range_xy_m <= 0 || p.range_xy_m > options_.max_range_m()) return false;
  const double rise = options_.reference_distance_m() * std::tan(angle_deg * kRadPerDeg);
  const double angle = std::atan2(rise, p.range_xy_m) / kRadPerDeg;
  return std::abs(p.elevation_deg - angle) <= tolerance;
}

std::vector<Detection> AngleSegmentation::Detect(const LevelCloud& cloud,
                                                 const DetectionContext& context) const {
  const proto::AngleSegmentationOptions& o = options_;
  LayerScratch scratch;
  const float resolution = static_cast<float>(o.horizontal_resolution_deg());
  const float max_gap = static_cast<float>(o.cluster_max_gap_m());
  const auto layer_clusters = [&](double angle, double min_width, double max_width) {
    std::vector<LayerPoint> layer = ExtractLayer(
        cloud, resolution, [&](const CloudPoint& p) { return OnLayer(p, angle); }, &scratch);
    return FilterByWidth(ClusterLayer(layer, max_gap), static_cast<float>(min_width),
                         static_cast<float>(max_width));
  };
  const std::vector<Cluster> legs =
      layer_clusters(o.leg_angle_deg(), o.leg_min_width_m(), o.leg_max_width_m());
  const std::vector<Cluster> backs =
      layer_clusters(o.back_angle_deg(), o.back_min_width_m(), o.back_max_width_m());
  const std::vector<LayerPoint> top = ExtractLayer(
      cloud, resolution, [&](const CloudPoint& p) { return OnLayer(p, o.top_angle_deg()); },
      &scratch);

  // Distance filter: the object at D within the tolerance (any distance with a dynamic D).
  const auto at_reference = [&](const Eigen::Vector2f& xy) {
    const double range = xy.norm();
    if (o.dynamic_distance()) return range <= o.max_range_m();
    return std::abs(range - o.reference_distance_m()) <= o.distance_tolerance_m();
  };
  std::vector<Detection> chairs;
  const float match = static_cast<float>(o.match_radius_m());
  const float top_radius = static_cast<float>(o.top_check_radius_m());
  for (const Cluster& back : backs) {
    // The chair's position: the mean of the leg centroids near its back.
    Eigen::Vector2f sum = Eigen::Vector2f::Zero();
    int count = 0;
    for (const Cluster& leg : legs) {
      if ((leg.centroid - back.centroid).norm() > match) continue;
      sum += leg.centroid;
      ++count;
    }
    if (count == 0) continue;
    const Eigen::Vector2f position = ChairCentre(back.centroid, sum / static_cast<float>(count),
                                                 count, static_cast<float>(o.back_to_centre_m()));
    if (!at_reference(position)) continue;
    // Where nothing can stand there is no chair, nor its back (a table's edge seen on the θm
    // ring past a chair in front of it is no back).
    const auto free = [&](const Eigen::Vector2f& p_S) {
      return context.traversable == nullptr ||
             context.traversable->Traversable(
                 (context.T_W_S * Eigen::Vector3d(p_S.x(), p_S.y(), 0.0)).head<2>());
    };
    if (!free(position) || !free(back.centroid)) continue;
    bool duplicate = false;
    for (const Detection& c : chairs) duplicate |= (c.position_S - position).norm() < match;
    if (duplicate) continue;
    Detection d;
    d.label = o.label();
    d.position_S = position;
    d.width_m = back.width_m;
    d.parts = count;
    for (const LayerPoint& p : top) {
      if ((p.xy_S - position).norm() <= top_radius) {
        d.top_layer_hit = true;
        break;
      }
    }
    chairs.push_back(std::move(d));
  }
  return chairs;
}

}  // namespace paintbrush::objects
