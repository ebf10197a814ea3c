// MapServer's object layer: robots' detections (checked at the edge, then placed with the sensor's
// pose) and, as an option, the detectors run on the glasses' depth frames go into one layer
// (server/objects/); snapshots of it for the objects stream at a bounded rate; its state for the
// map folder's snapshots; the queries "nearest CLASS to member M" and "objects of CLASS within R
// metres"; the markers views draw.
#include <algorithm>
#include <cmath>
#include <cstdio>

#include "common/frame_codec.h"
#include "common/objects/detector_options.h"
#include "common/options.h"
#include "server/map_server.h"
#include "server/semantics/class_name.h"

namespace paintbrush::server {
namespace {

std::string Metres(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f", value);
  return text;
}

// Detections as the layer takes them: positions back in the level sensor frame of the scan.
std::vector<objects::Detection> SensorFrameDetections(const proto::Detections& in,
                                                      const Eigen::Isometry3d& T_W_S) {
  const Eigen::Isometry3d T_S_W = T_W_S.inverse();
  std::vector<objects::Detection> out;
  out.reserve(in.detections_size());
  for (const proto::Detection& d : in.detections()) {
    objects::Detection detection;
    detection.label = d.class_name();
    const Eigen::Vector3d p_W(d.position_w(0), d.position_w(1), d.position_w(2));
    detection.position_S = (T_S_W * p_W).head<2>().cast<float>();
    detection.width_m = d.size_m();
    detection.parts = d.parts();
    detection.top_layer_hit = d.top_layer_hit();
    out.push_back(std::move(detection));
  }
  return out;
}

// How sure the layer is of an object: one half at min_hits sightings, towards 1 with more.
float LayerConfidence(const LayerObject& o, int min_hits) {
  return static_cast<float>(o.hits) / static_cast<float>(o.hits + std::max(1, min_hits));
}

proto::LayerObject ObjectToProto(const LayerObject& o, int min_hits, double distance_m) {
  proto::LayerObject out;
  out.set_id(o.id);
  out.set_class_name(o.label);
  out.add_position_w(o.position_W.x());
  out.add_position_w(o.position_W.y());
  if (o.moving) {
    out.add_velocity_w(o.velocity_W.x());
    out.add_velocity_w(o.velocity_W.y());
  }
  out.set_confidence(LayerConfidence(o, min_hits));
  out.set_first_seen_ns(o.first_seen_ns);
  out.set_last_seen_ns(o.last_seen_ns);
  out.set_hits(static_cast<uint32_t>(std::max(0, o.hits)));
  out.set_moving(o.moving);
  out.set_occupied(o.occupied);
  out.set_distance_m(distance_m);
  return out;
}

// The level sensor frame of a camera: at the camera, z up, x along its optical axis's heading.
Eigen::Isometry3d LevelFrameOf(const Eigen::Isometry3d& T_W_C) {
  const Eigen::Vector3d axis_W = T_W_C.linear().col(2);
  const double yaw = std::atan2(axis_W.y(), axis_W.x());
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_W_S.translation() = T_W_C.translation();
  return T_W_S;
}

proto::PersistedLayerObject PersistedObject(const LayerObject& o) {
  proto::PersistedLayerObject out;
  out.set_id(o.id);
  out.set_class_name(o.label);
  out.set_x_w(o.position_W.x());
  out.set_y_w(o.position_W.y());
  out.set_vx_w(o.velocity_W.x());
  out.set_vy_w(o.velocity_W.y());
  out.set_hits(o.hits);
  out.set_first_seen_ns(o.first_seen_ns);
  out.set_last_seen_ns(o.last_seen_ns);
  out.set_moving(o.moving);
  out.set_occupied(o.occupied);
  out.set_confidence(o.confidence);
  return out;
}

LayerObject LayerObjectFrom(const proto::PersistedLayerObject& in) {
  LayerObject o;
  o.id = in.id();
  o.label = in.class_name();
  o.position_W = {in.x_w(), in.y_w()};
  o.velocity_W = {in.vx_w(), in.vy_w()};
  o.hits = in.hits();
  o.first_seen_ns = in.first_seen_ns();
  o.last_seen_ns = in.last_seen_ns();
  o.moving = in.moving();
  o.occupied = in.occupied();
  o.confidence = in.confidence();
  return o;
}

}  // namespace

Result<proto::ObjectsOptions> LoadServerDetectorOptions(
    const proto::ServerObjectsOptions& options) {
  std::string path = options.detectors_config();
  if (!path.empty() && path.front() != '/') path = ProjectRoot() + "/" + path;
  Result<proto::ObjectsOptions> loaded =
      path.empty() ? objects::CompleteObjectsOptions(objects::DefaultObjectsOptions())
                   : objects::LoadObjectsOptions(path);
  if (!loaded.ok()) {
    return Status(loaded.status().code(),
                  "server option objects.detectors_config: " + loaded.status().message());
  }
  if (Result<objects::ObjectDetectors> d = objects::ObjectDetectors::Create(*loaded); !d.ok()) {
    return Status(d.status().code(),
                  "server option objects.detectors_config: " + d.status().message());
  }
  return loaded;
}

Status ValidateServerObjectsOptions(const proto::ServerObjectsOptions& o) {
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "server option objects." + field + " " + why);
  };
  if (o.publish_period_ms() < 0) return bad("publish_period_ms", "must be >= 0");
  if (o.frame_cloud_step_px() < 1 || o.frame_cloud_step_px() > 64)
    return bad("frame_cloud_step_px", "must be in 1..64");
  if (!std::isfinite(o.floor_z_m())) return bad("floor_z_m", "must be finite");
  return LoadServerDetectorOptions(o).status();
}

