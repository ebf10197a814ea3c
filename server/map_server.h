// The shared map behind every client: validates client messages, fuses frames, renders views,
// binds sessions to clients and counts what it refused. Transport-free: the DDS side
// (server/dds_frontend.h) and the in-process service (server/local_map_service.h) call it.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <set>
#include <shared_mutex>
#include <string>
#include <thread>

#include "common/objects/object_detectors.h"
#include "common/rgbd_frame.h"
#include "common/stage_timer.h"
#include "common/status.h"
#include "common/transport/map_service.h"
#include "proto/command.pb.h"
#include "proto/objects.pb.h"
#include "proto/persist.pb.h"
#include "proto/semantic_mode.pb.h"
#include "proto/server_options.pb.h"
#include "proto/session.pb.h"
#include "proto/status.pb.h"
#include "server/admission.h"
#include "server/map/tsdf_map.h"
#include "server/mesh/mesh_streamer.h"
#include "server/mesh/viewer_streams.h"
#include "server/objects/object_layer.h"
#include "server/persist/journal.h"
#include "server/persist/snapshot_store.h"
#include "server/semantic_mapper.h"
#include "server/view_render.h"

namespace paintbrush::server {

// Who sent a message: the DDS envelope's keys.
struct ClientKey {
  std::string session_id;
  std::string client_id;
  uint64_t seq = 0;  // the envelope's sequence number; 0: none (no de-duplication)
};

// Thread safe. Fusion, strokes and semantic updates take the map exclusively; views share it.
// Owns the semantic pipeline (SemanticMapper, with its training thread) and the semantic worker
// thread, which runs one update on the newest frame's view at most every update_period_ms in the
// modes that predict; both stop in the destructor.
class MapServer {
 public:
  // Options must have passed ValidateServerOptions().
  explicit MapServer(const proto::ServerOptions& options);
  ~MapServer();
  MapServer(const MapServer&) = delete;
  MapServer& operator=(const MapServer&) = delete;

  // Checks the ids: non-empty, at most 128 printable characters (MALFORMED_ENVELOPE, counted);
  // an unseen client is admitted within the new-client budgets (Admission::AdmitClient), its
  // DDS participant's (`writer`, empty in-process) and the global one.
  Status CheckIds(const ClientKey& who, const std::string& writer = {});
  // False for well-formed ids of a client the new-client budgets do not admit now (the refusal
  // is counted, as by CheckIds): the DDS side drops such an envelope unread and unanswered.
  // True for every other envelope, bad ids included, which the full checks then refuse.
  bool AdmitsSender(const ClientKey& who, const std::string& writer);
  // Checks the ids and the session binding: a member of the session passes; a client that sends
  // on a session nobody has joined becomes its implicit mapper (the session's only client);
  // anyone else gets CLIENT_ID_MISMATCH.
  Status CheckClient(const ClientKey& who);
  // Transport identity (server/map_server_sessions.cc): checks that DDS participant `writer`
  // (Envelope::writer) owns the client id `who` claims. The first participant to use a client id
  // owns it (bound by sending only where CheckClient binds an implicit member; see the join
  // below); an envelope from any other participant is refused, counted in impersonations_refused
  // and not to be answered (IsImpersonation). An empty writer (in-process) is not checked.
  Status CheckWriter(const ClientKey& who, const std::string& writer);
  static bool IsImpersonation(const Status& status);

  // Sessions (server/map_server_sessions.cc). Joins the session with a role, or leaves it (the
  // member's state is dropped). A rejoin keeps the member's view settings and takes the role it
  // asks for. INVALID_ARGUMENT for a missing role.
  Status ApplyMembership(const ClientKey& who, const proto::Membership& membership) {
    return ApplyMembership(who, membership, "");
  }
  // As above, from DDS participant `writer`, with session ownership (docs/protocol.md): the join
  // that creates a session (none of its members joined) sets its token and displaces members that
  // other participants bound by sending; a closed session needs the token (PERMISSION_DENIED,
  // counted); a client id bound to another participant moves only when its member is away or the
  // join has the session token (else an impersonation, IsImpersonation).
  Status ApplyMembership(const ClientKey& who, const proto::Membership& membership,
                         const std::string& writer);
  // The client's writers are gone (its liveliness lease ran out, or it exited without leaving):
  // frees what the server held for it (strokes, cursor, rate buckets) and keeps its membership
  // and view settings for a rejoin.
  void MemberGone(const ClientKey& who);

