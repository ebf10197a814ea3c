// The map's object layer: detections of the structural detectors (common/objects/) from any
// client, placed in the map frame with the client's pose, become layer objects. Static objects
// (doors, chairs) are merged over repeated detections and enter the layer after min_hits; moving
// ones (people) are tracked from scan to scan with a constant-velocity prediction. A rise over a
// known seat (the angle segmentation's top layer) marks it occupied: someone sits there. Given
// the scan's cloud, a static object's confidence grows with each sighting and decays with each
// scan that shows its place without it (seen through a chair's place, a surface in a doorway);
// objects whose confidence falls below min_confidence leave the layer.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/objects/detection.h"
#include "common/objects/level_cloud.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::server {

// One object of the layer. Plain value type.
struct LayerObject {
  uint32_t id = 0;  // stable for the object's life (a track id for moving objects)
  std::string label;
  Eigen::Vector2d position_W = Eigen::Vector2d::Zero();  // map frame, on the floor
  Eigen::Vector2d velocity_W = Eigen::Vector2d::Zero();  // moving objects only
  int hits = 0;
  int64_t first_seen_ns = 0, last_seen_ns = 0;
  bool moving = false;
  bool occupied = false;  // a seat whose last sighting showed someone on it
  float confidence = 0;   // static objects: grows with sightings, decays with empty views
};

// NOT thread safe: the owner serialises calls (the server holds it under its own lock).
class ObjectLayer {
 public:
  // `options` completed as CompleteObjectsOptions does (their `layer` field).
  explicit ObjectLayer(proto::ObjectLayerOptions options);

  // One scan's detections (level sensor frame S) with the sensor's pose T_W_S at `stamp_ns`.
  void AddDetections(const std::vector<objects::Detection>& detections,
                     const Eigen::Isometry3d& T_W_S, int64_t stamp_ns);
  // The same, and the static objects whose place `cloud` (the scan the detections came from, in
  // the level sensor frame) shows without them lose confidence.
  void AddScan(const std::vector<objects::Detection>& detections, const Eigen::Isometry3d& T_W_S,
               int64_t stamp_ns, const objects::LevelCloud& cloud);

  // The layer: confirmed static objects and live tracks (tracks not seen for track_timeout_s
  // before `now_ns` are left out; now_ns = 0: the latest stamp added).
  std::vector<LayerObject> Objects(int64_t now_ns = 0) const;
  // The layer's objects of `label` within `radius_m` of `point_W`, nearest first.
  std::vector<LayerObject> Within(const std::string& label, const Eigen::Vector2d& point_W,
                                  double radius_m, int64_t now_ns = 0) const;
  // The layer's object of `label` nearest to `point_W`, if any.
  std::optional<LayerObject> Nearest(const std::string& label, const Eigen::Vector2d& point_W,
                                     int64_t now_ns = 0) const;

  // Everything the layer merges on (candidates below min_hits and tracks included): a layer
  // restored from it goes on as this one would. Plain value type.
  struct State {
    std::vector<LayerObject> static_objects, tracks;
    uint32_t next_id = 1;
    int64_t latest_ns = 0;
  };
  State Saved() const;
  // Replaces the layer with `state` (as Saved() gave it).
  void Restore(State state);

 private:
  bool IsMoving(const std::string& label) const;
  // The static object it continues, or null; adds or updates it. Returns it (null for a rise
  // over a seat not yet known).
  LayerObject* AddStatic(const std::string& label, const Eigen::Vector2d& p_W, bool top_layer_hit,
                         int64_t stamp_ns);
  bool IsOpening(const std::string& label) const;
  // Decays the static objects `cloud` shows missing, except those in `seen`.
  void DecayUnseen(const objects::LevelCloud& cloud, const Eigen::Isometry3d& T_W_S,
                   const std::vector<const LayerObject*>& seen);
  std::vector<const LayerObject*> Add(const std::vector<objects::Detection>& detections,
                                      const Eigen::Isometry3d& T_W_S, int64_t stamp_ns);
  void AddMoving(const std::string& label, const Eigen::Vector2d& p_W, int64_t stamp_ns);
  bool Live(const LayerObject& o, int64_t now_ns) const;
  // Whether a live static object of the same label within min_spacing_m has more hits (or as
  // many and an older id).
  bool Outranked(const LayerObject& o, int64_t now_ns) const;

  proto::ObjectLayerOptions options_;
  std::vector<LayerObject> static_, tracks_;
  uint32_t next_id_ = 1;
  int64_t latest_ns_ = 0;
};

}  // namespace paintbrush::server