void MapServer::InitObjects() {
  // Options passed ValidateServerOptions(), so the file loads and the detectors build.
  const proto::ObjectsOptions options = LoadServerDetectorOptions(options_.objects()).value();
  objects_.detectors.emplace(objects::ObjectDetectors::Create(options).value());
  const proto::ObjectsOptions& completed = objects_.detectors->options();
  for (const auto& h : completed.height()) objects_.classes.insert(h.label());
  for (const auto& a : completed.angle()) objects_.classes.insert(a.label());
  for (const auto& d : completed.depth()) objects_.classes.insert(d.label());
  objects_.layer.emplace(completed.layer());
}

Status MapServer::ApplyDetections(const ClientKey& who, const proto::Detections& in) {
  if (Status s = Permit(who, Action::kDetections); !s.ok()) return s;
  if (Status s = admission_.AdmitDetections(who.client_id); !s.ok()) return Refuse(s);
  // The detectors' classes never change after InitObjects: read without the lock.
  if (Status s = admission_.CheckDetections(in, objects_.classes); !s.ok()) return Refuse(s);
  // Acknowledged only once journaled: each scan is in the snapshot's layer or the new journal.
  const std::shared_lock change(journaled_changes_mutex_);
  const Status placed = PlaceDetections(who, in);
  if (Status s = JournalDetections(who, in); !s.ok()) return Refuse(s);
  return placed;
}

Status MapServer::PlaceDetections(const ClientKey& who, const proto::Detections& in) {
  const Eigen::Isometry3d T_W_S = PoseFromProto(in.t_w_s()).value();  // checked at the edge
  const std::vector<objects::Detection> found = SensorFrameDetections(in, T_W_S);
  {
    std::lock_guard lock(clients_mutex_);
    auto session = sessions_.find(who.session_id);
    if (session != sessions_.end()) {
      auto member = session->second.find(who.client_id);
      if (member != session->second.end()) member->second.T_W_C_latest = T_W_S;
    }
  }
  std::lock_guard lock(objects_mutex_);
  objects_.layer->AddDetections(found, T_W_S, in.stamp_ns());
  ++objects_.detections_applied;
  ++objects_.version;
  objects_.latest_stamp_ns = std::max(objects_.latest_stamp_ns, in.stamp_ns());
  return Status(StatusCode::kOk, std::to_string(found.size()) + " detections of scan " +
                                     std::to_string(in.scan_index()) +
                                     " applied; the layer holds " +
                                     std::to_string(objects_.layer->Objects().size()) + " objects");
}

