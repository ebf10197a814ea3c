#include "tests/load/load_clients.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <thread>

#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "common/transport/remote_map_service.h"
#include "proto/command.pb.h"
#include "proto/view.pb.h"

namespace paintbrush::load {
namespace {

// Slots at a fixed rate from a start time. A loop waits for its slot, works, and then learns how
// many slots passed meanwhile: those are skipped, not caught up (a late client sends the newest,
// it does not burst).
class Pacer {
 public:
  Pacer(Clock::time_point start, double rate_hz)
      : start_(start), period_(std::chrono::duration<double>(1.0 / rate_hz)) {}

  // Sleeps until the current slot starts; its number.
  int64_t Wait() {
    std::this_thread::sleep_until(SlotStart(slot_));
    return slot_;
  }
  // Moves to the next slot not yet begun; how many were skipped.
  int64_t Advance() {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start_).count();
    const int64_t now_slot = static_cast<int64_t>(std::floor(elapsed / period_.count()));
    const int64_t next = std::max(slot_ + 1, now_slot + 1);
    const int64_t skipped = next - slot_ - 1;
    slot_ = next;
    return skipped;
  }

 private:
  Clock::time_point SlotStart(int64_t slot) const {
    return start_ +
           std::chrono::duration_cast<Clock::duration>(period_ * static_cast<double>(slot));
  }
  const Clock::time_point start_;
  const std::chrono::duration<double> period_;
  int64_t slot_ = 0;
};

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::string NumberedId(const std::string& kind, int index) {
  char id[32];
  std::snprintf(id, sizeof(id), "%s-%02d", kind.c_str(), index + 1);
  return id;
}

// Connects with its own participant and joins the session with `role`.
Result<std::unique_ptr<RemoteMapService>> ConnectAndJoin(const ClientContext& context,
                                                         const std::string& client_id,
                                                         proto::MemberRole role) {
  auto service = RemoteMapService::Connect(context.transport, context.session_id, client_id,
                                           context.options.connect_timeout_s());
  if (!service.ok())
    return Status(service.status().code(), client_id + ": " + service.status().message());
  (*service)->set_reply_timeout_s(context.options.connect_timeout_s());
  // Attached, a restarted client's id stays bound to its killed predecessor until the server
  // sees that participant gone: the join is retried until then.
  const auto deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(context.options.connect_timeout_s()));
  for (Status s = (*service)->Join(role); !s.ok(); s = (*service)->Join(role)) {
    if (!context.options.attach() || s.code() != StatusCode::kPermissionDenied ||
        Clock::now() > deadline || *context.stop) {
      return Status(s.code(), client_id + ": join: " + s.message());
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
  }
  (*service)->set_reply_timeout_s(context.options.reply_timeout_s());
  context.joined->fetch_add(1);
  return service;
}

// The view command each client sends periodically: the users alternate between the two low-vision
// contents (interactive highlight with depth to brightness, and depth to brightness) at their view
// size; the others ask for colour.
proto::Command ViewCommand(bool pose_only, int64_t count, const proto::LoadOptions& options) {
  proto::Command command;
  proto::SetView* view = command.mutable_view();
  if (pose_only) {
    view->set_content(count % 2 == 0 ? proto::VIEW_CONTENT_HIGHLIGHT_DEPTH
                                     : proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
    view->set_highlight_at_laser(true);  // the class under the dot (none: the users send none)
    view->set_near_m(0.5f);
    view->set_far_m(10.0f);
    view->set_width(options.view_width());
    view->set_height(options.view_height());
  } else {
    view->set_content(proto::VIEW_CONTENT_COLOUR);
  }
  return command;
}

// Sends the client's view command when one is due.
class CommandClock {
 public:
  CommandClock(const ClientContext& context, const std::string& client_id, bool pose_only)
      : context_(context), client_id_(client_id), pose_only_(pose_only), next_(Clock::now()) {}

  void MaybeSend(RemoteMapService& service) {
    if (Clock::now() < next_) return;
    next_ += std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(context_.options.command_every_s()));
    const Status answer = service.SendCommand(ViewCommand(pose_only_, sent_++, context_.options));
    if (context_.tally->open()) context_.tally->Command(answer);
    if (answer.ok() && context_.acked != nullptr) context_.acked->Acknowledged(client_id_, "view");
  }

 private:
  const ClientContext& context_;
  const std::string client_id_;
  const bool pose_only_;
  Clock::time_point next_;
  int64_t sent_ = 0;
};

// The mapper's labels (label_every_s): a stroke along the middle row of the surface a fused frame
// shows, then a label of it with a class of its own, both acknowledged before the label is logged.
class SurfaceLabeller {
 public:
  SurfaceLabeller(const ClientContext& context, const std::string& client_id)
      : context_(context), client_id_(client_id), next_(Clock::now()) {}

