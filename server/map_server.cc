#include "server/map_server.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <thread>

#include "common/frame_codec.h"
#include "common/options.h"

namespace paintbrush::server {
namespace {

// Counts a frame in `fusing` while it waits for and holds the map (views yield to it); null: the
// frame is not counted.
class FusingMark {
 public:
  explicit FusingMark(std::atomic<int>* fusing) : fusing_(fusing) {
    if (fusing_ != nullptr) fusing_->fetch_add(1);
  }
  ~FusingMark() {
    if (fusing_ != nullptr) fusing_->fetch_sub(1);
  }
  FusingMark(const FusingMark&) = delete;
  FusingMark& operator=(const FusingMark&) = delete;

 private:
  std::atomic<int>* const fusing_;
};

constexpr size_t kMaxIdLength = 128;

Status CheckId(const std::string& id, const char* what) {
  if (id.empty()) return {StatusCode::kMalformedEnvelope, std::string(what) + " is empty"};
  if (id.size() > kMaxIdLength) {
    return {StatusCode::kMalformedEnvelope,
            std::string(what) + " is longer than " + std::to_string(kMaxIdLength) + " characters"};
  }
  for (unsigned char c : id) {
    if (!std::isprint(c)) {
      return {StatusCode::kMalformedEnvelope, std::string(what) + " has a non-printable character"};
    }
  }
  return Status::Ok();
}

constexpr char kDefaultServerOptionsText[] = R"pb(
  transport { domain_id: 0 partition: "tile-0" max_payload_bytes: 33554432 }
  map {
    voxel_size_m: 0.04
    truncation_voxels: 3.5
    max_depth_m: 20
    min_depth_m: 0.1
    max_weight: 64
    num_threads: 0
    depth_sigma_per_m2: 0
    full_weight_sigma_m: 0.04
    band_sigmas: 2
    max_depth_sigma_m: 0.3
    carve_free_space: false
    max_resident_mib: 2048
    max_fusion_pixels: 307200
  }
  raycast { max_range_m: 20 min_weight: 1 predict_from_neighbours: true }
  stats_period_ms: 1000
  max_frames_per_s_per_client: 60
  frame_workers: 2
  nice: 0
  semantics {
    mode: ANNOTATE
    update_period_ms: 100
    predict_budget: 8000
    crf_voxels: 40000
    crf_iterations: 3
    max_strokes_per_client: 64
    geometry_prior: true
    max_classes: 255
  }
  mesh {
    enabled: true
    block_voxels: 32
    max_blocks_per_s: 1000
    period_ms: 100
    min_weight: 1
    max_cpu_fraction: 0.25
    nice: 0
    far_delay_ms_per_m: 10
    sample_batch: 8
    min_resend_ms: 250
    colour_bits: 5
    fusion_yield_ms: 40
    live_far_lod: 1
    live_near_m: 3
    settle_ms: 1000
  }
  objects {
    detectors_config: "deploy/objects.pbtxt"
    publish_period_ms: 200
    detect_on_frames: false
    frame_cloud_step_px: 4
    floor_z_m: 0
  }
  persist { map_dir: "" snapshot_period_s: 5 journal_sync_ms: 100 }
)pb";

SemanticMapperOptions SemanticOptionsFromProto(const proto::SemanticOptions& in) {
  SemanticMapperOptions out;
  out.predict_budget = static_cast<size_t>(std::max(0, in.predict_budget()));
  out.crf_voxels = static_cast<size_t>(std::max(0, in.crf_voxels()));
  out.crf_iterations = in.crf_iterations();
  out.geometry_prior = in.geometry_prior();
  out.max_classes = in.max_classes();
  return out;
}

}  // namespace

proto::ServerOptions DefaultServerOptions() {
  proto::ServerOptions options;
  *options.mutable_admission() = DefaultAdmissionOptions();
  const Status s =
      MergeOptionsText(kDefaultServerOptionsText, "built-in server defaults", &options);
  if (!s.ok()) std::abort();  // a bug in the constant above, caught by every test
  return options;
}

