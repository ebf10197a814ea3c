#include "client/client_options.h"

#include <cstdlib>

#include "client/sources/scan_source.h"
#include "client/sources/source_registry.h"
#include "common/options.h"

namespace paintbrush::client {
namespace {
constexpr char kDefaultClientOptionsText[] = R"pb(
  transport { domain_id: 0 partition: "tile-0" max_payload_bytes: 33554432 }
  source {
    dataset_dir: "rgbd/7scenes-chess-50"
    max_frames: 0
    width: 640
    height: 480
    focal_px: 525
    seed: 1
    depth: "truth"
    first_frame: 0
    sensor_height_m: 0.4
  }
  client_id: "glasses-1"
  session_id: "session-1"
  rate_hz: 15
  run_for_s: 0
  view_every: 1
  view_encoding: IMAGE_JPEG
  view_out_dir: ""
  view_width: 0
  view_height: 0
  depth_png: true
  colour_jpeg: true
  connect_timeout_s: 10
  pipeline: "glasses"
  commands_only: false
  label_strokes_from_truth: false
  brush_radius_m: 0.08
  role: "mapper"
  keyframe_every: 500
  keyframe_min_quality: 0.3
  reconnect: false
  reconnect_timeout_s: 60
  detectors_config: "deploy/objects.pbtxt"
  layer_out_dir: ""
  strip_out: ""
)pb";
}  // namespace

proto::ClientOptions DefaultClientOptions() {
  proto::ClientOptions options;
  if (!MergeOptionsText(kDefaultClientOptionsText, "built-in client defaults", &options).ok()) {
    std::abort();  // a bug in the constant above, caught by every test
  }
  // The registry owns the default kind.
  options.mutable_source()->set_kind(std::string(sources::DefaultSourceKind()));
  return options;
}

Status ValidateClientOptions(const proto::ClientOptions& o) {
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "client option " + field + " " + why);
  };
  if (o.transport().domain_id() < 0 || o.transport().domain_id() > 232)
    return bad("transport.domain_id", "must be in 0..232");
  if (o.client_id().empty()) return bad("client_id", "must not be empty");
  if (o.session_id().empty()) return bad("session_id", "must not be empty");
  if (!(o.rate_hz() >= 0 && o.rate_hz() <= 1000)) return bad("rate_hz", "must be in [0, 1000]");
  if (!(o.run_for_s() >= 0)) return bad("run_for_s", "must be >= 0");
  if (o.view_every() < 0) return bad("view_every", "must be >= 0");
  if ((o.view_width() == 0) != (o.view_height() == 0) || o.view_width() < 0 ||
      o.view_height() < 0 || o.view_width() > 8192 || o.view_height() > 8192) {
    return bad("view_width", "view_width and view_height must both be 0 or both in 1..8192");
  }
  if (!(o.connect_timeout_s() > 0)) return bad("connect_timeout_s", "must be > 0");
  if (!(o.reconnect_timeout_s() > 0)) return bad("reconnect_timeout_s", "must be > 0");
  if (o.source().max_frames() < 0) return bad("source.max_frames", "must be >= 0");
  const bool robot = o.role() == "robot";  // a robot's source is a scan source
  if (Status s =
          robot ? sources::CheckScanSourceKind(o.source()) : sources::CheckSourceKind(o.source());
      !s.ok()) {
    return bad("source.kind", "is not known: " + s.message());
  }
  if (o.pipeline() != "glasses" && o.pipeline() != "direct")
    return bad("pipeline", "must be \"glasses\" or \"direct\", not \"" + o.pipeline() + "\"");
  if (!(o.brush_radius_m() > 0 && o.brush_radius_m() <= 2))
    return bad("brush_radius_m", "must be in (0, 2]");
  if (o.keyframe_every() < 1) return bad("keyframe_every", "must be at least 1");
  if (!(o.keyframe_min_quality() >= 0 && o.keyframe_min_quality() <= 1))
    return bad("keyframe_min_quality", "must be in [0, 1]");
  if (!RoleFromName(o.role()).ok())
    return bad("role", "must be \"mapper\", \"pose-only\", \"viewer\" or \"robot\", not \"" +
                           o.role() + "\"");
  if (!(o.source().sensor_height_m() >= 0 && o.source().sensor_height_m() <= 10))
    return bad("source.sensor_height_m", "must be in [0, 10]");
  return Status::Ok();
}

}  // namespace paintbrush::client