  void MaybeLabel(const proto::DepthFrame& message, RemoteMapService& service) {
    const double every_s = context_.options.label_every_s();
    if (!(every_s > 0) || Clock::now() < next_) return;
    next_ = Clock::now() +
            std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(every_s));
    Result<RgbdFrame> frame = FrameFromProto(message);
    if (!frame.ok()) return;
    proto::Command stroke = StrokeOnSurface(*frame);
    if (stroke.stroke().points_w_size() < 9) return;  // too little surface in view
    if (!service.SendCommand(stroke).ok()) return;
    proto::Command label;
    label.mutable_label()->set_stroke_id(stroke.stroke().stroke_id());
    label.mutable_label()->set_class_name("soak-" + std::to_string(stroke.stroke().stroke_id()));
    const Status answer = service.SendCommand(label);
    if (answer.ok() && context_.acked != nullptr) {
      context_.acked->Acknowledged(client_id_, "label", label.label().class_name());
    }
  }

 private:
  // Points where the middle image row meets the surface; the id from the wall clock, so a
  // restarted mapper never reuses one.
  static proto::Command StrokeOnSurface(const RgbdFrame& frame) {
    proto::Command c;
    proto::LaserStroke* stroke = c.mutable_stroke();
    stroke->set_stroke_id(static_cast<uint64_t>(WallClockNs() / 1000));
    stroke->set_brush_radius_m(0.1f);
    const int v = frame.depth_m.rows / 2;
    for (int u = frame.depth_m.cols / 5; u < frame.depth_m.cols * 4 / 5; u += 16) {
      const float z = frame.depth_m.at<float>(v, u);
      if (!(z > 0.3f && z < 8.0f)) continue;
      const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, v, z);
      for (int k = 0; k < 3; ++k) stroke->add_points_w(static_cast<float>(p[k]));
    }
    return c;
  }

  const ClientContext& context_;
  const std::string client_id_;
  Clock::time_point next_;
};

// Where pose-only user `index` stands `t_s` into the replay: on the mapper's path, 1.5 s plus half
// a second per user behind it, stepped to the side in turns, the head swaying.
Eigen::Isometry3d UserPose(const ReplayWalk& walk, int index, double t_s) {
  const double behind_s = 1.5 + 0.5 * index;
  Eigen::Isometry3d T_W_C = walk.PoseAt(std::max(0.0, t_s - behind_s));
  const double side_m = 0.4 * ((index % 3) - 1);
  const double sway_rad = 0.08 * std::sin(2.0 * M_PI * 0.3 * t_s + index);
  T_W_C.translate(Eigen::Vector3d(side_m, 0, 0));
  T_W_C.rotate(Eigen::AngleAxisd(sway_rad, Eigen::Vector3d::UnitY()));
  return T_W_C;
}

}  // namespace

int ReplayWalk::IndexOfTick(int64_t tick) const {
  const int64_t n = static_cast<int64_t>(frames_.size());
  if (n <= 1) return 0;
  const int64_t period = 2 * (n - 1);
  const int64_t m = ((tick % period) + period) % period;
  return static_cast<int>(m < n ? m : period - m);
}

