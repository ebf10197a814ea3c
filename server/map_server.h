// The shared map behind every client: validates client messages, fuses frames, renders views,
// binds sessions to clients and counts what it refused. Transport-free: the DDS side
// (server/dds_frontend.h) and the in-process service (server/local_map_service.h) call it.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <shared_mutex>
#include <string>

#include "common/map_service.h"
#include "common/stage_timer.h"
#include "common/status.h"
#include "proto/server_options.pb.h"
#include "proto/status.pb.h"
#include "server/map/tsdf_map.h"

namespace paintbrush::server {

// Who sent a message: the DDS envelope's keys.
struct ClientKey {
  std::string session_id;
  std::string client_id;
};

// Thread safe. Fusion takes the map exclusively; views share it.
class MapServer {
 public:
  // Options must have passed ValidateServerOptions().
  explicit MapServer(const proto::ServerOptions& options);

  // Checks the ids (non-empty, at most 128 printable characters) and the session binding: the
  // first client id seen in a session owns it; another one gets CLIENT_ID_MISMATCH.
  Status CheckClient(const ClientKey& who);

  // Validates, fuses and (if asked) renders. Errors leave the map untouched and are counted.
  FrameReply SubmitFrame(const ClientKey& who, const proto::DepthFrame& frame);
  Result<proto::RaycastView> RenderView(const ClientKey& who, const proto::ViewRequest& request);

  // Counts a refusal decided outside (malformed envelope, unparsable payload at the edge).
  void CountError(StatusCode code);
  // Counts an error and returns it (for one-line refusals).
  Status Refuse(Status status);

  proto::ServerStats Stats() const;

 private:
  Result<proto::RaycastView> Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                                    proto::ImageEncoding encoding, uint64_t request_id);
  bool AdmitFrame(const ClientKey& who);

  const proto::ServerOptions options_;
  const map::RaycastOptions raycast_options_;
  const std::chrono::steady_clock::time_point started_;
  StageTimings timings_;

  mutable std::shared_mutex map_mutex_;
  std::unique_ptr<map::TsdfMap> map_;  // guarded by map_mutex_ (exclusive to fuse)

  mutable std::mutex clients_mutex_;
  // Guarded by clients_mutex_: session -> owning client id; per client, the admission bucket
  // (tokens, last refill) for the frame rate limit.
  std::map<std::string, std::string> session_owner_;
  struct Bucket {
    double tokens = 0;
    std::chrono::steady_clock::time_point refilled;
  };
  std::map<std::string, Bucket> buckets_;
  std::map<StatusCode, uint64_t> errors_;
  uint64_t views_rendered_ = 0;
};

// Converts options to the map's and checks every range; INVALID_ARGUMENT naming the field.
Result<map::TsdfMapOptions> MapOptionsFromProto(const proto::TsdfMapOptions& options);
Status ValidateServerOptions(const proto::ServerOptions& options);
// The defaults of deploy/server.pbtxt, for fields a file leaves out.
proto::ServerOptions DefaultServerOptions();

}  // namespace paintbrush::server
