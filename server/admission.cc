#include "server/admission.h"

#include <algorithm>
#include <cmath>
#include <string_view>

#include "common/frame_codec.h"
#include "common/options.h"
#include "server/semantics/class_name.h"

namespace paintbrush::server {
namespace {
constexpr char kNewClientsLimit[] = "admission.max_new_clients_per_s";
constexpr char kNewClientsPerParticipantLimit[] = "admission.max_new_clients_per_s_per_participant";

constexpr char kDefaultAdmissionText[] = R"pb(
  min_fov_deg: 2
  max_fov_deg: 160
  max_principal_point_outside: 0.5
  max_frame_pixels: 2097152
  max_view_pixels: 2097152
  max_abs_coordinate_m: 100000
  max_stroke_points: 100000
  max_stroke_spacing_m: 20
  max_stroke_length_m: 500
  max_brush_radius_m: 1
  max_label_voxel_visits: 5000000
  label_slice_visits: 40000
  label_slice_labels: 20000
  label_slice_examples: 500
  fusion_slice_ms: 4
  views_wait_for_frame_pixels: 307200
  max_view_requests_per_s_per_client: 30
  max_new_clients_per_s: 20
  max_new_clients_per_s_per_participant: 5
  client_idle_timeout_s: 60
  max_detections_per_message: 256
  max_detection_messages_per_s_per_client: 30
  max_detection_range_m: 50
)pb";

constexpr double kDegPerRad = 180.0 / M_PI;

std::string Num(double value) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", value);
  return text;
}

// The largest angle between the optical axis and the ray of a pixel, over the image's corners
// (a ray's length per unit depth is 1 / cos of it), degrees.
double WidestRayDeg(const PinholeCamera& c) {
  double widest = 0.0;
  for (const double u : {-0.5, c.width - 0.5}) {
    for (const double v : {-0.5, c.height - 0.5}) {
      const double x = (u - c.cx) / c.fx, y = (v - c.cy) / c.fy;
      widest = std::max(widest, std::atan(std::sqrt(x * x + y * y)) * kDegPerRad);
    }
  }
  return widest;
}

}  // namespace

proto::AdmissionOptions DefaultAdmissionOptions() {
  proto::AdmissionOptions options;
  if (!MergeOptionsText(kDefaultAdmissionText, "built-in admission defaults", &options).ok()) {
    std::abort();  // a bug in the constant above, caught by every test
  }
  return options;
}

Status ValidateAdmissionOptions(const proto::AdmissionOptions& o) {
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "server option admission." + field + " " + why);
  };
  if (!(o.min_fov_deg() > 0 && o.min_fov_deg() < o.max_fov_deg()))
    return bad("min_fov_deg", "must be in (0, max_fov_deg)");
  // The ray march's sample bound assumes rays at most 80 degrees off the axis (march.h).
  if (!(o.max_fov_deg() <= 160)) return bad("max_fov_deg", "must be at most 160");
  if (!(o.max_principal_point_outside() >= 0 && o.max_principal_point_outside() <= 10))
    return bad("max_principal_point_outside", "must be in [0, 10]");
  if (o.max_frame_pixels() < 1) return bad("max_frame_pixels", "must be at least 1");
  if (o.max_view_pixels() < 1) return bad("max_view_pixels", "must be at least 1");
  if (!(o.max_abs_coordinate_m() > 0 && o.max_abs_coordinate_m() <= 1e6))
    return bad("max_abs_coordinate_m", "must be in (0, 1e6]");
  if (o.max_stroke_points() < 1) return bad("max_stroke_points", "must be at least 1");
  if (!(o.max_stroke_spacing_m() > 0)) return bad("max_stroke_spacing_m", "must be > 0");
  if (!(o.max_stroke_length_m() > 0)) return bad("max_stroke_length_m", "must be > 0");
  if (!(o.max_brush_radius_m() > 0 && o.max_brush_radius_m() <= 2))
    return bad("max_brush_radius_m", "must be in (0, 2]");
  if (o.max_label_voxel_visits() < 1) return bad("max_label_voxel_visits", "must be at least 1");
  if (o.label_slice_visits() < 1) return bad("label_slice_visits", "must be at least 1");
  if (o.label_slice_labels() < 1) return bad("label_slice_labels", "must be at least 1");
  if (o.label_slice_examples() < 1) return bad("label_slice_examples", "must be at least 1");
  if (!(o.fusion_slice_ms() >= 1 && o.fusion_slice_ms() <= 1000))
    return bad("fusion_slice_ms", "must be in [1, 1000]");
  if (o.views_wait_for_frame_pixels() < 0)
    return bad("views_wait_for_frame_pixels", "must be at least 0");
  if (!(o.max_view_requests_per_s_per_client() > 0))
    return bad("max_view_requests_per_s_per_client", "must be > 0");
  if (!(o.max_new_clients_per_s() > 0)) return bad("max_new_clients_per_s", "must be > 0");
  if (!(o.max_new_clients_per_s_per_participant() > 0))
    return bad("max_new_clients_per_s_per_participant", "must be > 0");
  if (!(o.client_idle_timeout_s() > 0)) return bad("client_idle_timeout_s", "must be > 0");
  if (o.max_detections_per_message() < 1)
    return bad("max_detections_per_message", "must be at least 1");
  if (!(o.max_detection_messages_per_s_per_client() > 0))
    return bad("max_detection_messages_per_s_per_client", "must be > 0");
  if (!(o.max_detection_range_m() > 0)) return bad("max_detection_range_m", "must be > 0");
  return Status::Ok();
}

