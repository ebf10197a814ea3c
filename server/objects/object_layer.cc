#include "server/objects/object_layer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace paintbrush::server {

ObjectLayer::ObjectLayer(proto::ObjectLayerOptions options) : options_(std::move(options)) {}

bool ObjectLayer::IsMoving(const std::string& label) const {
  return std::find(options_.moving_labels().begin(), options_.moving_labels().end(), label) !=
         options_.moving_labels().end();
}

bool ObjectLayer::IsOpening(const std::string& label) const {
  return std::find(options_.opening_labels().begin(), options_.opening_labels().end(), label) !=
         options_.opening_labels().end();
}

std::vector<const LayerObject*> ObjectLayer::Add(const std::vector<objects::Detection>& detections,
                                                 const Eigen::Isometry3d& T_W_S, int64_t stamp_ns) {
  latest_ns_ = std::max(latest_ns_, stamp_ns);
  // Ids while detections come in: the static list may grow (and move) meanwhile.
  std::vector<uint32_t> seen_ids;
  for (const objects::Detection& d : detections) {
    const Eigen::Vector3d p_S(d.position_S.x(), d.position_S.y(), 0.0);
    const Eigen::Vector2d p_W = (T_W_S * p_S).head<2>();
    if (IsMoving(d.label)) {
      AddMoving(d.label, p_W, stamp_ns);
    } else if (const LayerObject* o = AddStatic(d.label, p_W, d.top_layer_hit, stamp_ns)) {
      seen_ids.push_back(o->id);
    }
  }
  std::vector<const LayerObject*> seen;
  for (const LayerObject& o : static_) {
    if (std::find(seen_ids.begin(), seen_ids.end(), o.id) != seen_ids.end()) seen.push_back(&o);
  }
  return seen;
}

void ObjectLayer::AddDetections(const std::vector<objects::Detection>& detections,
                                const Eigen::Isometry3d& T_W_S, int64_t stamp_ns) {
  Add(detections, T_W_S, stamp_ns);
}

void ObjectLayer::AddScan(const std::vector<objects::Detection>& detections,
                          const Eigen::Isometry3d& T_W_S, int64_t stamp_ns,
                          const objects::LevelCloud& cloud) {
  DecayUnseen(cloud, T_W_S, Add(detections, T_W_S, stamp_ns));
}

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
constexpr int kBinsPerTurn = 360;  // the cloud's returns by whole degree of azimuth
constexpr float kSolidBottomM = 0.1f, kSolidTopM = 1.0f;      // a chair's heights
constexpr float kOpeningBottomM = 0.1f, kOpeningTopM = 2.0f;  // a doorway's
constexpr float kHalfWidthM = 0.15f;  // of the place looked at, across the line of sight
constexpr float kDepthM = 0.3f;       // returns this near the place's range are at the place
constexpr int kMinReturns = 3;        // returns a judgement needs

// What the returns towards a place show. Plain value type.
struct PlaceView {
  int at = 0, beyond = 0, before = 0;
};

PlaceView ViewOf(const std::vector<std::vector<int>>& bins, const objects::LevelCloud& cloud,
                 const Eigen::Vector2f& p_S, bool opening) {
  PlaceView view;
  const float range = p_S.norm();
  float azimuth = static_cast<float>(std::atan2(p_S.y(), p_S.x()) * kDegPerRad);
  if (azimuth < 0) azimuth += 360;
  const float half_deg = static_cast<float>(std::atan2(kHalfWidthM, range) * kDegPerRad);
  const float bottom = opening ? kOpeningBottomM : kSolidBottomM;
  const float top = opening ? kOpeningTopM : kSolidTopM;
  for (int b = static_cast<int>(std::floor(azimuth - half_deg));
       b <= static_cast<int>(std::floor(azimuth + half_deg)); ++b) {
    for (int i : bins[(b % kBinsPerTurn + kBinsPerTurn) % kBinsPerTurn]) {
      const objects::CloudPoint& q = cloud.points[i];
      if (q.height_m < bottom || q.height_m > top) continue;
      if (std::abs(q.azimuth_deg - azimuth) > half_deg &&
          std::abs(std::abs(q.azimuth_deg - azimuth) - 360) > half_deg) {
        continue;
      }
      view.before += q.range_xy_m < range - kDepthM;
      view.at += std::abs(q.range_xy_m - range) <= kDepthM;
      view.beyond += q.range_xy_m > range + kDepthM;
    }
  }
  return view;
}

}  // namespace

void ObjectLayer::DecayUnseen(const objects::LevelCloud& cloud, const Eigen::Isometry3d& T_W_S,
                              const std::vector<const LayerObject*>& seen) {
  std::vector<std::vector<int>> bins(kBinsPerTurn);
  for (size_t i = 0; i < cloud.points.size(); ++i) {
    bins[std::min(kBinsPerTurn - 1, static_cast<int>(cloud.points[i].azimuth_deg))].push_back(
        static_cast<int>(i));
  }
  const Eigen::Isometry3d T_S_W = T_W_S.inverse();
  for (LayerObject& o : static_) {
    if (std::find(seen.begin(), seen.end(), &o) != seen.end()) continue;
    const Eigen::Vector2f p_S =
        (T_S_W * Eigen::Vector3d(o.position_W.x(), o.position_W.y(), 0)).head<2>().cast<float>();
    const float range = p_S.norm();
    if (range < options_.view_min_range_m() || range > options_.view_max_range_m()) continue;
    const bool opening = IsOpening(o.label);
    const PlaceView view = ViewOf(bins, cloud, p_S, opening);
    if (view.before > 0) continue;  // hidden, or partly: no judgement
    const bool missing = opening ? view.at >= kMinReturns && view.beyond == 0
                                 : view.beyond >= kMinReturns && view.at == 0;
    if (missing) o.confidence *= static_cast<float>(1 - options_.miss_decay());
  }
}