Eigen::Isometry3d ReplayWalk::PoseAt(double t_s) const {
  const double ticks = t_s * rate_hz_;
  const int64_t tick = static_cast<int64_t>(std::floor(ticks));
  const double f = ticks - static_cast<double>(tick);
  const Eigen::Isometry3d& a = poses_[IndexOfTick(tick)];
  const Eigen::Isometry3d& b = poses_[IndexOfTick(tick + 1)];
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::Quaterniond(a.linear()).slerp(f, Eigen::Quaterniond(b.linear())).matrix();
  T.translation() = (1 - f) * a.translation() + f * b.translation();
  return T;
}

bool LoadTally::Answered(const Status& status) {
  return status.code() != StatusCode::kTimeout && status.code() != StatusCode::kUnavailable;
}

void LoadTally::View(const std::string& user, double latency_ms) {
  std::lock_guard lock(mutex_);
  totals_.view_latency_ms.push_back(latency_ms);
  ++totals_.user_views[user];
  ++totals_.views;
}

void LoadTally::ViewFailed(const Status& status) {
  std::lock_guard lock(mutex_);
  if (Answered(status)) {
    ++totals_.view_refusals;
    ++totals_.refusals[StatusCodeName(status.code())];
  } else {
    ++totals_.views_unanswered;
  }
}

void LoadTally::ViewSlotsSkipped(int64_t slots) {
  std::lock_guard lock(mutex_);
  totals_.view_slots_skipped += slots;
}

void LoadTally::Frame(const Status& status) {
  std::lock_guard lock(mutex_);
  ++totals_.frames_sent;
  if (status.ok()) {
    ++totals_.frames_fused;
  } else if (Answered(status)) {
    ++totals_.frames_refused;
    ++totals_.refusals[StatusCodeName(status.code())];
  } else {
    ++totals_.frames_unanswered;
  }
}

void LoadTally::FramesDropped(int64_t frames) {
  std::lock_guard lock(mutex_);
  totals_.frames_dropped += frames;
}

void LoadTally::Command(const Status& status) {
  std::lock_guard lock(mutex_);
  ++totals_.commands_sent;
  if (status.ok()) {
    ++totals_.commands_ok;
  } else if (Answered(status)) {
    ++totals_.commands_refused;
    ++totals_.refusals[StatusCodeName(status.code())];
  } else {
    ++totals_.commands_lost;
  }
}

void LoadTally::MapBlocks(int64_t blocks, int64_t bytes) {
  std::lock_guard lock(mutex_);
  totals_.map_blocks += blocks;
  totals_.map_block_bytes += bytes;
}

Result<std::unique_ptr<AckLog>> AckLog::Open(const std::string& path) {
  int fd = -1;
  if (!path.empty()) {
    fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd < 0) return Status(StatusCode::kInternal, "cannot open " + path);
  }
  return std::unique_ptr<AckLog>(new AckLog(fd));
}

AckLog::~AckLog() {
  if (fd_ >= 0) ::close(fd_);
}

void AckLog::Acknowledged(const std::string& client, const std::string& kind,
                          const std::string& detail) {
  ++count_;
  if (fd_ < 0) return;
  const std::string line = client + " " + kind + (detail.empty() ? "" : " " + detail) + "\n";
  if (::write(fd_, line.data(), line.size()) != static_cast<ssize_t>(line.size())) {
    std::fprintf(stderr, "paintbrush-load: acknowledgement log: short write\n");
  }
}

LoadTally::Totals LoadTally::Snapshot() const {
  std::lock_guard lock(mutex_);
  return totals_;
}

