// The server's cost model at the edge: what a client message will cost is checked before any
// work, against the limits of proto::AdmissionOptions (deploy/server.pbtxt). A camera whose rays
// are absurd (a focal length near zero, a huge field of view, a principal point far off the
// image), an image or view too large for its role, a pose far from the map, a stroke whose label
// would visit too many voxels: each is refused with a status that names the limit
// ("admission.max_fov_deg") and counted per limit. Transport-free: MapServer calls it.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include <Eigen/Geometry>

#include "common/geometry.h"
#include "common/status.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/objects.pb.h"
#include "proto/server_options.pb.h"
#include "proto/view.pb.h"
#include "server/semantics/label_store.h"

namespace paintbrush::server {

// A token bucket of `rate` tokens a second with a one-second burst; a new bucket starts full.
struct TokenBucket {
  double tokens = 0;
  std::chrono::steady_clock::time_point refilled;
};
// Takes a token from key's bucket at `now`; false when it is empty. The caller serialises.
bool TakeToken(std::map<std::string, TokenBucket>& buckets, const std::string& key, double rate,
               std::chrono::steady_clock::time_point now);

// The defaults of deploy/server.pbtxt's admission block, and the check of a block's ranges
// (INVALID_ARGUMENT naming the field).
proto::AdmissionOptions DefaultAdmissionOptions();
Status ValidateAdmissionOptions(const proto::AdmissionOptions& options);

// What an image is for, which sets its size limit.
enum class ImageRole { kFrame, kView };

// Thread safe: the checks are pure but for the refusal counts, which a mutex guards.
class Admission {
 public:
  // Options must have passed ValidateAdmissionOptions().
  explicit Admission(const proto::AdmissionOptions& options);

  // A camera: field of view, principal point, size for its role. INVALID_FRAME_SIZE.
  Status CheckCamera(const PinholeCamera& camera, ImageRole role);
  // A camera position within max_abs_coordinate_m of the origin. INVALID_POSE.
  Status CheckPose(const Eigen::Isometry3d& T_W_C);
  // A frame before it is decoded: its camera as a frame's (and as a view's when it wants one)
  // and its pose. Intrinsics or poses that do not parse are left to the decoder, which refuses
  // them as before.
  Status CheckFrame(const proto::DepthFrame& frame);
  // Admits a message from `client_id`, sent by DDS participant `writer` (empty in-process): a
  // client seen within client_idle_timeout_s is admitted; an unseen one takes a token of its
  // participant's budget of max_new_clients_per_s_per_participant, then one of the global budget
  // of max_new_clients_per_s (RATE_LIMITED when either has none). So one participant flooding
  // under ever new ids spends its own budget and only that share of the global one, and other
  // participants' new clients still get in. Now and then forgets the clients idle for longer than
  // the timeout and appends their ids to *forgotten, so that the caller prunes its own state of
  // them too.
  Status AdmitClient(const std::string& client_id, const std::string& writer,
                     std::vector<std::string>* forgotten);
  // True for AdmitClient's refusal of an unseen client. Such refusals are counted but not
  // answered: an answer to every fresh id of a flood would grow the transport's per-client state
  // (one instance per id on the status stream) and cost the server a write each. A client
  // refused so resends after its reply timeout (RemoteMapService::Join does).
  static bool IsUnadmittedClient(const Status& status);
  // Counts a refusal decided elsewhere by the limit it names (e.g. max_frames_per_s_per_client).
  void CountRefusal(const std::string& limit);
  // One more view request from this client within max_view_requests_per_s_per_client (a token
  // bucket with a one-second burst); RATE_LIMITED when over.
  Status AdmitViewRequest(const std::string& client_id);
  // A view request before it is rendered: its camera as a view's, its pose.
  Status CheckView(const proto::ViewRequest& request);
  // A stroke (x y z triples of finite values) before it is kept: points, coordinates, brush
  // radius, spacing, path length, and the voxels its label would visit at this voxel size (its
  // points times the voxels of the brush's bounding cube). INVALID_ARGUMENT.
  Status CheckStroke(const proto::LaserStroke& stroke, double voxel_size_m);

  // One more detections message from this client within
  // max_detection_messages_per_s_per_client (a one-second burst); RATE_LIMITED when over.
  Status AdmitDetections(const std::string& client_id);
  // A robot's detections before they reach the object layer: the count, the sensor pose
  // (INVALID_POSE), its height, and per detection a class of `classes`, a finite position within
  // max_detection_range_m of the sensor, size, confidence and parts in range (INVALID_ARGUMENT).
  Status CheckDetections(const proto::Detections& detections, const std::set<std::string>& classes);

  // A class name safe to print (server/semantics/class_name.h), counted as semantics.class_name
  // when refused. INVALID_ARGUMENT saying why.
  Status CheckClassText(std::string_view name);
  // A label's class: a safe name the table holds, or a new one while it has room
  // (semantics.max_classes). INVALID_ARGUMENT. The caller holds the table (shared access is
  // enough).
  Status CheckLabelClass(const semantics::ClassTable& classes, std::string_view name);

  // Refusals so far per limit ("admission.max_fov_deg" -> count).
  std::map<std::string, uint64_t> Refusals() const;
  const proto::AdmissionOptions& options() const { return options_; }

 private:
  using Clock = std::chrono::steady_clock;
  using Bucket = TokenBucket;

  // Takes a token from key's bucket of `rate` per second (a one-second burst); false if empty.
  bool TakeToken(std::map<std::string, Bucket>& buckets, const std::string& key, double rate,
                 Clock::time_point now);
  bool TakeTokenLocked(std::map<std::string, Bucket>& buckets, const std::string& key, double rate,
                       Clock::time_point now);  // mutex_ held
  // One detection of CheckDetections, seen from the sensor at sensor_W.
  Status CheckDetection(const proto::Detection& detection, const Eigen::Vector3d& sensor_W,
                        const std::set<std::string>& classes);
  // Counts a refusal by `limit` (the option's name) and returns it with `code` and `why`.
  Status Refuse(const char* limit, StatusCode code, const std::string& why);

  const proto::AdmissionOptions options_;
  mutable std::mutex mutex_;
  // Forgets the clients idle for longer than the timeout (into *forgotten). mutex_ held.
  void PruneIdleLocked(Clock::time_point now, std::vector<std::string>* forgotten);

  // Guarded by mutex_: refusals per limit name; view request buckets per client id; when each
  // known client was last seen; the global bucket of new client ids; the last pruning.
  std::map<std::string, uint64_t> refusals_;
  std::map<std::string, Bucket> view_buckets_, detection_buckets_;
  std::unordered_map<std::string, Clock::time_point> last_seen_;
  std::map<std::string, Bucket> new_clients_;            // one bucket, keyed ""
  std::map<std::string, Bucket> new_clients_by_writer_;  // by DDS participant
  Clock::time_point last_prune_ = Clock::now();
};

}  // namespace paintbrush::server