void MapServer::CaptureObjectLayer(proto::PersistedObjectLayer* out) const {
  std::lock_guard lock(objects_mutex_);
  const ObjectLayer::State state = objects_.layer->Saved();
  for (const LayerObject& o : state.static_objects) *out->add_static_objects() = PersistedObject(o);
  for (const LayerObject& o : state.tracks) *out->add_tracks() = PersistedObject(o);
  out->set_next_id(state.next_id);
  out->set_latest_ns(state.latest_ns);
  out->set_detections_applied(objects_.detections_applied);
  out->set_latest_stamp_ns(objects_.latest_stamp_ns);
}

void MapServer::RestoreObjectLayer(const proto::PersistedObjectLayer& in) {
  ObjectLayer::State state;
  for (const proto::PersistedLayerObject& o : in.static_objects())
    state.static_objects.push_back(LayerObjectFrom(o));
  for (const proto::PersistedLayerObject& o : in.tracks())
    state.tracks.push_back(LayerObjectFrom(o));
  state.next_id = std::max<uint32_t>(1, in.next_id());
  state.latest_ns = in.latest_ns();
  std::lock_guard lock(objects_mutex_);
  objects_.layer->Restore(std::move(state));
  objects_.detections_applied = in.detections_applied();
  objects_.latest_stamp_ns = in.latest_stamp_ns();
  ++objects_.version;  // the restored layer goes out on the objects stream
}

std::optional<proto::ObjectLayer> MapServer::TakeObjectLayerUpdate() {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(objects_mutex_);
  if (objects_.version == objects_.published_version) return std::nullopt;
  if (now - objects_.last_published <
      std::chrono::milliseconds(options_.objects().publish_period_ms())) {
    return std::nullopt;
  }
  proto::ObjectLayer snapshot;
  const int min_hits = objects_.detectors->options().layer().min_hits();
  for (const LayerObject& o : objects_.layer->Objects()) {
    *snapshot.add_objects() = ObjectToProto(o, min_hits, 0.0);
  }
  snapshot.set_stamp_ns(objects_.latest_stamp_ns);
  snapshot.set_version(objects_.version);
  snapshot.set_detections_applied(objects_.detections_applied);
  objects_.published_version = objects_.version;
  objects_.last_published = now;
  ++objects_.snapshots;
  return snapshot;
}

Result<Eigen::Vector3d> MapServer::MemberPosition(const ClientKey& who,
                                                  const std::string& member) const {
  std::lock_guard lock(clients_mutex_);
  const Member* found = nullptr;
  if (auto session = sessions_.find(who.session_id); session != sessions_.end()) {
    if (auto it = session->second.find(member); it != session->second.end()) found = &it->second;
  }
  if (found == nullptr) {
    return Status(StatusCode::kNotFound,
                  "session '" + who.session_id + "' has no member '" + member + "'");
  }
  if (!found->T_W_C_latest) {
    return Status(StatusCode::kNotFound, "member '" + member + "' has sent no pose yet");
  }
  return Eigen::Vector3d(found->T_W_C_latest->translation());
}

Status MapServer::ApplyObjectQuery(const ClientKey& who, const proto::ObjectQuery& query,
                                   std::vector<proto::LayerObject>* found) {
  const bool nearest = query.has_nearest();
  if (!nearest && !query.has_within()) return {StatusCode::kInvalidArgument, "the query is empty"};
  const std::string& label = nearest ? query.nearest().class_name() : query.within().class_name();
  const std::string& named = nearest ? query.nearest().member() : query.within().member();
  const std::string member = named.empty() ? who.client_id : named;
  const double radius = nearest ? 0.0 : query.within().radius_m();
  if (!objects_.classes.count(label)) {
    return {StatusCode::kInvalidArgument,
            "the object layer has no class " + semantics::QuotedForMessage(label)};
  }
  if (!nearest && !(radius > 0 && radius <= 1000)) {
    return {StatusCode::kInvalidArgument, "radius " + Metres(radius) + " m is not in (0, 1000]"};
  }
  Result<Eigen::Vector3d> at = MemberPosition(who, member);
  if (!at.ok()) return at.status();
  const Eigen::Vector2d at_W = at->head<2>();
  std::vector<LayerObject> hits;
  int min_hits = 0;
  {
    std::lock_guard lock(objects_mutex_);
    min_hits = objects_.detectors->options().layer().min_hits();
    if (nearest) {
      if (auto o = objects_.layer->Nearest(label, at_W)) hits.push_back(*o);
    } else {
      hits = objects_.layer->Within(label, at_W, radius);
    }
  }
  if (nearest && hits.empty()) {
    return {StatusCode::kNotFound, "the object layer holds no " + label};
  }
  std::string text = nearest ? "nearest " + label + " to " + member + ":"
                             : std::to_string(hits.size()) + " " + label + " within " +
                                   Metres(radius) + " m of " + member + ":";
  for (size_t i = 0; i < hits.size(); ++i) {
    const double distance = (hits[i].position_W - at_W).norm();
    if (found != nullptr) found->push_back(ObjectToProto(hits[i], min_hits, distance));
    if (i < 10) {
      text += " " + label + " " + std::to_string(hits[i].id) + " at (" +
              Metres(hits[i].position_W.x()) + ", " + Metres(hits[i].position_W.y()) + ") " +
              Metres(distance) + " m" + (i + 1 < hits.size() ? ";" : "");
    }
  }
  if (hits.size() > 10) text += " ...";
  return {StatusCode::kOk, text};
}