Result<map::TsdfMapOptions> MapOptionsFromProto(const proto::TsdfMapOptions& in) {
  map::TsdfMapOptions out;
  out.voxel_size_m = in.voxel_size_m();
  out.truncation_voxels = in.truncation_voxels();
  out.max_depth_m = in.max_depth_m();
  out.min_depth_m = in.min_depth_m();
  out.max_weight = in.max_weight();
  out.num_threads = in.num_threads();
  out.depth_sigma_per_m2 = in.depth_sigma_per_m2();
  out.full_weight_sigma_m = in.full_weight_sigma_m();
  out.band_sigmas = in.band_sigmas();
  out.max_depth_sigma_m = in.max_depth_sigma_m();
  out.carve_free_space = in.carve_free_space();
  out.max_resident_mib = in.max_resident_mib();
  out.page_dir = in.page_dir();
  out.max_fusion_pixels = in.max_fusion_pixels();
  if (Status s = out.Validate(); !s.ok()) return s;
  return out;
}

Status ValidateServerOptions(const proto::ServerOptions& options) {
  if (Result<map::TsdfMapOptions> m = MapOptionsFromProto(options.map()); !m.ok()) {
    return m.status();
  }
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "server option " + field + " " + why);
  };
  if (options.transport().domain_id() < 0 || options.transport().domain_id() > 232)
    return bad("transport.domain_id", "must be in 0..232");
  if (options.transport().max_payload_bytes() < 1024)
    return bad("transport.max_payload_bytes", "must be at least 1024");
  if (!(options.raycast().max_range_m() > 0 && options.raycast().max_range_m() <= 200))
    return bad("raycast.max_range_m", "must be in (0, 200]");
  if (!(options.raycast().min_weight() >= 0)) return bad("raycast.min_weight", "must be >= 0");
  if (options.stats_period_ms() < 10) return bad("stats_period_ms", "must be at least 10");
  if (!(options.max_frames_per_s_per_client() >= 0))
    return bad("max_frames_per_s_per_client", "must be >= 0");
  if (!(options.run_for_s() >= 0)) return bad("run_for_s", "must be >= 0");
  if (options.frame_workers() < 1 || options.frame_workers() > 16)
    return bad("frame_workers", "must be in [1, 16]");
  if (options.nice() < -20 || options.nice() > 19) return bad("nice", "must be in [-20, 19]");
  const proto::SemanticOptions& sem = options.semantics();
  if (!SemanticModeFromProto(sem.mode()).ok())
    return bad("semantics.mode",
               "must be ANNOTATE, TRAIN, TEST or ALWAYS_ON, not " + std::to_string(sem.mode()));
  if (sem.update_period_ms() < 0) return bad("semantics.update_period_ms", "must be >= 0");
  if (sem.predict_budget() < 1) return bad("semantics.predict_budget", "must be at least 1");
  if (sem.crf_voxels() < 1) return bad("semantics.crf_voxels", "must be at least 1");
  if (sem.crf_iterations() < 0) return bad("semantics.crf_iterations", "must be >= 0");
  if (sem.max_strokes_per_client() < 1)
    return bad("semantics.max_strokes_per_client", "must be at least 1");
  if (Status s = SemanticOptionsFromProto(sem).Validate(); !s.ok()) {
    return bad("semantics", s.message());
  }
  if (Status s = MeshStreamerOptionsFromProto(options.mesh()).Validate(); !s.ok()) return s;
  if (Status s = ValidateServerObjectsOptions(options.objects()); !s.ok()) return s;
  if (!(options.persist().snapshot_period_s() >= 0))
    return bad("persist.snapshot_period_s", "must be >= 0");
  if (options.persist().journal_sync_ms() < 1)
    return bad("persist.journal_sync_ms", "must be >= 1");
  return ValidateAdmissionOptions(options.admission());
}