  // Validates, fuses and (if asked) renders. Errors leave the map untouched and are counted.
  FrameReply SubmitFrame(const ClientKey& who, const proto::DepthFrame& message);
  Result<proto::RaycastView> RenderView(const ClientKey& who, const proto::ViewRequest& request);
  // Applies one command (stroke, label, mode, view, rename, object query). OK's message says what
  // was done; errors (INVALID_ARGUMENT, NOT_FOUND, RATE_LIMITED) change nothing and are counted.
  // An object query's objects go to *found (may be null), nearest first.
  Status ApplyCommand(const ClientKey& who, const proto::Command& command,
                      std::vector<proto::LayerObject>* found = nullptr);

  // The object layer (server/map_server_objects.cc). A robot's (or mapper's) detections of one
  // scan: rate, role and every field checked (refusals counted), then merged into the layer.
  Status ApplyDetections(const ClientKey& who, const proto::Detections& detections);
  // The layer when it changed since the last snapshot and objects.publish_period_ms has passed
  // since then; nullopt otherwise.
  std::optional<proto::ObjectLayer> TakeObjectLayerUpdate();
  // Blocks until `count` semantic updates have run in all (or timeout_s passed); true if so.
  bool WaitForSemanticUpdates(uint64_t count, double timeout_s) const;

  // Counts a refusal decided outside (malformed envelope, unparsable payload at the edge).
  void CountError(StatusCode code);
  // Counts an error and returns it (for one-line refusals).
  Status Refuse(Status status);
  // The answer to a frame (envelope seq `replaced`) that a newer frame of its client (`by`)
  // replaced before it was fused: RATE_LIMITED, counted as the limit "frames.latest_wins".
  Status RefuseSupersededFrame(uint64_t replaced, uint64_t by);

  proto::ServerStats Stats() const;

  // Persistence (server/map_server_persist.cc, docs/persistence.md). With persist.map_dir set,
  // the constructor resumes the folder (the newest whole snapshot, then its journal) or starts
  // it; frames are journaled before they are fused, commands and memberships before their OK;
  // a thread writes a snapshot every snapshot_period_s. The map's epoch: the folder's when it
  // was resumed, else a new random one.
  uint64_t map_epoch() const { return map_epoch_; }
  // The map's content checksums (TsdfMap::ContentChecksums), to compare two runs' maps.
  std::pair<uint64_t, uint64_t> MapChecksums() const;
  // Writes a snapshot now (clean shutdown); OK without a map folder. Thread safe.
  Status SaveSnapshot();
  // Writes the map as files others open (server/map_server_export.cc): map.vdb (TSDF, weight,
  // colour and label grids) and mesh.ply (the surface-nets mesh with per-vertex colour and
  // class). UNAVAILABLE naming the file that cannot be written. Thread safe.
  Status ExportMap(const std::string& dir);
  // What opening the map folder found and did (restored, replayed, cut), one line each.
  const std::vector<std::string>& persist_notes() const { return persist_notes_; }