Admission::Admission(const proto::AdmissionOptions& options) : options_(options) {}

Status Admission::Refuse(const char* limit, StatusCode code, const std::string& why) {
  {
    std::lock_guard lock(mutex_);
    ++refusals_[limit];
  }
  return {code, why + " (limit " + limit + ")"};
}

std::map<std::string, uint64_t> Admission::Refusals() const {
  std::lock_guard lock(mutex_);
  return refusals_;
}

bool TakeToken(std::map<std::string, TokenBucket>& buckets, const std::string& key, double rate,
               std::chrono::steady_clock::time_point now) {
  auto [it, inserted] = buckets.try_emplace(key);
  TokenBucket& bucket = it->second;
  const double burst = std::max(1.0, rate);  // one second's worth
  if (inserted) {
    bucket.tokens = burst;
  } else {
    const double elapsed = std::chrono::duration<double>(now - bucket.refilled).count();
    bucket.tokens = std::min(burst, bucket.tokens + elapsed * rate);
  }
  bucket.refilled = now;
  if (bucket.tokens < 1.0) return false;
  bucket.tokens -= 1.0;
  return true;
}

bool Admission::TakeToken(std::map<std::string, Bucket>& buckets, const std::string& key,
                          double rate, Clock::time_point now) {
  std::lock_guard lock(mutex_);
  return TakeTokenLocked(buckets, key, rate, now);
}

bool Admission::TakeTokenLocked(std::map<std::string, Bucket>& buckets, const std::string& key,
                                double rate, Clock::time_point now) {
  return server::TakeToken(buckets, key, rate, now);
}

Status Admission::AdmitClient(const std::string& client_id, const std::string& writer,
                              std::vector<std::string>* forgotten) {
  const auto now = Clock::now();
  const double rate = options_.max_new_clients_per_s();
  const double participant_rate = options_.max_new_clients_per_s_per_participant();
  bool participant_over;
  {
    std::lock_guard lock(mutex_);
    PruneIdleLocked(now, forgotten);
    if (auto it = last_seen_.find(client_id); it != last_seen_.end()) {
      it->second = now;
      return Status::Ok();
    }
    participant_over =
        !writer.empty() && !TakeTokenLocked(new_clients_by_writer_, writer, participant_rate, now);
    if (!participant_over && TakeTokenLocked(new_clients_, "", rate, now)) {
      last_seen_.emplace(client_id, now);
      return Status::Ok();
    }
  }
  if (participant_over) {
    return Refuse(kNewClientsPerParticipantLimit, StatusCode::kRateLimited,
                  "more than " + Num(participant_rate) +
                      " new clients per second from one DDS participant; client '" + client_id +
                      "' not admitted yet");
  }
  return Refuse(kNewClientsLimit, StatusCode::kRateLimited,
                "more than " + Num(rate) + " new clients per second; client '" + client_id +
                    "' not admitted yet");
}