MapServer::MapServer(const proto::ServerOptions& options)
    : options_(options),
      raycast_options_{options.raycast().max_range_m(), options.raycast().min_weight(),
                       options.raycast().predict_from_neighbours()},
      started_(std::chrono::steady_clock::now()),
      admission_(options.admission()),
      map_(std::make_unique<map::TsdfMap>(MapOptionsFromProto(options.map()).value())) {
  // Options passed ValidateServerOptions(), so neither can fail.
  semantics_ =
      SemanticMapper::Create(map_.get(), SemanticOptionsFromProto(options.semantics())).value();
  semantics_->SetMode(SemanticModeFromProto(options.semantics().mode()).value());
  InitObjects();
  OpenMapFolder();  // restores the map folder's state, if there is one
  semantic_thread_ = std::thread([this] { SemanticLoop(); });
  StartSnapshots();
}

MapServer::~MapServer() {
  StopSnapshots();
  {
    std::lock_guard lock(semantic_mutex_);
    stop_ = true;
  }
  semantic_cv_.notify_all();
  if (semantic_thread_.joinable()) semantic_thread_.join();
}

Status MapServer::CheckIds(const ClientKey& who, const std::string& writer) {
  if (Status s = CheckId(who.session_id, "session id"); !s.ok()) return Refuse(s);
  if (Status s = CheckId(who.client_id, "client id"); !s.ok()) return Refuse(s);
  std::vector<std::string> forgotten;
  const Status admitted = admission_.AdmitClient(who.client_id, writer, &forgotten);
  if (!forgotten.empty()) ForgetClients(forgotten);
  if (!admitted.ok()) return Refuse(admitted);
  return Status::Ok();
}

bool MapServer::AdmitsSender(const ClientKey& who, const std::string& writer) {
  if (!CheckId(who.session_id, "session id").ok() || !CheckId(who.client_id, "client id").ok()) {
    return true;
  }
  return !Admission::IsUnadmittedClient(CheckIds(who, writer));
}

void MapServer::ForgetClients(const std::vector<std::string>& client_ids) {
  const std::set<std::string> gone(client_ids.begin(), client_ids.end());
  std::lock_guard lock(clients_mutex_);
  for (const std::string& id : gone) FreeClientResourcesLocked(id);
  std::set<std::string> joined;
  for (auto session = sessions_.begin(); session != sessions_.end();) {
    std::erase_if(session->second, [&](const auto& entry) {
      return entry.second.implicit && gone.count(entry.first) != 0;
    });
    for (const auto& [id, member] : session->second) joined.insert(id);
    session = session->second.empty() ? sessions_.erase(session) : std::next(session);
  }
  for (const std::string& id : gone) {
    if (!joined.contains(id)) client_semantics_.erase(id);
  }
}

void MapServer::CountError(StatusCode code) {
  std::lock_guard lock(clients_mutex_);
  ++errors_[code];
}

Status MapServer::Refuse(Status status) {
  if (!status.ok()) CountError(status.code());
  return status;
}

bool MapServer::Admit(std::map<std::string, Bucket>& buckets, const std::string& client_id,
                      double rate) {
  if (rate <= 0) return true;
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard lock(clients_mutex_);
  return TakeToken(buckets, client_id, rate, now);
}