  // Mesh blocks (server/map_server_mesh.cc). Blocks fusion changed since the last call. Thread
  // safe.
  std::vector<mesh::DirtyBlock> TakeDirtyBlocks();
  // Waits until blocks are dirty or timeout_ms passed; whether any are. Thread safe.
  bool WaitForDirtyBlocks(int timeout_ms);
  // Waits while a frame is being fused (one counted in frames_fusing_), at most max_ms; the
  // milliseconds waited. Thread safe.
  double WaitWhileFusing(double max_ms);
  // One block's values, copied under the shared map lock (never delays fusion for long).
  map::BlockSamples SampleBlock(const Eigen::Vector3i& block);
  // Blocks' values in order, copied under the shared map lock, which a fusion slice waiting for
  // it gets between two blocks (it waits one block's copy at most). `test`: see
  // TsdfMap::SampleBlock (none: every block copied whole).
  std::vector<map::BlockSamples> SampleBlocks(const std::vector<Eigen::Vector3i>& blocks,
                                              const map::SurfaceTest& test = {});
  // Every member's newest camera position, for the mesher's near-first order.
  std::vector<Eigen::Vector3d> MemberPositions() const;
  // Viewer members that asked for a bandwidth limit, with their followed member's position.
  std::vector<mesh::LimitedViewer> LimitedViewers() const;
  // Their limited streams on `participant` (null when mesh is off).
  std::unique_ptr<mesh::ViewerStreams> StartViewerStreams(const transport::Participant& participant,
                                                          const std::string& partition);
  // The background mesher on this map, publishing through `publish` (null when mesh is off).
  std::unique_ptr<mesh::MeshStreamer> StartMeshStreamer(
      std::function<void(const mesh::EncodedBlock&)> publish);
  const proto::MeshOptions& mesh_options() const { return options_.mesh(); }

 private:
  // Keeps a member's newest camera for viewers (server/map_server_mesh.cc).
  void NoteMemberCamera(const ClientKey& who, const PinholeCamera& camera,
                        const Eigen::Isometry3d& T_W_C);
  // Marks the blocks of fused leaves dirty (each block once, however many of its leaves changed).
  void MarkBlocksDirty(const std::vector<Eigen::Vector3i>& leaf_origins);

  // Per-client state of the semantic side: strokes kept until labelled, and what views show
  // (content, highlighted classes, the latest laser dots as the brush cursor).
  struct ClientSemantics {
    std::map<uint64_t, semantics::Stroke> strokes;  // by stroke id
    uint64_t latest_stroke = 0;
    ViewSettings view;
  };
  // A pose-only member's odometry frame O in the map: the newest accepted estimate (target) and
  // what its views use now (applied), which follows the target in bounded steps.
  struct Alignment {
    Eigen::Isometry3d T_W_O_target = Eigen::Isometry3d::Identity();
    Eigen::Isometry3d T_W_O_applied = Eigen::Isometry3d::Identity();
    // A verified estimate waiting for a second keyframe that agrees with it.
    std::optional<Eigen::Isometry3d> candidate;
    // Odometry position of the keyframe of the newest accepted estimate (the drift since grows).
    std::optional<Eigen::Vector3d> p_O_accepted;
    std::deque<proto::AlignmentEstimate> history;  // the newest last
    uint64_t accepted = 0, rejected = 0;
  };
  // One member of a session. Guarded by clients_mutex_.
  struct Member {
    proto::MemberRole role = proto::MEMBER_ROLE_MAPPER;
    bool present = true;
    bool implicit = false;  // bound by sending without a join: no liveliness
    uint64_t joins = 0, vanished = 0, refused_for_role = 0;
    Alignment alignment;  // kept while the member is away
    // Its newest frame's or view's camera in the map, for viewers (unset before the first).
    std::optional<Eigen::Isometry3d> T_W_C_latest;
    PinholeCamera camera_latest;
    double max_kbps = 0;  // a viewer's limit for its own map-block stream (0: none)
    std::string follow;   // the member its limited stream is ordered around
  };
  // Which DDS participant owns a client id. Guarded by clients_mutex_.
  struct Binding {
    std::string writer;     // Envelope::writer
    bool implicit = false;  // bound by sending, not by a join: a join may take it over
  };
  // What a message asks of the map, for the role check (one row each in kPermissions).
  enum class Action {
    kFrame,
    kStroke,
    kLabel,
    kMode,
    kRename,
    kView,
    kViewRequest,
    kKeyframe,
    kDetections,
    kObjectQuery
  };
  using Bucket = TokenBucket;