Status RunMapper(const ClientContext& context, int index) {
  const std::string id = NumberedId("mapper", index);
  auto service = ConnectAndJoin(context, id, proto::MEMBER_ROLE_MAPPER);
  if (!service.ok()) return service.status();
  const ReplayWalk& walk = *context.walk;
  CommandClock commands(context, id, /*pose_only=*/false);
  SurfaceLabeller labeller(context, id);
  Pacer pacer(context.replay_start, walk.rate_hz());
  while (!*context.stop) {
    const int64_t tick = pacer.Wait();
    proto::DepthFrame frame = walk.FrameOfTick(tick);
    frame.set_frame_index(static_cast<uint64_t>(tick));
    frame.set_stamp_ns(WallClockNs());
    const FrameReply reply = (*service)->SubmitFrame(frame);
    const bool counted = context.tally->open();
    if (counted) context.tally->Frame(reply.status);
    commands.MaybeSend(**service);
    if (reply.status.ok()) labeller.MaybeLabel(frame, **service);
    const int64_t skipped = pacer.Advance();
    if (counted) context.tally->FramesDropped(skipped);
  }
  (void)(*service)->FlushCommands(context.options.reply_timeout_s());
  return (*service)->Leave();
}

Status RunPoseUser(const ClientContext& context, int index) {
  const std::string id = NumberedId("user", index);
  auto service = ConnectAndJoin(context, id, proto::MEMBER_ROLE_POSE_ONLY);
  if (!service.ok()) return service.status();
  const proto::LoadOptions& options = context.options;
  const PinholeCamera camera =
      context.walk->camera().Resized(options.view_width(), options.view_height());
  CommandClock commands(context, id, /*pose_only=*/true);
  commands.MaybeSend(**service);  // the view size and content before the first view
  Pacer pacer(Clock::now(), options.user_rate_hz());
  for (uint64_t request_id = 1; !*context.stop; ++request_id) {
    pacer.Wait();
    proto::ViewRequest request;
    request.set_request_id(request_id);
    *request.mutable_intrinsics() = CameraToProto(camera);
    *request.mutable_t_w_c() =
        PoseToProto(UserPose(*context.walk, index, SecondsSince(context.replay_start)));
    request.set_encoding(proto::IMAGE_JPEG);
    Stopwatch watch;
    const Result<proto::RaycastView> view = (*service)->RequestView(request);
    const double latency_ms = watch.ElapsedMs();
    const bool counted = context.tally->open();
    if (counted && view.ok()) context.tally->View(id, latency_ms);
    if (counted && !view.ok()) context.tally->ViewFailed(view.status());
    commands.MaybeSend(**service);
    const int64_t skipped = pacer.Advance();
    if (counted) context.tally->ViewSlotsSkipped(skipped);
  }
  (void)(*service)->FlushCommands(options.reply_timeout_s());
  return (*service)->Leave();
}

Status RunViewer(const ClientContext& context, int index) {
  const std::string id = NumberedId("viewer", index);
  auto service = ConnectAndJoin(context, id, proto::MEMBER_ROLE_VIEWER);
  if (!service.ok()) return service.status();
  // The map blocks come on the viewers' stream, read on a participant of its own (as
  // paintbrush-viewer does: the service's participant has no reader of it).
  auto participant = transport::Participant::Create(context.transport.domain_id(),
                                                    context.transport.cyclonedds_config());
  if (!participant.ok()) return participant.status();
  auto blocks = transport::EnvelopeReader::Create(**participant, transport::MessageKind::kMapBlock,
                                                  context.transport.partition());
  if (!blocks.ok()) return blocks.status();
  if ((*service)->server_writer().empty()) {
    return Status(StatusCode::kInternal, id + ": the join's answer named no server participant");
  }
  CommandClock commands(context, id, /*pose_only=*/false);
  while (!*context.stop) {
    (*blocks)->WaitForData(0.1);
    int64_t count = 0, bytes = 0;
    for (const transport::Envelope& block : (*blocks)->Take(64)) {
      // Only the server that answered the join writes the map (as paintbrush-viewer reads it).
      if (block.writer != (*service)->server_writer()) continue;
      ++count;
      bytes += static_cast<int64_t>(block.payload.size());
    }
    if (context.tally->open()) context.tally->MapBlocks(count, bytes);
    commands.MaybeSend(**service);
  }
  blocks->reset();
  (void)(*service)->FlushCommands(context.options.reply_timeout_s());
  return (*service)->Leave();
}

}  // namespace paintbrush::load