FrameReply MapServer::SubmitFrame(const ClientKey& who, const proto::DepthFrame& message) {
  FrameReply reply;
  if (Status s = CheckClient(who); !s.ok()) {
    reply.status = s;
    return reply;
  }
  if (Status s = Permit(who, Action::kFrame); !s.ok()) {
    reply.status = s;
    return reply;
  }
  if (!Admit(buckets_, who.client_id, options_.max_frames_per_s_per_client())) {
    admission_.CountRefusal("max_frames_per_s_per_client");
    reply.status = Refuse({StatusCode::kRateLimited,
                           "more than " + std::to_string(options_.max_frames_per_s_per_client()) +
                               " frames per second; frame " +
                               std::to_string(message.frame_index()) + " dropped"});
    return reply;
  }
  if (!proto::ImageEncoding_IsValid(message.view_encoding())) {
    reply.status =
        Refuse({StatusCode::kUnknownEncoding,
                "view encoding " + std::to_string(message.view_encoding()) + " is unknown"});
    return reply;
  }
  if (Status s = admission_.CheckFrame(message); !s.ok()) {
    reply.status = Refuse(s);
    return reply;
  }
  Stopwatch decode_watch;
  Result<RgbdFrame> frame =
      FrameFromProto(message, DecodeLimits{options_.admission().max_frame_pixels()});
  if (!frame.ok()) {
    reply.status = Refuse(frame.status());
    return reply;
  }
  if (Status s = TakeLaserPoints(who, message.laser_points_w()); !s.ok()) {
    reply.status = Refuse(s);
    return reply;
  }
  timings_.Add("decode", decode_watch.ElapsedMs());
  const std::string journaled = FrameJournalBody(who, message);  // empty without a map folder
  Result<std::vector<Eigen::Vector3i>> changed_leaves = FuseInSlices(*frame, journaled);
  if (!changed_leaves.ok()) {
    reply.status = Refuse(changed_leaves.status());
    return reply;
  }
  MarkBlocksDirty(*changed_leaves);
  OfferSemanticView(frame->camera, frame->T_W_C);
  NoteMemberCamera(who, frame->camera, frame->T_W_C);
  DetectOnFrame(*frame);
  if (message.want_view()) {
    Result<proto::RaycastView> view =
        Render(who, frame->camera, frame->T_W_C, message.view_encoding(), message.frame_index());
    if (!view.ok()) {
      reply.status = Refuse(view.status());
      return reply;
    }
    view->set_after_frame(true);
    reply.view = std::move(view).value();
  }
  return reply;
}

void MapServer::YieldUntilTaken(const std::atomic<int>& waiting, int seen) {
  for (int spin = 0; spin < 1000 && waiting.load(std::memory_order_acquire) >= seen; ++spin) {
    std::this_thread::yield();
  }
}