  // Fuses a validated frame in slices (AdmissionOptions.fusion_slice_ms) that hold the map
  // exclusively in turn with views and with the slices of other frames; returns the leaves it
  // changed.
  // `journaled` (FrameJournalBody) is written to the journal first; its failure is returned and
  // nothing is fused.
  Result<std::vector<Eigen::Vector3i>> FuseInSlices(const RgbdFrame& frame,
                                                    const std::string& journaled);
  // The fusion turn (fusion_mutex_) for a frame that has held the map exclusively for
  // `service_ms` so far; counted in fusers_waiting_, and its service in waiting_service_ms_,
  // while it waits.
  std::unique_lock<std::mutex> TakeFusionTurn(double service_ms);
  // Whether a frame waiting for the turn has held the map for less than `service_ms`. The frame
  // with the turn then gives it up after its slice: the least served frame goes first, so a
  // small frame fuses at once beside a large one, and frames of equal service alternate.
  bool LesserFuserWaiting(double service_ms) const;
  // Yields the processor until `waiting` falls below `seen` (a waiter took what was released) or
  // a bound of yields passes.
  static void YieldUntilTaken(const std::atomic<int>& waiting, int seen);
  // The map held exclusively for a step of fusion, counted in fusion_lock_waiting_ while it
  // waits, so that the mesher's copy lets it in between two blocks.
  std::unique_lock<std::shared_mutex> LockMapForFusion();
  // The fusion turn at a moment when no frame is partly fused (new frames wait meanwhile): what
  // a snapshot's block copy sees holds each journaled frame whole or not at all.
  std::unique_lock<std::mutex> TakeTurnBetweenFrames();
  // The map held shared for a view at p_W, after the blocks on disk it may reach came back.
  // Counted in views_waiting_ while it waits, so that fusion lets it in between slices.
  std::shared_lock<std::shared_mutex> LockMapForView(const Eigen::Vector3d& p_W);
  // Raycasts and shades the view for the member's settings (resolution, content, cursor).
  Result<proto::RaycastView> Render(const ClientKey& who, const PinholeCamera& requested_camera,
                                    const Eigen::Isometry3d& T_W_C, proto::ImageEncoding encoding,
                                    uint64_t request_id);
  // Frees what these clients (forgotten by admission_ as idle) hold: buckets, strokes, cursor;
  // members bound only by sending go with their view settings, joined members keep theirs.
  void ForgetClients(const std::vector<std::string>& client_ids);
  ViewSettings ViewSettingsOf(const std::string& client_id) const;
  // Interactive highlight: the class under the newest laser dot becomes the highlight, named in
  // the view. Caller holds map_mutex_ (shared).
  void PointHighlight(ViewSettings* settings, proto::RaycastView* view) const;
  // The image the content shows: label views, depth to brightness, or the raycast's shading.
  static void ShadeForContent(const ViewSettings& settings,
                              const std::optional<map::LabelView>& labels,
                              map::RenderedView* rendered);
  // Token bucket of `rate` per second with a one-second burst; false when it is empty.
  bool Admit(std::map<std::string, Bucket>& buckets, const std::string& client_id, double rate);
  static Action ActionOf(const proto::Command& command);
  // PERMISSION_DENIED (counted, and per member) when the sender's role does not allow `action`.
  Status Permit(const ClientKey& who, Action action);
  // Drops the client's strokes, cursor and rate buckets (and a binding made by sending). Caller
  // holds clients_mutex_.
  void FreeClientResourcesLocked(const std::string& client_id);
  // Session ownership for a join from `writer` (see ApplyMembership). Caller holds clients_mutex_.
  Status AdmitJoinLocked(const ClientKey& who, const proto::Membership& membership,
                         const std::string& writer);
  // The creating join takes the session: members other participants bound by sending go.
  void DisplaceImplicitMembersLocked(const std::string& session_id, const std::string& writer);
  // The client id leaves its former owner: its members bound by sending and its state go.
  void DropClientLocked(const std::string& client_id);
  bool PresentAnywhereLocked(const std::string& client_id) const;
  Status RefuseImpersonationLocked(const ClientKey& who, const std::string& writer);
  void FillMemberStats(proto::ServerStats* stats) const;
  Status ApplyStrokeCommand(const ClientKey& who, const proto::LaserStroke& in);
  Status ApplyLabelCommand(const ClientKey& who, const proto::LabelStroke& label);
  Status ApplyViewCommand(const ClientKey& who, const proto::SetView& view);
  // INVALID_ARGUMENT for a depth range, view size or view rate out of bounds.
  Status CheckViewRanges(const proto::SetView& view);
  Status ApplyModeCommand(const proto::SetSemanticMode& command);
  Status ApplyRenameCommand(const proto::RenameClass& rename);
  // Relative pose (server/map_server_alignment.cc): registers a pose-only member's keyframe on
  // the map at the pose its alignment predicts; an accepted estimate becomes its target.
  Status ApplyKeyframeCommand(const ClientKey& who, const proto::Keyframe& keyframe);
  // The map pose of a pose-only member's view from odometry pose T_O_C, one bounded step of its
  // alignment further towards the target; other members' poses are the map's already.
  Eigen::Isometry3d MapPoseOfView(const ClientKey& who, const Eigen::Isometry3d& T_O_C);
  // The pose-only member's alignment, or null. Caller holds clients_mutex_.
  Alignment* AlignmentOfLocked(const ClientKey& who);
  // Keeps a frame's or view request's laser dots as the client's cursor; INVALID_ARGUMENT for a
  // malformed list.
  Status TakeLaserPoints(const ClientKey& who,
                         const google::protobuf::RepeatedField<float>& points_w);
  // Hands the newest view to the semantic worker (latest wins).
  void OfferSemanticView(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C);
  void SemanticLoop();
  void FillSemanticStats(proto::ServerStats* stats) const;
  // The object layer's side (server/map_server_objects.cc): its detectors and layer from
  // objects.detectors_config; queries; the detectors on a fused frame's sparse cloud
  // (objects.detect_on_frames); the markers a view draws; the layer's statistics.
  void InitObjects();
  // A robot's checked detections into the layer (ApplyDetections and journal replay).
  Status PlaceDetections(const ClientKey& who, const proto::Detections& detections);
  void CaptureObjectLayer(proto::PersistedObjectLayer* out) const;
  void RestoreObjectLayer(const proto::PersistedObjectLayer& in);
  Status ApplyObjectQuery(const ClientKey& who, const proto::ObjectQuery& query,
                          std::vector<proto::LayerObject>* found);
  // The newest camera (or sensor) position of `member` in the sender's session.
  Result<Eigen::Vector3d> MemberPosition(const ClientKey& who, const std::string& member) const;
  void DetectOnFrame(const RgbdFrame& frame);
  std::vector<ObjectMarker> ObjectMarkersFor(const ViewSettings& settings,
                                             const std::vector<proto::ClassInfo>& classes) const;
  void FillObjectStats(proto::ServerStats* stats) const;