LayerObject* ObjectLayer::AddStatic(const std::string& label, const Eigen::Vector2d& p_W,
                                    bool top_layer_hit, int64_t stamp_ns) {
  LayerObject* best = nullptr;
  double best_distance = options_.merge_radius_m();
  for (LayerObject& o : static_) {
    const double distance = (o.position_W - p_W).norm();
    if (o.label == label && distance <= best_distance) {
      best = &o;
      best_distance = distance;
    }
  }
  // A candidate taller than its class only counts on a seat already known: someone sits there.
  if (top_layer_hit) {
    if (best != nullptr && label == options_.seat_label() && best->hits >= options_.min_hits()) {
      best->occupied = true;
      best->last_seen_ns = stamp_ns;
      return best;
    }
    return nullptr;
  }
  if (best == nullptr) {
    LayerObject o;
    o.id = next_id_++;
    o.label = label;
    o.position_W = p_W;
    o.hits = 1;
    o.confidence = static_cast<float>(options_.hit_gain());
    o.first_seen_ns = o.last_seen_ns = stamp_ns;
    static_.push_back(o);
    return &static_.back();
  }
  best->hits += 1;
  best->position_W += (p_W - best->position_W) / best->hits;  // running mean
  best->confidence += static_cast<float>(options_.hit_gain()) * (1 - best->confidence);
  best->last_seen_ns = stamp_ns;
  best->occupied = false;
  return best;
}

void ObjectLayer::AddMoving(const std::string& label, const Eigen::Vector2d& p_W,
                            int64_t stamp_ns) {
  LayerObject* best = nullptr;
  double best_distance = options_.track_gate_m();
  for (LayerObject& t : tracks_) {
    if (t.label != label || !Live(t, stamp_ns) || t.last_seen_ns == stamp_ns) continue;
    const double dt = 1e-9 * static_cast<double>(stamp_ns - t.last_seen_ns);
    const double distance = (t.position_W + dt * t.velocity_W - p_W).norm();
    if (distance <= best_distance) {
      best = &t;
      best_distance = distance;
    }
  }
  if (best == nullptr) {
    LayerObject t;
    t.id = next_id_++;
    t.label = label;
    t.position_W = p_W;
    t.hits = 1;
    t.first_seen_ns = t.last_seen_ns = stamp_ns;
    t.moving = true;
    tracks_.push_back(t);
    return;
  }
  const double dt = 1e-9 * static_cast<double>(stamp_ns - best->last_seen_ns);
  if (dt > 0) {  // a smoothed velocity keeps single-scan jitter from dominating
    best->velocity_W = 0.5 * best->velocity_W + 0.5 * (p_W - best->position_W) / dt;
  }
  best->position_W = p_W;
  best->hits += 1;
  best->last_seen_ns = stamp_ns;
  // Dead tracks are pruned as new ones come in, so the list stays as long as the live ones.
  std::erase_if(tracks_, [&](const LayerObject& o) { return !Live(o, stamp_ns); });
}

bool ObjectLayer::Live(const LayerObject& o, int64_t now_ns) const {
  if (!o.moving) return o.hits >= options_.min_hits() && o.confidence >= options_.min_confidence();
  return 1e-9 * static_cast<double>(now_ns - o.last_seen_ns) <= options_.track_timeout_s();
}

bool ObjectLayer::Outranked(const LayerObject& o, int64_t now_ns) const {
  const double spacing = options_.min_spacing_m();
  if (spacing <= 0) return false;
  for (const LayerObject& other : static_) {
    if (&other == &o || other.label != o.label || !Live(other, now_ns)) continue;
    if ((other.position_W - o.position_W).norm() >= spacing) continue;
    if (other.hits > o.hits || (other.hits == o.hits && other.id < o.id)) return true;
  }
  return false;
}

std::vector<LayerObject> ObjectLayer::Objects(int64_t now_ns) const {
  const int64_t now = now_ns == 0 ? latest_ns_ : now_ns;
  std::vector<LayerObject> out;
  for (const LayerObject& o : static_) {
    if (Live(o, now) && !Outranked(o, now)) out.push_back(o);
  }
  for (const LayerObject& t : tracks_) {
    if (Live(t, now)) out.push_back(t);
  }
  return out;
}

std::vector<LayerObject> ObjectLayer::Within(const std::string& label,
                                             const Eigen::Vector2d& point_W, double radius_m,
                                             int64_t now_ns) const {
  std::vector<LayerObject> out;
  for (const LayerObject& o : Objects(now_ns)) {
    if (o.label == label && (o.position_W - point_W).norm() <= radius_m) out.push_back(o);
  }
  std::sort(out.begin(), out.end(), [&](const LayerObject& a, const LayerObject& b) {
    return (a.position_W - point_W).norm() < (b.position_W - point_W).norm();
  });
  return out;
}

std::optional<LayerObject> ObjectLayer::Nearest(const std::string& label,
                                                const Eigen::Vector2d& point_W,
                                                int64_t now_ns) const {
  std::vector<LayerObject> near =
      Within(label, point_W, std::numeric_limits<double>::infinity(), now_ns);
  if (near.empty()) return std::nullopt;
  return near.front();
}

ObjectLayer::State ObjectLayer::Saved() const { return {static_, tracks_, next_id_, latest_ns_}; }

void ObjectLayer::Restore(State state) {
  static_ = std::move(state.static_objects);
  tracks_ = std::move(state.tracks);
  next_id_ = state.next_id;
  latest_ns_ = state.latest_ns;
}

}  // namespace paintbrush::server