bool Admission::IsUnadmittedClient(const Status& status) {
  const std::string& message = status.message();
  const auto ends_with_limit = [&](const char* limit) {
    const std::string suffix = std::string("(limit ") + limit + ")";
    return message.size() >= suffix.size() &&
           message.compare(message.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  return status.code() == StatusCode::kRateLimited &&
         (ends_with_limit(kNewClientsLimit) || ends_with_limit(kNewClientsPerParticipantLimit));
}

void Admission::PruneIdleLocked(Clock::time_point now, std::vector<std::string>* forgotten) {
  // Scan at most four times per timeout (and at least once a second).
  const double timeout_s = options_.client_idle_timeout_s();
  const auto every = std::chrono::duration<double>(std::min(1.0, timeout_s / 4));
  if (now - last_prune_ < every) return;
  last_prune_ = now;
  const auto timeout = std::chrono::duration<double>(timeout_s);
  for (auto it = last_seen_.begin(); it != last_seen_.end();) {
    if (now - it->second <= timeout) {
      ++it;
      continue;
    }
    forgotten->push_back(it->first);
    view_buckets_.erase(it->first);
    it = last_seen_.erase(it);
  }
  // A participant's new-client bucket refills within a second: one idle for the timeout is full.
  std::erase_if(new_clients_by_writer_,
                [&](const auto& entry) { return now - entry.second.refilled > timeout; });
}

void Admission::CountRefusal(const std::string& limit) {
  std::lock_guard lock(mutex_);
  ++refusals_[limit];
}

Status Admission::AdmitViewRequest(const std::string& client_id) {
  const double rate = options_.max_view_requests_per_s_per_client();
  if (TakeToken(view_buckets_, client_id, rate, Clock::now())) return Status::Ok();
  return Refuse("admission.max_view_requests_per_s_per_client", StatusCode::kRateLimited,
                "more than " + Num(rate) + " view requests per second from client '" + client_id +
                    "'; request dropped");
}

Status Admission::AdmitDetections(const std::string& client_id) {
  const double rate = options_.max_detection_messages_per_s_per_client();
  if (TakeToken(detection_buckets_, client_id, rate, Clock::now())) return Status::Ok();
  return Refuse("admission.max_detection_messages_per_s_per_client", StatusCode::kRateLimited,
                "more than " + Num(rate) + " detection messages per second from client '" +
                    client_id + "'; message dropped");
}

Status Admission::CheckDetections(const proto::Detections& in,
                                  const std::set<std::string>& classes) {
  const int count = in.detections_size();
  if (count > options_.max_detections_per_message()) {
    return Refuse("admission.max_detections_per_message", StatusCode::kInvalidArgument,
                  "a detections message with " + std::to_string(count) + " objects, more than " +
                      std::to_string(options_.max_detections_per_message()));
  }
  const Result<Eigen::Isometry3d> T_W_S = PoseFromProto(in.t_w_s());
  if (!T_W_S.ok()) {
    return Refuse("detections.t_w_s", StatusCode::kInvalidPose,
                  "the detections' sensor pose: " + T_W_S.status().message());
  }
  if (Status s = CheckPose(*T_W_S); !s.ok()) return s;
  if (!(in.sensor_height_m() >= 0 && in.sensor_height_m() <= 10)) {
    return Refuse("detections.sensor_height_m", StatusCode::kInvalidArgument,
                  "sensor height " + Num(in.sensor_height_m()) + " m is not in [0, 10]");
  }
  for (int i = 0; i < count; ++i) {
    if (Status s = CheckDetection(in.detections(i), T_W_S->translation(), classes); !s.ok()) {
      return Status(s.code(), "detection " + std::to_string(i) + ": " + s.message());
    }
  }
  return Status::Ok();
}

Status Admission::CheckDetection(const proto::Detection& d, const Eigen::Vector3d& sensor_W,
                                 const std::set<std::string>& classes) {
  if (!classes.count(d.class_name())) {
    std::string known;
    for (const std::string& c : classes) known += (known.empty() ? "" : ", ") + c;
    return Refuse("detections.class_name", StatusCode::kInvalidArgument,
                  "class " + semantics::QuotedForMessage(d.class_name()) +
                      " is not one the detectors know (" + known + ")");
  }
  if (d.position_w_size() != 3 || !std::isfinite(d.position_w(0)) ||
      !std::isfinite(d.position_w(1)) || !std::isfinite(d.position_w(2))) {
    return Refuse("detections.position_w", StatusCode::kInvalidArgument,
                  "the position needs 3 finite values, has " + std::to_string(d.position_w_size()) +
                      " (or non-finite ones)");
  }
  const Eigen::Vector3d p_W(d.position_w(0), d.position_w(1), d.position_w(2));
  const double range = (p_W - sensor_W).head<2>().norm();
  if (!(range <= options_.max_detection_range_m())) {
    return Refuse("admission.max_detection_range_m", StatusCode::kInvalidArgument,
                  "an object " + Num(range) + " m from the sensor, farther than " +
                      Num(options_.max_detection_range_m()));
  }
  if (!(d.size_m() >= 0 && d.size_m() <= 10) || !(d.confidence() >= 0 && d.confidence() <= 1) ||
      d.parts() < 0 || d.parts() > 64) {
    return Refuse("detections.ranges", StatusCode::kInvalidArgument,
                  "size " + Num(d.size_m()) + " m (0..10), confidence " + Num(d.confidence()) +
                      " (0..1) or parts " + std::to_string(d.parts()) + " (0..64) out of range");
  }
  return Status::Ok();
}

Status Admission::CheckCamera(const PinholeCamera& c, ImageRole role) {
  const bool frame = role == ImageRole::kFrame;
  const int64_t pixels = static_cast<int64_t>(c.width) * c.height;
  const int64_t max_pixels = frame ? options_.max_frame_pixels() : options_.max_view_pixels();
  if (pixels > max_pixels) {
    return Refuse(frame ? "admission.max_frame_pixels" : "admission.max_view_pixels",
                  StatusCode::kInvalidFrameSize,
                  std::string(frame ? "frame" : "view") + " of " + std::to_string(c.width) + "x" +
                      std::to_string(c.height) + " pixels is larger than " +
                      std::to_string(max_pixels));
  }
  // The principal point first: one far off the image also widens the view.
  const double m = options_.max_principal_point_outside();
  if (!(c.cx >= -m * c.width && c.cx <= (1 + m) * c.width && c.cy >= -m * c.height &&
        c.cy <= (1 + m) * c.height)) {
    return Refuse("admission.max_principal_point_outside", StatusCode::kInvalidFrameSize,
                  "principal point (" + Num(c.cx) + ", " + Num(c.cy) + ") is more than " + Num(m) +
                      " of the image size off the image");
  }
  const double widest = WidestRayDeg(c);
  if (!(2.0 * widest <= options_.max_fov_deg())) {
    return Refuse("admission.max_fov_deg", StatusCode::kInvalidFrameSize,
                  "field of view of " + Num(2.0 * widest) + " degrees (fx " + Num(c.fx) + ", fy " +
                      Num(c.fy) + ") is wider than " + Num(options_.max_fov_deg()));
  }
  const double fov_x = 2.0 * std::atan(0.5 * c.width / c.fx) * kDegPerRad;
  const double fov_y = 2.0 * std::atan(0.5 * c.height / c.fy) * kDegPerRad;
  if (!(std::min(fov_x, fov_y) >= options_.min_fov_deg())) {
    return Refuse("admission.min_fov_deg", StatusCode::kInvalidFrameSize,
                  "field of view of " + Num(std::min(fov_x, fov_y)) + " degrees is narrower than " +
                      Num(options_.min_fov_deg()));
  }
  return Status::Ok();
}

Status Admission::CheckPose(const Eigen::Isometry3d& T_W_C) {
  const double far = T_W_C.translation().cwiseAbs().maxCoeff();
  if (!(far <= options_.max_abs_coordinate_m())) {
    return Refuse("admission.max_abs_coordinate_m", StatusCode::kInvalidPose,
                  "camera position " + Num(far) + " m from the origin is farther than " +
                      Num(options_.max_abs_coordinate_m()));
  }
  return Status::Ok();
}

Status Admission::CheckFrame(const proto::DepthFrame& frame) {
  const Result<PinholeCamera> camera = CameraFromProto(frame.intrinsics());
  if (camera.ok()) {
    if (Status s = CheckCamera(*camera, ImageRole::kFrame); !s.ok()) return s;
    if (frame.want_view()) {
      if (Status s = CheckCamera(*camera, ImageRole::kView); !s.ok()) return s;
    }
  }
  const Result<Eigen::Isometry3d> pose = PoseFromProto(frame.t_w_c());
  if (pose.ok()) return CheckPose(*pose);
  return Status::Ok();
}

Status Admission::CheckView(const proto::ViewRequest& request) {
  const Result<PinholeCamera> camera = CameraFromProto(request.intrinsics());
  if (camera.ok()) {
    if (Status s = CheckCamera(*camera, ImageRole::kView); !s.ok()) return s;
  }
  const Result<Eigen::Isometry3d> pose = PoseFromProto(request.t_w_c());
  if (pose.ok()) return CheckPose(*pose);
  return Status::Ok();
}

Status Admission::CheckStroke(const proto::LaserStroke& stroke, double voxel_size_m) {
  const std::string name = "stroke " + std::to_string(stroke.stroke_id());
  const int64_t points = stroke.points_w_size() / 3;
  if (points > options_.max_stroke_points()) {
    return Refuse("admission.max_stroke_points", StatusCode::kInvalidArgument,
                  name + " has " + std::to_string(points) + " points, more than " +
                      std::to_string(options_.max_stroke_points()));
  }
  for (const float v : stroke.points_w()) {
    if (!(std::abs(v) <= options_.max_abs_coordinate_m())) {
      return Refuse("admission.max_abs_coordinate_m", StatusCode::kInvalidArgument,
                    name + " has a point " + Num(v) + " m from the origin, farther than " +
                        Num(options_.max_abs_coordinate_m()));
    }
  }
  const double radius = stroke.brush_radius_m();
  if (!(radius <= options_.max_brush_radius_m())) {
    return Refuse("admission.max_brush_radius_m", StatusCode::kInvalidArgument,
                  name + ": brush radius " + Num(radius) + " m is larger than " +
                      Num(options_.max_brush_radius_m()));
  }
  const auto point = [&](int64_t i) {
    return Eigen::Vector3d(stroke.points_w(3 * i), stroke.points_w(3 * i + 1),
                           stroke.points_w(3 * i + 2));
  };
  double length = 0.0;
  for (int64_t i = 1; i < points; ++i) {
    const double step = (point(i) - point(i - 1)).norm();
    if (!(step <= options_.max_stroke_spacing_m())) {
      return Refuse("admission.max_stroke_spacing_m", StatusCode::kInvalidArgument,
                    name + " has points " + Num(step) + " m apart, more than " +
                        Num(options_.max_stroke_spacing_m()));
    }
    length += step;
  }
  if (!(length <= options_.max_stroke_length_m())) {
    return Refuse(
        "admission.max_stroke_length_m", StatusCode::kInvalidArgument,
        name + " is " + Num(length) + " m long, more than " + Num(options_.max_stroke_length_m()));
  }
  const double side = std::floor(2.0 * radius / voxel_size_m) + 1.0;
  const double visits = static_cast<double>(points) * side * side * side;
  if (!(visits <= static_cast<double>(options_.max_label_voxel_visits()))) {
    return Refuse("admission.max_label_voxel_visits", StatusCode::kInvalidArgument,
                  name + "'s label would visit " + Num(visits) + " voxels (" +
                      std::to_string(points) + " points, brush radius " + Num(radius) +
                      " m), more than " + std::to_string(options_.max_label_voxel_visits()));
  }
  return Status::Ok();
}

Status Admission::CheckClassText(std::string_view name) {
  Status s = semantics::CheckClassName(name);
  if (s.ok()) return s;
  return Refuse("semantics.class_name", s.code(), s.message());
}

Status Admission::CheckLabelClass(const semantics::ClassTable& classes, std::string_view name) {
  if (Status s = CheckClassText(name); !s.ok()) return s;
  if (classes.Find(name).ok() || classes.created() < classes.max_classes()) return Status::Ok();
  return Refuse("semantics.max_classes", StatusCode::kInvalidArgument,
                "cannot create class '" + std::string(name) + "': the class table is full (" +
                    std::to_string(classes.created()) +
                    " classes); label with an existing class or rename one");
}

}  // namespace paintbrush::server
