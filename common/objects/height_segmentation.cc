#include "common/objects/height_segmentation.h"

#include <algorithm>
#include <cmath>

#include "common/objects/detector_options.h"
#include "common/objects/scan_layers.h"

namespace paintbrush::objects {
namespace {

// Depth (on XY) around the trunk's layer point whose returns belong to the same body.
constexpr float kBodyDepthM = 0.15f;
// Vertical spacing of the VLP-16's rings: a rise may fall between two of them, so the check
// allows the height one spacing spans at the trunk's distance.
constexpr float kRingSpacingTan = 0.0349f;  // tan 2°

// The clusters of one height range (low, high) within max_range_m, before the width filter.
// Farther points stay in the layer: the background seen between two legs is what separates them.
std::vector<Cluster> SectionClusters(const LevelCloud& cloud,
                                     const proto::HeightSegmentationOptions& o, float low,
                                     float high, LayerScratch* scratch,
                                     std::vector<LayerPoint>* layer) {
  *layer = ExtractLayer(
      cloud, static_cast<float>(o.horizontal_resolution_deg()),
      [&](const CloudPoint& p) { return p.height_m > low && p.height_m < high; }, scratch);
  std::vector<Cluster> clusters = ClusterLayer(*layer, static_cast<float>(o.cluster_max_gap_m()));
  const float max_range = static_cast<float>(o.max_range_m());
  std::erase_if(clusters, [&](const Cluster& c) { return c.centroid.norm() > max_range; });
  return clusters;
}

// Leg clusters each lower-section cluster stands for: 1 within LSmin..LSmax, 2 for a cluster
// up to leg_pair_max_width_m (two legs touching as seen, side on or mid-stride), else 0.
int LegCount(const Cluster& c, const proto::HeightSegmentationOptions& o) {
  if (c.width_m < o.ls_min_width_m()) return 0;
  if (c.width_m <= o.ls_max_width_m()) return 1;
  return c.width_m <= o.leg_pair_max_width_m() ? 2 : 0;
}

// Whether the body over a trunk cluster rises to trunk_min_top_m, or as high as the sensor sees
// at its distance (less 10 cm), to within one ring spacing: a chair's back in the higher section
// stops lower.
bool TallEnough(const Cluster& trunk, const std::vector<LayerPoint>& layer,
                const std::vector<float>& tops, const LevelCloud& cloud, float max_elevation_deg,
                const proto::HeightSegmentationOptions& o) {
  float highest = -std::numeric_limits<float>::infinity();
  const int n = static_cast<int>(layer.size());
  for (int k = 0; k < trunk.count; ++k)
    highest = std::max(highest, tops[layer[(trunk.begin + k) % n].bin]);
  const float range = trunk.centroid.norm();
  const float visible = VisibleHeight(cloud, range, max_elevation_deg) - 0.1f;
  return highest >=
         std::min(static_cast<float>(o.trunk_min_top_m()), visible) - range * kRingSpacingTan;
}

// The leg clusters whose returns (within kBodyDepthM of their layer range) fill the lower
// section [low, high] from bottom to top with no vertical gap wider than leg_max_gap_rings ring
// spacings at their range (plus 3 cm): legs stand on the floor, a chair's seat or back does not.
std::vector<Cluster> StandingOnFloor(std::vector<Cluster> legs,
                                     const std::vector<LayerPoint>& layer, const LevelCloud& cloud,
                                     float low, float high,
                                     const proto::HeightSegmentationOptions& o) {
  if (o.leg_max_gap_rings() <= 0 || legs.empty()) return legs;
  const float resolution = static_cast<float>(o.horizontal_resolution_deg());
  const int bins = std::max(1, static_cast<int>(std::ceil(360.0f / resolution)));
  std::vector<int> owner(bins, -1);
  std::vector<float> layer_range(bins, 0);
  const int n = static_cast<int>(layer.size());
  for (size_t c = 0; c < legs.size(); ++c) {
    for (int k = 0; k < legs[c].count; ++k) {
      const LayerPoint& p = layer[(legs[c].begin + k) % n];
      owner[p.bin] = static_cast<int>(c);
      layer_range[p.bin] = p.range_xy_m;
    }
  }
  const auto allowance_at = [&](float range) {
    return static_cast<float>(o.leg_max_gap_rings()) * kRingSpacingTan * range + 0.03f;
  };
  float farthest = 0;
  for (const Cluster& c : legs) farthest = std::max(farthest, c.centroid.norm());
  const float reach = allowance_at(farthest);
  const float per_degree = 1 / resolution;
  std::vector<std::vector<float>> heights(legs.size());
  for (const CloudPoint& p : cloud.points) {
    if (p.height_m < low - reach || p.height_m > high + reach) continue;
    const int bin = std::min(bins - 1, static_cast<int>(p.azimuth_deg * per_degree));
    if (owner[bin] < 0 || std::abs(p.range_xy_m - layer_range[bin]) > kBodyDepthM) continue;
    heights[owner[bin]].push_back(p.height_m);
  }
  std::vector<Cluster> standing;
  for (size_t c = 0; c < legs.size(); ++c) {
    const float allowance = allowance_at(legs[c].centroid.norm());
    std::vector<float>& h = heights[c];
    std::erase_if(h, [&](float v) { return v < low - allowance || v > high + allowance; });
    std::sort(h.begin(), h.end());
    bool filled = !h.empty() && h.front() <= low + allowance && h.back() >= high - allowance;
    for (size_t k = 1; k < h.size() && filled; ++k) filled = h[k] - h[k - 1] <= allowance;
    if (filled) standing.push_back(legs[c]);
  }
  return standing;
}

// The trunk candidates of the higher section's clusters (in layer order): each cluster within
// HSmin..HSmax, and runs of consecutive clusters closer than trunk_merge_gap_m to each other
// that together stay within HSmax where a piece alone is narrower than HSmin (an arm seen side
// on, more than Dmax in front of the torso, splits it).
std::vector<Cluster> TrunkCandidates(const std::vector<Cluster>& clusters,
                                     const std::vector<LayerPoint>& layer,
                                     const proto::HeightSegmentationOptions& o) {
  const float min_width = static_cast<float>(o.hs_min_width_m());
  const float max_width = static_cast<float>(o.hs_max_width_m());
  const float merge_gap = static_cast<float>(o.trunk_merge_gap_m());
  std::vector<Cluster> trunks;
  for (size_t i = 0; i < clusters.size();) {
    Cluster run = clusters[i];
    size_t end = i + 1;
    for (; merge_gap > 0 && end < clusters.size(); ++end) {
      const Cluster& next = clusters[end];
      if ((next.first - clusters[end - 1].last).norm() > merge_gap) break;
      if (run.width_m >= min_width && next.width_m >= min_width) break;
      const Cluster merged = MakeCluster(layer, run.begin, run.count + next.count);
      if (merged.width_m > max_width) break;
      run = merged;
    }
    if (run.width_m >= min_width && run.width_m <= max_width) trunks.push_back(run);
    i = end;
  }
  return trunks;
}

// Whether `bin` lies in the cyclic run of steps from `first` to `last`.
bool InSteps(int bin, int first, int last) {
  return first <= last ? bin >= first && bin <= last : bin >= first || bin <= last;
}

// Where a higher-section cluster is wider than HSmax (a walker's arms swinging out, seen
// obliquely; no wider than twice HSmax: walls are not looked into), the section's top above
// trunk_core_bottom_m (> 0), where the arms hang close to the torso, shows the trunk: each of its
// clusters within HSmin..HSmax over a too-wide cluster adds that cluster's run of points over the
// same steps as a trunk candidate, if it is within HSmin..HSmax itself.
void AddTrunkCores(const LevelCloud& cloud, const proto::HeightSegmentationOptions& o,
                   const std::vector<Cluster>& clusters, const std::vector<LayerPoint>& layer,
                   float high, std::vector<Cluster>* trunks) {
  const float bottom = static_cast<float>(o.trunk_core_bottom_m());
  const float min_width = static_cast<float>(o.hs_min_width_m());
  const float max_width = static_cast<float>(o.hs_max_width_m());
  if (bottom <= 0 || bottom >= high) return;
  std::vector<const Cluster*> wide;
  for (const Cluster& c : clusters) {
    if (c.width_m > max_width && c.width_m <= 2 * max_width) wide.push_back(&c);
  }
  if (wide.empty()) return;
  LayerScratch scratch;
  std::vector<LayerPoint> core_layer;
  const std::vector<Cluster> cores = SectionClusters(cloud, o, bottom, high, &scratch, &core_layer);
  const int n = static_cast<int>(layer.size()), m = static_cast<int>(core_layer.size());
  for (const Cluster& core : cores) {
    if (core.width_m < min_width || core.width_m > max_width) continue;
    const int first = core_layer[core.begin].bin;
    const int last = core_layer[(core.begin + core.count - 1) % m].bin;
    for (const Cluster* w : wide) {
      int start = -1, count = 0;
      for (int k = 0; k < w->count; ++k) {
        const int i = (w->begin + k) % n;
        if (!InSteps(layer[i].bin, first, last)) continue;
        if (start < 0) start = i;
        ++count;
      }
      if (count < 2) continue;
      const Cluster trunk =
          MakeCluster(layer, static_cast<size_t>(start), static_cast<size_t>(count));
      if (trunk.width_m >= min_width && trunk.width_m <= max_width) trunks->push_back(trunk);
    }
  }
}

// The leg candidates near a trunk (within leg_match_radius_m): the lower section's clusters
// that stand for legs and fill the section, and, where one near a trunk is too wide for legs,
// those of the section below leg_core_top_m (> 0), where a hand hanging into the section's top
// does not widen the legs' cluster. Leaves the full section's layer in `layer`.
std::vector<Cluster> LegCandidates(const LevelCloud& cloud,
                                   const proto::HeightSegmentationOptions& o, float low, float high,
                                   const std::vector<Cluster>& trunks, LayerScratch* scratch,
                                   std::vector<LayerPoint>* layer) {
  const float radius = static_cast<float>(o.leg_match_radius_m());
  const auto near_trunk = [&](const Cluster& c) {
    return std::any_of(trunks.begin(), trunks.end(), [&](const Cluster& t) {
      return (c.centroid - t.centroid).norm() <= radius;
    });
  };
  bool too_wide = false;  // a cluster near a trunk too wide for legs: hands beside them?
  const auto legs_of = [&](float top, std::vector<LayerPoint>* section) {
    std::vector<Cluster> legs = SectionClusters(cloud, o, low, top, scratch, section);
    std::erase_if(legs, [&](const Cluster& c) {
      if (!near_trunk(c)) return true;
      too_wide = too_wide || c.width_m > std::max(o.ls_max_width_m(), o.leg_pair_max_width_m());
      return LegCount(c, o) == 0;
    });
    return StandingOnFloor(std::move(legs), *section, cloud, low, top, o);
  };
  std::vector<Cluster> legs = legs_of(high, layer);
  const float core_top = static_cast<float>(o.leg_core_top_m());
  if (too_wide && core_top > low && core_top < high) {
    std::vector<LayerPoint> core_layer;
    const std::vector<Cluster> core = legs_of(core_top, &core_layer);
    legs.insert(legs.end(), core.begin(), core.end());
  }
  return legs;
}

// Per horizontal step (`bins` of them), the range of the layer's point there (+inf: none).
std::vector<float> LayerRanges(const std::vector<LayerPoint>& layer, size_t bins) {
  std::vector<float> range(bins, std::numeric_limits<float>::infinity());
  for (const LayerPoint& p : layer) range[p.bin] = p.range_xy_m;
  return range;
}

// Whether something nearer than the trunk (by kHiddenByM) fills the lower section in at least
// half of the trunk's steps: its legs stand hidden behind it.
bool LegsHidden(const Cluster& trunk, const std::vector<LayerPoint>& layer,
                const std::vector<float>& leg_range) {
  constexpr float kHiddenByM = 0.2f;
  const int n = static_cast<int>(layer.size());
  int hidden = 0;
  for (int k = 0; k < trunk.count; ++k) {
    const LayerPoint& p = layer[(trunk.begin + k) % n];
    hidden += leg_range[p.bin] < p.range_xy_m - kHiddenByM;
  }
  return 2 * hidden >= trunk.count;
}

// Whether at least a quarter of a trunk cluster's steps have returns over it (within
// kBodyDepthM of their layer points) as high as `height`: shoulders and a head span that much of
// a trunk; the edge of a door leaf or a wall beside it does not.
bool TallOver(const Cluster& trunk, const std::vector<LayerPoint>& layer,
              const std::vector<float>& tops, float height) {
  const int n = static_cast<int>(layer.size());
  int tall = 0;
  for (int k = 0; k < trunk.count; ++k) tall += tops[layer[(trunk.begin + k) % n].bin] >= height;
  return 4 * tall >= trunk.count;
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
  std::vector<LayerPoint> leg_layer, trunk_layer;
  const std::vector<Cluster> sections =
      SectionClusters(cloud, o, hs_low, hs_high, &scratch, &trunk_layer);
  std::vector<Cluster> trunks = TrunkCandidates(sections, trunk_layer, o);
  AddTrunkCores(cloud, o, sections, trunk_layer, hs_high, &trunks);
  if (trunks.empty()) return {};
  // The trunk layer's ranges (in scratch) before the lower section's extraction replaces them.
  float max_elevation_deg = 0;
  const std::vector<float> tops =
      o.trunk_min_top_m() > 0 ? TopHeights(cloud, static_cast<float>(o.horizontal_resolution_deg()),
                                           scratch.best_range, kBodyDepthM, &max_elevation_deg)
                              : std::vector<float>();
  const std::vector<Cluster> legs =
      LegCandidates(cloud, o, ls_low, ls_high, trunks, &scratch, &leg_layer);
  const std::vector<float> leg_range = LayerRanges(leg_layer, scratch.best_range.size());

  // Matching: each trunk centroid with the leg centroids within leg_match_radius_m of it, or
  // none where something nearer hides the legs.
  std::vector<Detection> people;
  const float radius = static_cast<float>(o.leg_match_radius_m());
  for (const Cluster& trunk : trunks) {
    int near_legs = 0;
    for (const Cluster& leg : legs) {
      near_legs += (leg.centroid - trunk.centroid).norm() <= radius ? LegCount(leg, o) : 0;
    }
    if (near_legs < o.min_leg_clusters()) {
      if (!o.hidden_legs() || tops.empty() || !LegsHidden(trunk, trunk_layer, leg_range) ||
          !TallOver(trunk, trunk_layer, tops, static_cast<float>(o.trunk_min_top_m()))) {
        continue;
      }
    } else if (!tops.empty() &&
               !TallEnough(trunk, trunk_layer, tops, cloud, max_elevation_deg, o)) {
      continue;
    }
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
