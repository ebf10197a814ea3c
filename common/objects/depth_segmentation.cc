#include "common/objects/depth_segmentation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "common/objects/detector_options.h"
#include "common/objects/scan_layers.h"

namespace paintbrush::objects {
namespace {

float Cross(const Eigen::Vector2f& a, const Eigen::Vector2f& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Whether `p` lies beyond the line through a and b, seen from the sensor at the origin.
bool Behind(const Eigen::Vector2f& p, const Eigen::Vector2f& a, const Eigen::Vector2f& b) {
  const Eigen::Vector2f ab = b - a;
  return Cross(ab, p - a) * Cross(ab, -a) < 0;
}

// The gap search of one cluster end: from layer point `from`, walking `direction` (+1: on in
// azimuth, −1: back), the points whose distance from it is within [min_width, max_width] with
// every layer point passed lying behind the line joining the two (seen through the gap); of
// those, the nearest to the sensor (a jamb stands in front of what is seen through the opening,
// such as the open leaf), among those with something seen at least `min_depth_behind` beyond the
// line or nothing seen at all. −1 when none lies within the angle such a gap can span.
int FindGapEnd(const std::vector<LayerPoint>& layer, int from, int direction, float min_width,
               float max_width, float max_range, float min_depth_behind) {
  const int n = static_cast<int>(layer.size());
  const Eigen::Vector2f a = layer[from].xy_S;
  const float range = a.norm();
  if (range > max_range || range <= 0) return -1;
  // The farthest round a gap of max_width can end, as the cosine of the angle from a: within
  // asin(max_width / range), or anywhere up to the opposite direction from an end nearer than
  // max_width (a doorway the sensor is about to pass spans more than a right angle).
  const float sine = max_width / range;
  const float min_cosine = sine < 1 ? std::sqrt(1 - sine * sine) - 1e-3f : -1.0f;
  int best = -1;
  for (int k = 1; k < n; ++k) {
    const int j = ((from + direction * k) % n + n) % n;
    const Eigen::Vector2f b = layer[j].xy_S;
    if (a.dot(b) < min_cosine * range * layer[j].range_xy_m) break;
    if (direction * Cross(a, b) < 0) break;  // past the opposite direction
    if (best >= 0 && layer[j].range_xy_m >= layer[best].range_xy_m) continue;
    const float width = (b - a).norm();
    if (width < min_width || width > max_width || layer[j].range_xy_m > max_range) continue;
    bool seen_through = true;
    float deepest = k > 1 ? 0.0f : std::numeric_limits<float>::infinity();
    const Eigen::Vector2f normal = Eigen::Vector2f(-(b - a).y(), (b - a).x()) / width;
    for (int m = 1; m < k && seen_through; ++m) {
      const Eigen::Vector2f p = layer[((from + direction * m) % n + n) % n].xy_S;
      seen_through = Behind(p, a, b);
      deepest = std::max(deepest, std::abs((p - a).dot(normal)));
    }
    if (seen_through && deepest >= min_depth_behind) best = j;
  }
  return best;
}

// Depth (on XY) around a layer point whose returns count as the same structure; the steps
// either side of a gap's end that are searched for its jamb, and how far across (on the
// structure's side) the search reaches at least: near the sensor a jamb's edge spans many steps,
// and its corner step may hold only the low rings' returns.
constexpr float kJambDepthM = 0.15f;
constexpr int kJambBins = 2;
constexpr float kJambWidthM = 0.05f;

// Whether the structure at a gap's end rises to `min_height`, or as high as the sensor sees there.
// `into`: the direction of the steps (+1, −1) from the end into its structure, away from the gap.
// Only steps whose nearest return (`layer_range`) lies within kJambDepthM of the end's range are
// that structure: a step past a desk's corner shows the wall behind it, which is no jamb.
bool IsJamb(const LevelCloud& cloud, const LayerPoint& end, int into, const std::vector<float>& top,
            const std::vector<float>& layer_range, float min_height, float max_elevation_deg) {
  const int bins = static_cast<int>(top.size());
  const float step_m = end.range_xy_m * 2 * std::numbers::pi_v<float> / static_cast<float>(bins);
  const int reach = std::max(kJambBins, static_cast<int>(std::ceil(kJambWidthM / step_m)));
  float highest = -std::numeric_limits<float>::infinity();
  for (int k = -kJambBins; k <= reach; ++k) {
    const int bin = ((end.bin + into * k) % bins + bins) % bins;
    if (std::abs(layer_range[bin] - end.range_xy_m) <= kJambDepthM)
      highest = std::max(highest, top[bin]);
  }
  return highest >=
         std::min(min_height, VisibleHeight(cloud, end.range_xy_m, max_elevation_deg) - 0.1f);
}

// A gap's end at its step's mean range (`mean_range`, as TopHeights gives it): the nearest of a
// step's returns lies short of the surface by the range noise, and so would the door.
Eigen::Vector2f EndPoint(const LayerPoint& p, const std::vector<float>& mean_range) {
  if (mean_range.empty() || mean_range[p.bin] <= 0 || p.range_xy_m <= 0) return p.xy_S;
  return p.xy_S * (mean_range[p.bin] / p.range_xy_m);
}

// Whether the gap a–b is seen across, not edge on: its line and the line of sight to its
// midpoint make an angle whose sine is at least `min_sine`.
bool SeenAcross(const Eigen::Vector2f& a, const Eigen::Vector2f& b, float min_sine) {
  const Eigen::Vector2f middle = 0.5f * (a + b), gap = b - a;
  return std::abs(Cross(gap, middle)) >= min_sine * gap.norm() * middle.norm();
}

// Whether cluster `middle` is a stray of at most kStrayPoints returns seen past an edge between
// `before` and `after` (both nearer than it), which lie within kStrayBridgeM of each other: at a
// jamb's corner a ray grazing the edge reaches the far side and splits the wall's cluster.
constexpr int kStrayPoints = 2;
constexpr float kStrayBridgeM = 0.1f;
bool StrayBetween(const std::vector<LayerPoint>& layer, const Cluster& before,
                  const Cluster& middle, const Cluster& after) {
  if (middle.count > kStrayPoints || (after.first - before.last).norm() > kStrayBridgeM)
    return false;
  const float nearer = std::max(before.last.norm(), after.first.norm());
  const int n = static_cast<int>(layer.size());
  for (int k = 0; k < middle.count; ++k) {
    if (layer[(middle.begin + k) % n].range_xy_m <= nearer) return false;
  }
  return true;
}

// Per layer point, the length (first to last point) of the structure holding it: its cluster,
// or the cluster on the far side of one stray (StrayBetween) if that is longer. One stray only:
// a sparse object in front of a wall (chair legs) interleaves with it again and again.
std::vector<float> ClusterLengths(const std::vector<LayerPoint>& layer,
                                  const std::vector<Cluster>& clusters) {
  const int n = static_cast<int>(layer.size()), m = static_cast<int>(clusters.size());
  const auto own = [&](int k) { return (clusters[k].last - clusters[k].first).norm(); };
  // joined[k]: cluster k continues in cluster k + 2 (cyclically), past a stray.
  std::vector<char> joined(m, 0);
  for (int k = 0; m >= 3 && k < m; ++k) {
    joined[k] = StrayBetween(layer, clusters[k], clusters[(k + 1) % m], clusters[(k + 2) % m]);
  }
  std::vector<float> length(n, 0.0f);
  for (int k = 0; k < m; ++k) {
    float run = own(k);
    if (joined[k]) run = std::max(run, own((k + 2) % m));
    if (joined[(k - 2 + 2 * m) % m]) run = std::max(run, own((k - 2 + 2 * m) % m));
    const Cluster& c = clusters[k];
    for (int p = 0; p < c.count; ++p) length[(c.begin + p) % n] = run;
  }
  return length;
}

}  // namespace

Result<DepthSegmentation> DepthSegmentation::Create(
    const proto::DepthSegmentationOptions& options) {
  proto::DepthSegmentationOptions complete = DefaultDepthSegmentationOptions();
  complete.MergeFrom(options);
  proto::ObjectsOptions check;
  *check.add_depth() = complete;
  if (Status s = ValidateObjectsOptions(check); !s.ok()) return s;
  DepthSegmentation detector;
  detector.options_ = std::move(complete);
  return detector;
}

std::vector<Detection> DepthSegmentation::Detect(const LevelCloud& cloud) const {
  const proto::DepthSegmentationOptions& o = options_;
  LayerScratch scratch;
  const float bottom = static_cast<float>(o.bottom_height_m());
  const float top = static_cast<float>(o.top_height_m());
  const float max_gap = static_cast<float>(o.cluster_max_gap_m());
  std::vector<LayerPoint> layer = ExtractLayer(
      cloud, static_cast<float>(o.horizontal_resolution_deg()),
      [&](const CloudPoint& p) { return p.height_m > bottom && p.height_m < top; }, &scratch);
  float max_elevation_deg = 0;
  std::vector<float> mean_range;
  const std::vector<float> tops =
      o.jamb_min_height_m() > 0
          ? TopHeights(cloud, static_cast<float>(o.horizontal_resolution_deg()), scratch.best_range,
                       kJambDepthM, &max_elevation_deg, &mean_range)
          : std::vector<float>();
  const std::vector<Cluster> clusters = ClusterLayer(layer, max_gap);
  if (clusters.size() < 2) return {};
  const int n = static_cast<int>(layer.size());
  const float min_width = static_cast<float>(o.min_width_m());
  const float max_width = static_cast<float>(o.max_width_m());
  const float max_range = static_cast<float>(o.max_range_m());
  const float min_depth = static_cast<float>(o.min_depth_behind_m());
  const float min_length = static_cast<float>(o.jamb_min_length_m());
  const std::vector<float> lengths = ClusterLengths(layer, clusters);
  const float min_view_sine =
      std::sin(static_cast<float>(o.min_view_angle_deg() * std::numbers::pi / 180));

  // Gaps from each cluster's last point on, and back from each cluster's first point (a door
  // leaf swung against one jamb continues that side's cluster past the jamb).
  std::vector<Detection> objects;
  const auto add = [&](int i, int j, int direction) {
    if (j < 0 || lengths[i] < min_length || lengths[j] < min_length) return;
    if (!tops.empty()) {
      const float h = static_cast<float>(o.jamb_min_height_m());
      if (!IsJamb(cloud, layer[i], -direction, tops, scratch.best_range, h, max_elevation_deg) ||
          !IsJamb(cloud, layer[j], direction, tops, scratch.best_range, h, max_elevation_deg)) {
        return;
      }
    }
    const Eigen::Vector2f a = EndPoint(layer[i], mean_range), b = EndPoint(layer[j], mean_range);
    const Eigen::Vector2f middle = 0.5f * (a + b);
    if (!SeenAcross(a, b, min_view_sine)) return;
    for (const Detection& d : objects) {
      if ((d.position_S - middle).norm() < 0.5f * min_width) return;
    }
    Detection d;
    d.label = o.label();
    d.position_S = middle;
    d.width_m = (b - a).norm();
    objects.push_back(std::move(d));
  };
  for (const Cluster& c : clusters) {
    const int last = (c.begin + c.count - 1) % n;
    add(last, FindGapEnd(layer, last, +1, min_width, max_width, max_range, min_depth), +1);
    add(c.begin, FindGapEnd(layer, c.begin, -1, min_width, max_width, max_range, min_depth), -1);
  }
  return objects;
}

}  // namespace paintbrush::objects