  // Persistence (server/map_server_persist.cc).
  // `writer` as in ApplyMembership (empty when replaying the journal: no participant to bind).
  Status ChangeMembership(const ClientKey& who, const proto::Membership& membership,
                          const std::string& writer);
  // The command's effect, without the checks at the edge (ApplyCommand and journal replay).
  // `found` as in ApplyCommand (null when replaying the journal).
  Status DispatchCommand(const ClientKey& who, const proto::Command& command,
                         std::vector<proto::LayerObject>* found = nullptr);
  // The journal record of a frame (empty without a map folder); appended, numbered, with
  // map_mutex_ held exclusively so that the journal's order is fusion's.
  std::string FrameJournalBody(const ClientKey& who, const proto::DepthFrame& frame) const;
  Status JournalFrameLocked(const std::string& body);
  // Appends and syncs the record of an applied command or membership (OK without a folder);
  // `applied` is what applying it said.
  Status JournalCommand(const ClientKey& who, const proto::Command& command, const Status& applied);
  Status JournalMembership(const ClientKey& who, const proto::Membership& membership,
                           const Status& applied);
  Status JournalDetections(const ClientKey& who, const proto::Detections& detections);
  void OpenMapFolder();
  // Restores one snapshot (blocks, state) and replays the journals after it; false when the
  // snapshot cannot be read.
  bool RestoreSnapshot(uint64_t index);
  void ReplayJournals(uint64_t from_index, std::map<uint64_t, uint64_t> block_frames);
  void ReplayRecord(const proto::JournalRecord& record, std::map<uint64_t, uint64_t>* held);
  proto::ServerState CaptureState();
  Status ApplyState(const proto::ServerState& state);
  void StartSnapshots();
  void StopSnapshots();
  void SnapshotLoop();
  Status WriteSnapshotBlocks(persist::SnapshotWriter* writer);
  void FillPersistStats(proto::ServerStats* stats) const;
  // De-duplication by (session, client, seq): the answer of a command already applied (a
  // resend), a refusal (counted) for a sequence number at or below the highest applied that is
  // no known resend, or nullopt for a new one (and for seq 0).
  std::optional<Status> KnownSequence(const ClientKey& who);
  void RememberAnswer(const ClientKey& who, const Status& answer);
  void Note(std::string line);

