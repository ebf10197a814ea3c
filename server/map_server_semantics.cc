// MapServer's semantic side: client commands (strokes, labels, modes, views, renames), the brush
// cursor, the semantic worker thread and the semantic part of the stats.
#include <algorithm>
#include <cmath>
#include <iterator>
#include <utility>

#include "common/stage_timer.h"
#include "server/map_server.h"
#include "server/semantics/class_name.h"

namespace paintbrush::server {
namespace {

// Commands a client may send per second (a one-second burst) before RATE_LIMITED.
constexpr double kMaxCommandsPerS = 200;
// Laser dots kept per client for the cursor, and the most one frame may carry.
constexpr size_t kCursorPoints = 45;
constexpr int kMaxLaserPointsPerFrame = 16;
constexpr int kMaxStrokePoints = 100000;

Status Invalid(std::string message) { return {StatusCode::kInvalidArgument, std::move(message)}; }

// Every wire mode but SEMANTIC_MODE_UNSPECIFIED beside the pipeline's mode.
constexpr std::pair<proto::SemanticMode, semantics::SemanticMode> kModes[] = {
    {proto::ANNOTATE, semantics::SemanticMode::kAnnotate},
    {proto::TRAIN, semantics::SemanticMode::kTrain},
    {proto::TEST, semantics::SemanticMode::kTest},
    {proto::ALWAYS_ON, semantics::SemanticMode::kAlwaysOn},
};
static_assert(std::size(kModes) == proto::SemanticMode_ARRAYSIZE - 1,
              "every proto::SemanticMode needs a pipeline mode in kModes");

bool AllFinite(const google::protobuf::RepeatedField<float>& values) {
  return std::all_of(values.begin(), values.end(), [](float v) { return std::isfinite(v); });
}

}  // namespace

Status MapServer::ApplyCommand(const ClientKey& who, const proto::Command& command,
                               std::vector<proto::LayerObject>* found) {
  if (Status s = CheckClient(who); !s.ok()) return s;
  if (std::optional<Status> known = KnownSequence(who)) return *known;
  if (!Admit(command_buckets_, who.client_id, kMaxCommandsPerS)) {
    admission_.CountRefusal("commands_per_s_per_client");
    return Refuse({StatusCode::kRateLimited, "more than " + std::to_string(kMaxCommandsPerS) +
                                                 " commands per second; command dropped"});
  }
  if (Status s = Permit(who, ActionOf(command)); !s.ok()) return s;
  Status result;
  {
    const std::shared_lock change(journaled_changes_mutex_);
    result = DispatchCommand(who, command, found);
    // Acknowledged only once journaled (and synced): a command that cannot be is an error.
    if (result.ok()) {
      if (Status s = JournalCommand(who, command, result); !s.ok()) return Refuse(s);
    }
    RememberAnswer(who, result);  // in the same snapshot state or journal as the command
  }
  if (!result.ok()) return Refuse(result);
  std::lock_guard lock(clients_mutex_);
  ++commands_applied_;
  return result;
}

Status MapServer::DispatchCommand(const ClientKey& who, const proto::Command& command,
                                  std::vector<proto::LayerObject>* found) {
  Status result;
  switch (command.command_case()) {
    case proto::Command::kStroke:
      result = ApplyStrokeCommand(who, command.stroke());
      break;
    case proto::Command::kLabel:
      result = ApplyLabelCommand(who, command.label());
      break;
    case proto::Command::kMode:
      result = ApplyModeCommand(command.mode());
      break;
    case proto::Command::kView:
      result = ApplyViewCommand(who, command.view());
      break;
    case proto::Command::kRename:
      result = ApplyRenameCommand(command.rename());
      break;
    case proto::Command::kKeyframe:
      result = ApplyKeyframeCommand(who, command.keyframe());
      break;
    case proto::Command::kQuery:
      result = ApplyObjectQuery(who, command.query(), found);
      break;
    case proto::Command::COMMAND_NOT_SET:
      result = Invalid("the command is empty");
      break;
  }
  return result;
}

Status MapServer::ApplyStrokeCommand(const ClientKey& who, const proto::LaserStroke& in) {
  const std::string name = "stroke " + std::to_string(in.stroke_id());
  if (in.stroke_id() == 0) return Invalid("stroke id 0 is reserved (it names the latest stroke)");
  if (in.points_w_size() == 0 || in.points_w_size() % 3 != 0) {
    return Invalid(name + " has " + std::to_string(in.points_w_size()) +
                   " coordinates; expected x y z triples");
  }
  if (in.points_w_size() / 3 > kMaxStrokePoints) {
    return Invalid(name + " has more than " + std::to_string(kMaxStrokePoints) + " points");
  }
  if (!AllFinite(in.points_w())) return Invalid(name + " has a non-finite coordinate");
  if (in.stamps_ns_size() != 0 && in.stamps_ns_size() != in.points_w_size() / 3) {
    return Invalid(name + " has " + std::to_string(in.stamps_ns_size()) + " stamps for " +
                   std::to_string(in.points_w_size() / 3) + " points");
  }
  if (!(in.brush_radius_m() > 0 && in.brush_radius_m() <= 2)) {
    return Invalid(name + ": brush radius " + std::to_string(in.brush_radius_m()) +
                   " m is outside (0, 2]");
  }
  if (Status s = admission_.CheckStroke(in, options_.map().voxel_size_m()); !s.ok()) return s;
  semantics::Stroke stroke;
  stroke.id = in.stroke_id();
  stroke.brush_radius_m = in.brush_radius_m();
  stroke.points_W.reserve(in.points_w_size() / 3);
  for (int i = 0; i + 2 < in.points_w_size(); i += 3) {
    stroke.points_W.emplace_back(in.points_w(i), in.points_w(i + 1), in.points_w(i + 2));
  }
  const size_t points = stroke.points_W.size();
  std::lock_guard lock(clients_mutex_);
  ClientSemantics& client = client_semantics_[who.client_id];
  std::string note;
  if (auto kept = client.strokes.find(stroke.id); kept != client.strokes.end()) {
    // The same stroke again (a resend) changes nothing; another one under a used id comes from
    // a restarted client whose earlier strokes are stale: the new one replaces it.
    if (kept->second.points_W == stroke.points_W &&
        kept->second.brush_radius_m == stroke.brush_radius_m) {
      return {StatusCode::kOk, name + " already kept"};
    }
    client.strokes.erase(kept);
    note = ", replacing an earlier stroke with this id";
  }
  client.strokes.emplace(stroke.id, std::move(stroke));
  client.latest_stroke = std::max(client.latest_stroke, in.stroke_id());
  while (client.strokes.size() >
         static_cast<size_t>(options_.semantics().max_strokes_per_client())) {
    client.strokes.erase(client.strokes.begin());  // the oldest id
  }
  ++strokes_received_;
  return {StatusCode::kOk, name + " kept (" + std::to_string(points) + " points, " +
                               (in.gesture().empty() ? std::string("stroke") : in.gesture()) + ")" +
                               note};
}

Status MapServer::ApplyLabelCommand(const ClientKey& who, const proto::LabelStroke& label) {
  semantics::Stroke stroke;
  {
    std::lock_guard lock(clients_mutex_);
    auto client = client_semantics_.find(who.client_id);
    const uint64_t id = label.stroke_id() != 0              ? label.stroke_id()
                        : client != client_semantics_.end() ? client->second.latest_stroke
                                                            : 0;
    if (id == 0)
      return {StatusCode::kNotFound, "no stroke from client '" + who.client_id + "' yet"};
    if (client == client_semantics_.end() || !client->second.strokes.contains(id)) {
      return {StatusCode::kNotFound, "no stroke " + std::to_string(id) + " from client '" +
                                         who.client_id + "' (unknown, or dropped as too old)"};
    }
    stroke = client->second.strokes.at(id);
  }
  {
    std::shared_lock lock(map_mutex_);
    if (Status s = admission_.CheckLabelClass(semantics_->classes(), label.class_name()); !s.ok())
      return s;
  }
  // In slices: no slice holds the map long, so fusion and views go on meanwhile.
  const proto::AdmissionOptions& limits = admission_.options();
  const SlicedMapAccess access{[this](const std::function<void()>& read) {
                                 std::shared_lock lock(map_mutex_);
                                 read();
                               },
                               [this](const std::function<void()>& write) {
                                 std::unique_lock lock(map_mutex_);
                                 Stopwatch hold;
                                 write();
                                 timings_.Add("hold_label_write", hold.ElapsedMs());
                                 MarkBlocksDirty(map_->TakeDirtyLeaves());  // new classes
                               },
                               static_cast<size_t>(limits.label_slice_visits()),
                               static_cast<size_t>(limits.label_slice_labels()),
                               static_cast<size_t>(limits.label_slice_examples())};
  Result<semantics::LabelCommandResult> result =
      semantics_->ApplyStroke(stroke, label.class_name(), access);
  if (!result.ok()) return result.status();
  return {StatusCode::kOk, "stroke " + std::to_string(stroke.id) + ": " +
                               std::to_string(result->voxels.size()) + " voxels labelled '" +
                               label.class_name() + "'" +
                               (result->class_created ? " (new class " : " (class ") +
                               std::to_string(result->class_id) + ")"};
}

Result<semantics::SemanticMode> SemanticModeFromProto(proto::SemanticMode mode) {
  for (const auto& [wire, pipeline] : kModes) {
    if (wire == mode) return pipeline;
  }
  return Invalid("unknown semantic mode " + std::to_string(mode) +
                 " (ANNOTATE, TRAIN, TEST or ALWAYS_ON)");
}

proto::SemanticMode SemanticModeToProto(semantics::SemanticMode mode) {
  for (const auto& [wire, pipeline] : kModes) {
    if (pipeline == mode) return wire;
  }
  return proto::SEMANTIC_MODE_UNSPECIFIED;
}

Status MapServer::ApplyModeCommand(const proto::SetSemanticMode& command) {
  Result<semantics::SemanticMode> mode = SemanticModeFromProto(command.mode());
  if (!mode.ok()) return mode.status();
  std::unique_lock lock(map_mutex_);
  semantics_->SetMode(*mode);
  return {StatusCode::kOk, std::string("mode ") + semantics::SemanticModeName(*mode)};
}

Status MapServer::ApplyViewCommand(const ClientKey& who, const proto::SetView& view) {
  if (!proto::ViewContent_IsValid(view.content())) {
    return Invalid("view content " + std::to_string(view.content()) + " is unknown");
  }
  if (Status s = CheckViewRanges(view); !s.ok()) return s;
  std::set<semantics::ClassId> highlight;
  if (ShowsHighlight(view.content()) && !view.highlight_at_laser()) {
    if (view.highlight_classes().empty()) return Invalid("highlight names no class");
    std::shared_lock lock(map_mutex_);
    for (const std::string& name : view.highlight_classes()) {
      Result<semantics::ClassId> id = semantics_->classes().Find(name);
      if (!id.ok()) {
        return {StatusCode::kNotFound,
                "no class " + semantics::QuotedForMessage(name) + " to highlight"};
      }
      highlight.insert(*id);
    }
  }
  std::lock_guard lock(clients_mutex_);
  ViewSettings& settings = client_semantics_[who.client_id].view;
  settings.content = view.content();
  settings.highlight = std::move(highlight);
  settings.highlight_at_laser = view.highlight_at_laser() && ShowsHighlight(view.content());
  const bool default_range = view.near_m() == 0 && view.far_m() == 0;
  settings.near_m = default_range ? ViewSettings{}.near_m : view.near_m();
  settings.far_m = default_range ? ViewSettings{}.far_m : view.far_m();
  settings.width = view.width();
  settings.height = view.height();
  settings.max_rate_hz = view.max_rate_hz();
  std::string what = "views show " + proto::ViewContent_Name(view.content());
  if (settings.highlight_at_laser) what += " of the class under the laser dot";
  for (const std::string& name : view.highlight_classes()) what += " " + name;
  return {StatusCode::kOk, what};
}

Status MapServer::CheckViewRanges(const proto::SetView& view) {
  const bool default_range = view.near_m() == 0 && view.far_m() == 0;
  if (!default_range && !(view.near_m() >= 0 && view.far_m() > view.near_m() &&
                          view.far_m() <= options_.raycast().max_range_m())) {
    return Invalid(
        "depth range " + std::to_string(view.near_m()) + ".." + std::to_string(view.far_m()) +
        " m must have 0 <= near < far <= " + std::to_string(options_.raycast().max_range_m()));
  }
  constexpr int kMaxSide = 4096;
  if (view.width() < 0 || view.height() < 0 || view.width() > kMaxSide ||
      view.height() > kMaxSide || (view.width() == 0) != (view.height() == 0)) {
    return Invalid("view size " + std::to_string(view.width()) + "x" +
                   std::to_string(view.height()) + " must be both 0 or both in 1.." +
                   std::to_string(kMaxSide));
  }
  if (!(view.max_rate_hz() >= 0 && view.max_rate_hz() <= 1000)) {
    return Invalid("view rate " + std::to_string(view.max_rate_hz()) + " Hz is outside 0..1000");
  }
  return Status::Ok();
}

Status MapServer::ApplyRenameCommand(const proto::RenameClass& rename) {
  if (Status s = admission_.CheckClassText(rename.to()); !s.ok()) return s;
  std::unique_lock lock(map_mutex_);
  Result<semantics::ClassId> id = semantics_->classes().Find(rename.from());
  if (!id.ok()) {
    return {StatusCode::kNotFound,
            "no class " + semantics::QuotedForMessage(rename.from()) + " to rename"};
  }
  if (Status s = semantics_->mutable_classes().Rename(*id, rename.to()); !s.ok()) return s;
  return {StatusCode::kOk, "class '" + rename.from() + "' is now '" + rename.to() + "'"};
}

Status MapServer::TakeLaserPoints(const ClientKey& who,
                                  const google::protobuf::RepeatedField<float>& points_w) {
  const int n = points_w.size();
  if (n == 0) return Status::Ok();
  if (n % 3 != 0 || n / 3 > kMaxLaserPointsPerFrame) {
    return Invalid("laser_points_w has " + std::to_string(n) + " values; expected up to " +
                   std::to_string(kMaxLaserPointsPerFrame) + " x y z triples");
  }
  if (!AllFinite(points_w)) return Invalid("laser_points_w has a non-finite value");
  std::lock_guard lock(clients_mutex_);
  std::vector<Eigen::Vector3f>& cursor = client_semantics_[who.client_id].view.laser_points_W;
  for (int i = 0; i < n; i += 3) {
    cursor.emplace_back(points_w[i], points_w[i + 1], points_w[i + 2]);
  }
  if (cursor.size() > kCursorPoints) cursor.erase(cursor.begin(), cursor.end() - kCursorPoints);
  return Status::Ok();
}

void MapServer::OfferSemanticView(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) {
  map::ViewFrustum view;
  // Half resolution is plenty to decide which voxels the view sees, at a quarter of the raycast;
  // and no more than the glasses' half resolution, so that a larger frame costs the semantic
  // worker no more than theirs (a 2 MPix frame's half is 960x540, seven times as many rays).
  constexpr double kMaxViewPixels = 320.0 * 240.0;
  const double pixels = static_cast<double>(camera.width) * camera.height;
  const double scale = std::min(0.5, std::sqrt(kMaxViewPixels / std::max(pixels, 1.0)));
  view.camera = camera.Resized(std::max(1, static_cast<int>(camera.width * scale)),
                               std::max(1, static_cast<int>(camera.height * scale)));
  view.T_W_C = T_W_C;
  view.max_depth_m = options_.map().max_depth_m();
  {
    std::lock_guard lock(semantic_mutex_);
    pending_view_ = std::move(view);
  }
  semantic_cv_.notify_all();  // the cv also wakes WaitForSemanticUpdates()
}

void MapServer::SemanticLoop() {
  const auto period = std::chrono::milliseconds(options_.semantics().update_period_ms());
  auto next = std::chrono::steady_clock::now();
  while (true) {
    map::ViewFrustum view;
    {
      std::unique_lock lock(semantic_mutex_);
      semantic_cv_.wait(lock, [&] { return stop_ || pending_view_.has_value(); });
      if (stop_) return;
      // At most one update per period; the newest view offered meanwhile wins.
      if (semantic_cv_.wait_until(lock, next, [&] { return stop_; })) return;
      view = std::move(*pending_view_);
      pending_view_.reset();
    }
    next = std::chrono::steady_clock::now() + period;
    // Reading (visibility, features, forest) shares the map with views; the CRF runs on a copy
    // without the map; only writing the labels takes it exclusively. Meanwhile fusion and
    // commands may change the map: labels decided on the slightly older state still go through
    // the label rule (user labels always win).
    std::shared_lock read(map_mutex_);
    if (!semantics::PredictsIn(semantics_->mode())) continue;
    view.depth_m = map_->Raycast(view.camera, view.T_W_C, raycast_options_).depth_m;
    Stopwatch watch;
    SemanticUpdateLocking locking;
    locking.done_reading = [&] { read.unlock(); };
    locking.write = [this](const std::function<void()>& write) {
      std::unique_lock lock(map_mutex_);
      Stopwatch hold;
      write();
      MarkBlocksDirty(map_->TakeDirtyLeaves());  // the labels' blocks, for viewers' classes
      timings_.Add("hold_semantic_write", hold.ElapsedMs());
    };
    locking.labels_per_write = static_cast<size_t>(admission_.options().label_slice_labels());
    const SemanticUpdateSummary summary = semantics_->Update(view, locking);
    if (read.owns_lock()) read.unlock();
    timings_.Add("semantic_update", watch.ElapsedMs());
    timings_.Add("semantic_features", summary.features_ms);
    timings_.Add("semantic_predict", summary.predict_ms);
    timings_.Add("semantic_crf", summary.crf_ms);
    {
      std::lock_guard lock(semantic_mutex_);
      ++semantic_updates_;
    }
    semantic_cv_.notify_all();
  }
}

bool MapServer::WaitForSemanticUpdates(uint64_t count, double timeout_s) const {
  std::unique_lock lock(semantic_mutex_);
  return semantic_cv_.wait_for(lock, std::chrono::duration<double>(timeout_s),
                               [&] { return semantic_updates_ >= count; });
}

void MapServer::FillSemanticStats(proto::ServerStats* stats) const {
  {
    std::shared_lock lock(map_mutex_);
    stats->set_semantic_mode(SemanticModeToProto(semantics_->mode()));
    const map::LabelCounts counts = map_->CountLabels();
    stats->set_voxels_user_labelled(
        counts.by_provenance[static_cast<int>(semantics::Provenance::kUser)]);
    stats->set_voxels_propagated(
        counts.by_provenance[static_cast<int>(semantics::Provenance::kPropagated)]);
    stats->set_voxels_predicted(
        counts.by_provenance[static_cast<int>(semantics::Provenance::kPredicted)]);
    for (proto::ClassInfo& c : ClassInfos(semantics_->classes()))
      *stats->add_classes() = std::move(c);
    stats->set_classes_created(static_cast<uint32_t>(semantics_->classes().created()));
    stats->set_max_classes(static_cast<uint32_t>(semantics_->classes().max_classes()));
    stats->set_forest_updates(semantics_->trainer().stats().updates);
  }
  {
    std::lock_guard lock(clients_mutex_);
    stats->set_strokes_received(strokes_received_);
    stats->set_commands_applied(commands_applied_);
  }
  std::lock_guard lock(semantic_mutex_);
  stats->set_semantic_updates(semantic_updates_);
}

}  // namespace paintbrush::server