void MapServer::DetectOnFrame(const RgbdFrame& frame) {
  if (!options_.objects().detect_on_frames() || frame.depth_m.empty()) return;
  Stopwatch watch;
  const Eigen::Isometry3d T_W_S = LevelFrameOf(frame.T_W_C);
  const Eigen::Isometry3d T_S_C = T_W_S.inverse() * frame.T_W_C;
  const float sensor_height =
      static_cast<float>(frame.T_W_C.translation().z() - options_.objects().floor_z_m());
  const int step = options_.objects().frame_cloud_step_px();
  const PinholeCamera& c = frame.camera;
  std::vector<Eigen::Vector3f> points_S;
  for (int v = 0; v < frame.depth_m.rows; v += step) {
    const float* row = frame.depth_m.ptr<float>(v);
    for (int u = 0; u < frame.depth_m.cols; u += step) {
      const float z = row[u];
      if (!(z > 0) || !std::isfinite(z)) continue;
      const Eigen::Vector3d p_C((u - c.cx) / c.fx * z, (v - c.cy) / c.fy * z, z);
      points_S.push_back((T_S_C * p_C).cast<float>());
    }
  }
  if (!(sensor_height > 0)) return;  // a camera under the floor sees no objects on it
  const std::vector<objects::Detection> found =
      objects_.detectors->Detect(objects::MakeLevelCloud(points_S, sensor_height), {T_W_S});
  timings_.Add("detect_on_frame", watch.ElapsedMs());
  std::lock_guard lock(objects_mutex_);
  objects_.layer->AddDetections(found, T_W_S, frame.stamp_ns);
  ++objects_.version;
  objects_.latest_stamp_ns = std::max(objects_.latest_stamp_ns, frame.stamp_ns);
}

std::vector<ObjectMarker> MapServer::ObjectMarkersFor(
    const ViewSettings& settings, const std::vector<proto::ClassInfo>& classes) const {
  const bool highlight = ShowsHighlight(settings.content);
  std::set<std::string> highlighted;
  for (const proto::ClassInfo& c : classes) {
    if (settings.highlight.count(static_cast<semantics::ClassId>(c.id()))) {
      highlighted.insert(c.name());
    }
  }
  std::vector<ObjectMarker> markers;
  std::lock_guard lock(objects_mutex_);
  for (const LayerObject& o : objects_.layer->Objects()) {
    ObjectMarker m;
    m.label = o.label;
    m.centre_W = {o.position_W.x(), o.position_W.y(), options_.objects().floor_z_m() + 0.02};
    m.radius_m = o.label == "door" ? 0.45 : 0.3;
    m.grey = highlight && !highlighted.count(o.label);
    markers.push_back(std::move(m));
  }
  return markers;
}

void MapServer::FillObjectStats(proto::ServerStats* stats) const {
  std::lock_guard lock(objects_mutex_);
  stats->set_detections_applied(objects_.detections_applied);
  stats->set_layer_objects(objects_.layer->Objects().size());
  stats->set_layer_snapshots(objects_.snapshots);
}

}  // namespace paintbrush::server