std::unique_lock<std::mutex> MapServer::TakeTurnBetweenFrames() {
  between_frames_wanted_.fetch_add(1, std::memory_order_acq_rel);
  for (;;) {
    // Not counted as a waiting fuser: frames in flight keep the turn until they finish.
    std::unique_lock turn(fusion_mutex_);
    if (fusions_in_flight_ == 0) {
      between_frames_wanted_.fetch_sub(1, std::memory_order_acq_rel);
      return turn;
    }
    turn.unlock();
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
}

std::unique_lock<std::mutex> MapServer::TakeFusionTurn(double service_ms) {
  {
    std::lock_guard lock(waiting_service_mutex_);
    waiting_service_ms_.insert(service_ms);
  }
  fusers_waiting_.fetch_add(1, std::memory_order_acq_rel);
  std::unique_lock turn(fusion_mutex_);
  fusers_waiting_.fetch_sub(1, std::memory_order_acq_rel);
  std::lock_guard lock(waiting_service_mutex_);
  waiting_service_ms_.erase(waiting_service_ms_.find(service_ms));
  return turn;
}

bool MapServer::LesserFuserWaiting(double service_ms) const {
  std::lock_guard lock(waiting_service_mutex_);
  return !waiting_service_ms_.empty() && *waiting_service_ms_.begin() < service_ms;
}

std::unique_lock<std::shared_mutex> MapServer::LockMapForFusion() {
  fusion_lock_waiting_.fetch_add(1, std::memory_order_acq_rel);
  std::unique_lock lock(map_mutex_);
  fusion_lock_waiting_.fetch_sub(1, std::memory_order_acq_rel);
  return lock;
}

Result<std::vector<Eigen::Vector3i>> MapServer::FuseInSlices(const RgbdFrame& frame,
                                                             const std::string& journaled) {
  // Views wait for the frames that count here (LockMapForView), not for larger ones.
  const bool views_wait = static_cast<int64_t>(frame.camera.width) * frame.camera.height <=
                          options_.admission().views_wait_for_frame_pixels();
  const FusingMark fusing(views_wait ? &frames_fusing_ : nullptr);
  Stopwatch fuse_watch;
  // A snapshot waiting for a moment between frames (TakeTurnBetweenFrames) goes first.
  while (between_frames_wanted_.load(std::memory_order_acquire) > 0) {
    std::this_thread::sleep_for(std::chrono::microseconds(200));
  }
  double service_ms = 0;  // the map held exclusively for this frame so far
  std::unique_lock turn = TakeFusionTurn(service_ms);
  {
    // Journaled before any of it is fused, in the order frames start: a crash replays it whole.
    const std::unique_lock lock = LockMapForFusion();
    if (Status s = JournalFrameLocked(journaled); !s.ok()) return s;
  }
  ++fusions_in_flight_;
  map::FusionJobPtr job;
  {
    const std::shared_lock lock(map_mutex_);
    job = map_->PlanFusion(frame);
  }
  const double slice_ms = options_.admission().fusion_slice_ms();
  double hold_max_ms = 0;
  // One step with the map held exclusively. Afterwards views that queued for the map take it
  // first, and a frame waiting to fuse that has had less of the map so far takes the turn
  // (least service first: a small frame never waits for a large one's slices, and two large ones
  // alternate slice by slice).
  const auto exclusive = [&](const auto& step) {
    bool done;
    {
      const std::unique_lock lock = LockMapForFusion();
      Stopwatch hold;
      done = step();
      const double held_ms = hold.ElapsedMs();
      hold_max_ms = std::max(hold_max_ms, held_ms);
      service_ms += held_ms;
    }
    YieldUntilTaken(views_waiting_, 1);
    if (LesserFuserWaiting(service_ms)) {
      const int waiting = fusers_waiting_.load(std::memory_order_acquire);
      turn.unlock();
      YieldUntilTaken(fusers_waiting_, waiting);
      turn = TakeFusionTurn(service_ms);
    }
    return done;
  };
  while (!exclusive([&] { return map_->AllocateSlice(job.get(), slice_ms); })) {
  }
  while (!exclusive([&] { return map_->IntegrateSlice(job.get(), slice_ms); })) {
  }
  std::vector<Eigen::Vector3i> changed_leaves;
  map::FusionSummary summary;
  {
    const std::unique_lock lock = LockMapForFusion();
    Stopwatch hold;
    summary = map_->FinishFusion(job.get());
    // Paging out drops leaves, which the other frames in flight hold: the last one does it.
    if (fusions_in_flight_ == 1) {
      const Eigen::Vector3d keep_W[] = {frame.T_W_C.translation()};  // the map's cap (paging)
      if (Status s = map_->EnforceResidentCap(keep_W, map_->options().useful_depth_m()); !s.ok())
        std::fprintf(stderr, "map paging: %s\n", s.message().c_str());
    }
    changed_leaves = map_->TakeDirtyLeaves();
    hold_max_ms = std::max(hold_max_ms, hold.ElapsedMs());
    timings_.Add("hold_fuse_finish", hold.ElapsedMs());
  }
  --fusions_in_flight_;
  timings_.Add("fuse", fuse_watch.ElapsedMs());
  timings_.Add("fuse_allocate", summary.allocate_ms);
  timings_.Add("fuse_integrate", summary.integrate_ms);
  timings_.Add("hold_fuse", hold_max_ms);
  return changed_leaves;
}

Status MapServer::RefuseSupersededFrame(uint64_t replaced, uint64_t by) {
  admission_.CountRefusal("frames.latest_wins");
  return Refuse({StatusCode::kRateLimited,
                 "frame (message " + std::to_string(replaced) + ") replaced by message " +
                     std::to_string(by) +
                     " before it was fused: the server fuses each client's newest frame"});
}

Result<proto::RaycastView> MapServer::RenderView(const ClientKey& who,
                                                 const proto::ViewRequest& request) {
  if (Status s = CheckClient(who); !s.ok()) return s;
  if (Status s = Permit(who, Action::kViewRequest); !s.ok()) return s;
  if (Status s = admission_.AdmitViewRequest(who.client_id); !s.ok()) return Refuse(s);
  if (Status s = admission_.CheckView(request); !s.ok()) return Refuse(s);
  Result<PinholeCamera> camera = CameraFromProto(request.intrinsics());
  if (!camera.ok()) return Refuse(camera.status());
  Result<Eigen::Isometry3d> pose = PoseFromProto(request.t_w_c());
  if (!pose.ok()) return Refuse(pose.status());
  if (!proto::ImageEncoding_IsValid(request.encoding())) {
    return Refuse({StatusCode::kUnknownEncoding,
                   "view encoding " + std::to_string(request.encoding()) + " is unknown"});
  }
  if (Status s = TakeLaserPoints(who, request.laser_points_w()); !s.ok()) return Refuse(s);
  const double max_rate_hz = ViewSettingsOf(who.client_id).max_rate_hz;
  if (max_rate_hz > 0 && !Admit(view_buckets_, who.client_id, max_rate_hz)) {
    return Refuse({StatusCode::kRateLimited, "more than " + std::to_string(max_rate_hz) +
                                                 " views per second, the member's view rate; "
                                                 "view " +
                                                 std::to_string(request.request_id()) +
                                                 " dropped"});
  }
  // A pose-only member's pose is its odometry's; the view is rendered where the map has it.
  const Eigen::Isometry3d T_W_C = MapPoseOfView(who, *pose);
  NoteMemberCamera(who, *camera, T_W_C);
  return Render(who, *camera, T_W_C, request.encoding(), request.request_id());
}

ViewSettings MapServer::ViewSettingsOf(const std::string& client_id) const {
  std::lock_guard lock(clients_mutex_);
  auto it = client_semantics_.find(client_id);
  return it != client_semantics_.end() ? it->second.view : ViewSettings{};
}

std::shared_lock<std::shared_mutex> MapServer::LockMapForView(const Eigen::Vector3d& p_W) {
  // Frames first (the mappers' rate holds under load, views share what is left), but a view waits
  // for them at most a few slices, as long as a frame of the glasses' size takes to fuse; then it
  // takes the map between two slices. Frames larger than the glasses' are not waited for at all
  // (admission.views_wait_for_frame_pixels): their slices run between views.
  constexpr double kViewWaitSlices = 3;
  WaitWhileFusing(kViewWaitSlices * options_.admission().fusion_slice_ms());
  views_waiting_.fetch_add(1, std::memory_order_acq_rel);
  std::shared_lock lock(map_mutex_);
  views_waiting_.fetch_sub(1, std::memory_order_acq_rel);
  if (map_->HasPagedBlocks()) {
    // Blocks on disk that the view may reach come back first, with the map held exclusively.
    lock.unlock();
    {
      const std::unique_lock exclusive(map_mutex_);
      if (Status s = map_->PageInNear(p_W, raycast_options_.max_range_m); !s.ok())
        std::fprintf(stderr, "map paging: %s\n", s.message().c_str());
    }
    lock.lock();
  }
  return lock;
}

Result<proto::RaycastView> MapServer::Render(const ClientKey& who,
                                             const PinholeCamera& requested_camera,
                                             const Eigen::Isometry3d& T_W_C,
                                             proto::ImageEncoding encoding, uint64_t request_id) {
  ViewSettings settings = ViewSettingsOf(who.client_id);
  const PinholeCamera camera = CameraForMember(requested_camera, settings);
  map::RenderedView rendered;
  std::optional<map::LabelView> labels;
  std::vector<proto::ClassInfo> classes;
  proto::RaycastView view;
  Stopwatch watch;
  {
    const std::shared_lock lock = LockMapForView(T_W_C.translation());
    timings_.Add("view_wait", watch.ElapsedMs());
    rendered = map_->Raycast(camera, T_W_C, raycast_options_);
    view.set_map_revision(map_->FramesFused());
    if (settings.highlight_at_laser && ShowsHighlight(settings.content)) {
      PointHighlight(&settings, &view);
    }
    if (ShowsLabels(settings.content)) {
      labels = LabelViewFor(*map_, rendered, camera, T_W_C, semantics_->classes(), settings);
    }
    classes = ClassInfos(semantics_->classes());
  }
  const double raycast_ms = watch.ElapsedMs();
  timings_.Add("raycast", raycast_ms);
  ShadeForContent(settings, labels, &rendered);
  DrawLaserCursor(camera, T_W_C, settings.laser_points_W, rendered.depth_m, &rendered.shaded_bgr);
  DrawObjectMarkers(camera, T_W_C, ObjectMarkersFor(settings, classes), rendered.depth_m,
                    &rendered.shaded_bgr);
  view.set_content(settings.content);
  for (proto::ClassInfo& c : classes) *view.add_classes() = std::move(c);
  if (labels) {
    Result<std::string> png = EncodeClassIds(labels->class_id);
    if (!png.ok()) return png.status();
    view.set_class_ids(std::move(png).value());
  }
  view.set_request_id(request_id);
  *view.mutable_intrinsics() = CameraToProto(camera);
  *view.mutable_t_w_c() = PoseToProto(T_W_C);
  view.set_hit_fraction(static_cast<float>(rendered.hit_fraction));
  view.set_raycast_ms(raycast_ms);
  Stopwatch encode_watch;
  if (Status s = EncodeViewImages(rendered.shaded_bgr, rendered.depth_m, encoding, &view);
      !s.ok()) {
    return s;
  }
  timings_.Add("encode_view", encode_watch.ElapsedMs());
  std::lock_guard lock(clients_mutex_);
  ++views_rendered_;
  return view;
}

void MapServer::PointHighlight(ViewSettings* settings, proto::RaycastView* view) const {
  const semantics::ClassId pointed = ClassAtLaser(*map_, *settings);
  settings->highlight.clear();
  if (pointed == semantics::kNoClass) return;
  settings->highlight.insert(pointed);
  view->set_pointed_class_id(pointed);
  if (const semantics::SemanticClass* c = semantics_->classes().Get(pointed)) {
    view->set_pointed_class(c->name);
  }
}

void MapServer::ShadeForContent(const ViewSettings& settings,
                                const std::optional<map::LabelView>& labels,
                                map::RenderedView* rendered) {
  if (labels) rendered->shaded_bgr = labels->bgr;
  if (settings.content == proto::VIEW_CONTENT_DEPTH_BRIGHTNESS) {
    rendered->shaded_bgr = DepthBrightnessImage(rendered->depth_m, settings.near_m, settings.far_m);
  } else if (settings.content == proto::VIEW_CONTENT_HIGHLIGHT_DEPTH) {
    ApplyDepthBrightness(rendered->depth_m, settings.near_m, settings.far_m, &rendered->shaded_bgr);
  }
}

proto::ServerStats MapServer::Stats() const {
  proto::ServerStats stats;
  {
    std::shared_lock lock(map_mutex_);
    const map::MapStats m = map_->Stats();
    stats.set_frames_fused(m.frames_fused);
    stats.set_active_voxels(m.active_voxels);
    stats.set_leaf_nodes(m.leaf_nodes);
    stats.set_memory_bytes(m.memory_bytes);
    const map::PagingStats paging = map_->Paging();
    stats.set_resident_leaves(paging.resident_leaves);
    stats.set_paged_leaves(paging.paged_leaves);
    stats.set_resident_bytes(paging.resident_bytes);
    stats.set_refused_blocks(paging.refused_blocks);
  }
  {
    std::lock_guard lock(clients_mutex_);
    stats.set_views_rendered(views_rendered_);
    stats.set_clients_seen(clients_seen_.size());
    for (const auto& [code, count] : errors_)
      (*stats.mutable_errors())[StatusCodeName(code)] = count;
  }
  for (const auto& [limit, count] : admission_.Refusals())
    (*stats.mutable_refusals())[limit] = count;
  for (const auto& [stage, s] : timings_.Summaries()) {
    proto::StageTiming* t = stats.add_timings();
    t->set_stage(stage);
    t->set_count(s.count);
    t->set_mean_ms(s.mean_ms);
    t->set_median_ms(s.median_ms);
    t->set_p95_ms(s.p95_ms);
    t->set_max_ms(s.max_ms);
  }
  FillSemanticStats(&stats);
  FillMemberStats(&stats);
  FillObjectStats(&stats);
  FillPersistStats(&stats);
  stats.set_uptime_ms(std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::steady_clock::now() - started_)
                          .count());
  return stats;
}

}  // namespace paintbrush::server
