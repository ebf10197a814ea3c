#include "server/objects/object_layer.h"

#include <algorithm>
#include <limits>

namespace paintbrush::server {

ObjectLayer::ObjectLayer(proto::ObjectLayerOptions options) : options_(std::move(options)) {}

bool ObjectLayer::IsMoving(const std::string& label) const {
  return std::find(options_.moving_labels().begin(), options_.moving_labels().end(), label) !=
         options_.moving_labels().end();
}

void ObjectLayer::AddDetections(const std::vector<objects::Detection>& detections,
                                const Eigen::Isometry3d& T_W_S, int64_t stamp_ns) {
  latest_ns_ = std::max(latest_ns_, stamp_ns);
  for (const objects::Detection& d : detections) {
    const Eigen::Vector3d p_S(d.position_S.x(), d.position_S.y(), 0.0);
    const Eigen::Vector2d p_W = (T_W_S * p_S).head<2>();
    if (IsMoving(d.label)) {
      AddMoving(d.label, p_W, stamp_ns);
    } else {
      AddStatic(d.label, p_W, d.top_layer_hit, stamp_ns);
    }
  }
}

void ObjectLayer::AddStatic(const std::string& label, const Eigen::Vector2d& p_W,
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
    }
    return;
  }
  if (best == nullptr) {
    LayerObject o;
    o.id = next_id_++;
    o.label = label;
    o.position_W = p_W;
    o.hits = 1;
    o.first_seen_ns = o.last_seen_ns = stamp_ns;
    static_.push_back(o);
    return;
  }
  best->hits += 1;
  best->position_W += (p_W - best->position_W) / best->hits;  // running mean
  best->last_seen_ns = stamp_ns;
  best->occupied = false;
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
  if (!o.moving) return o.hits >= options_.min_hits();
  return 1e-9 * static_cast<double>(now_ns - o.last_seen_ns) <= options_.track_timeout_s();
}

std::vector<LayerObject> ObjectLayer::Objects(int64_t now_ns) const {
  const int64_t now = now_ns == 0 ? latest_ns_ : now_ns;
  std::vector<LayerObject> out;
  for (const LayerObject& o : static_) {
    if (Live(o, now)) out.push_back(o);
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

}  // namespace paintbrush::server