  const proto::ServerOptions options_;
  const map::RaycastOptions raycast_options_;
  const std::chrono::steady_clock::time_point started_;
  StageTimings timings_;
  Admission admission_;  // the cost model at the edge (thread safe)

  mutable std::shared_mutex map_mutex_;
  std::unique_ptr<map::TsdfMap> map_;  // guarded by map_mutex_ (exclusive to fuse)
  // The fusion turn (FuseInSlices): held by the frame doing a step of its fusion.
  std::mutex fusion_mutex_;
  int fusions_in_flight_ = 0;           // frames planned and not finished; guarded by fusion_mutex_
  std::atomic<int> fusers_waiting_{0};  // frames queued for the turn
  mutable std::mutex waiting_service_mutex_;
  // The exclusive map time (ms) each frame queued for the turn has had so far; guarded by
  // waiting_service_mutex_.
  std::multiset<double> waiting_service_ms_;
  std::atomic<int> views_waiting_{0};          // views queued for map_mutex_ (LockMapForView)
  std::atomic<int> fusion_lock_waiting_{0};    // fusion steps queued for it (LockMapForFusion)
  std::atomic<int> between_frames_wanted_{0};  // callers of TakeTurnBetweenFrames waiting
  // Frames waiting for or doing their fusion: views wait a few slices while there are any
  // (LockMapForView), so that the mappers' rate holds under load. Frames larger than
  // admission.views_wait_for_frame_pixels are not counted.
  std::atomic<int> frames_fusing_{0};

  mutable std::mutex clients_mutex_;
  // Guarded by clients_mutex_: session -> its members by client id; per client, the admission
  // bucket (tokens, last refill) for the frame rate limit.
  std::map<std::string, std::map<std::string, Member>> sessions_;
  std::set<std::pair<std::string, std::string>> clients_seen_;  // (session, client) ever bound
  std::map<std::string, Binding> bindings_;                     // by client id
  std::map<std::string, std::string> session_tokens_;  // by session id: closed sessions only
  uint64_t impersonations_refused_ = 0, joins_refused_token_ = 0, implicit_displaced_ = 0;
  std::map<std::string, Bucket> buckets_, command_buckets_, view_buckets_;
  std::map<StatusCode, uint64_t> errors_;
  uint64_t views_rendered_ = 0;
  std::map<std::string, ClientSemantics> client_semantics_;  // by client id
  uint64_t strokes_received_ = 0, commands_applied_ = 0;

  // Guarded by map_mutex_ (exclusive for strokes, modes, renames and updates; shared to read the
  // class table while rendering).
  std::unique_ptr<SemanticMapper> semantics_;

  // The semantic worker. semantic_mutex_ guards pending_view_, stop_ and semantic_updates_.
  mutable std::mutex semantic_mutex_;
  mutable std::condition_variable semantic_cv_;
  std::optional<map::ViewFrustum> pending_view_;
  bool stop_ = false;
  uint64_t semantic_updates_ = 0;
  // Blocks changed since TakeDirtyBlocks, with their first change's wall clock (ns).
  std::mutex dirty_blocks_mutex_;            // guards dirty_blocks_
  std::condition_variable dirty_blocks_cv_;  // notified when blocks become dirty
  std::map<Eigen::Vector3i, int64_t, mesh::BlockLess> dirty_blocks_;

  // The object layer. objects_mutex_ guards objects_.
  struct ObjectsState {
    std::optional<objects::ObjectDetectors> detectors;  // the classes known; detect_on_frames
    std::set<std::string> classes;                      // the detectors' labels
    std::optional<ObjectLayer> layer;
    uint64_t detections_applied = 0, version = 0, published_version = 0, snapshots = 0;
    int64_t latest_stamp_ns = 0;
    std::chrono::steady_clock::time_point last_published;
  };
  mutable std::mutex objects_mutex_;
  ObjectsState objects_;
  // Persistence. journal_ is null without a map folder; frames_journaled_ is guarded by
  // map_mutex_ (exclusive to change); persist_mutex_ guards the snapshot thread's stop flag and
  // the figures below; snapshot_mutex_ serialises snapshots.
  uint64_t map_epoch_ = 0;
  std::unique_ptr<persist::JournalWriter> journal_;
  uint64_t frames_journaled_ = 0;
  uint64_t next_index_ = 0;               // of the next journal or snapshot
  std::vector<uint64_t> kept_snapshots_;  // newest last
  std::vector<std::string> persist_notes_;
  std::mutex snapshot_mutex_;
  // Shared while a command or membership change is applied and journaled, exclusive while a
  // snapshot switches journals and captures the state.
  std::shared_mutex journaled_changes_mutex_;
  mutable std::mutex persist_mutex_;
  std::condition_variable persist_cv_;
  bool persist_stop_ = false;
  uint64_t snapshots_written_ = 0, journal_replayed_ = 0, journal_bytes_cut_ = 0;
  double snapshot_stall_ms_max_ = 0;
  // Per (session, client): the highest seq applied and the answers of the newest commands.
  // Guarded by clients_mutex_.
  struct Sequence {
    uint64_t highest = 0;
    std::map<uint64_t, Status> answers;
  };
  std::map<std::pair<std::string, std::string>, Sequence> sequences_;
  uint64_t duplicates_dropped_ = 0, sequence_refused_ = 0;  // guarded by clients_mutex_
  std::thread snapshot_thread_;

  std::thread semantic_thread_;  // last member: started after everything it uses exists
};

// Converts options to the map's and checks every range; INVALID_ARGUMENT naming the field.
Result<map::TsdfMapOptions> MapOptionsFromProto(const proto::TsdfMapOptions& in);
Status ValidateServerOptions(const proto::ServerOptions& options);
// The object layer's options (server/map_server_objects.cc): the detectors' file, loaded and
// completed (empty: the built-in defaults), and the check of the objects block (INVALID_ARGUMENT
// naming the field).
Result<proto::ObjectsOptions> LoadServerDetectorOptions(const proto::ServerObjectsOptions& options);
Status ValidateServerObjectsOptions(const proto::ServerObjectsOptions& options);
// The mesh blocks' options (server/map_server_mesh.cc); Validate() them.
mesh::MeshStreamerOptions MeshStreamerOptionsFromProto(const proto::MeshOptions& in);
// The defaults of deploy/server.pbtxt, for fields a file leaves out.
proto::ServerOptions DefaultServerOptions();
// The pipeline's mode for a wire mode; INVALID_ARGUMENT for SEMANTIC_MODE_UNSPECIFIED and values
// outside the enum (proto3 keeps unknown numbers).
Result<semantics::SemanticMode> SemanticModeFromProto(proto::SemanticMode mode);
proto::SemanticMode SemanticModeToProto(semantics::SemanticMode mode);

}  // namespace paintbrush::server
