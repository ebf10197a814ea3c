// MapServer's persistence (docs/persistence.md): the map folder opened at start (the newest whole
// snapshot restored, the journals after it replayed, torn tails cut), frames, commands,
// memberships and robots' detections journaled, and the snapshot thread that saves the map block
// by block.
#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <random>

#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "server/map_server.h"
#include "server/persist/files.h"
#include "server/semantics/forest_serial.h"

namespace paintbrush::server {
namespace {

namespace fs = std::filesystem;
constexpr char kEpochFile[] = "EPOCH";
constexpr char kStateFile[] = "state.pb";

uint64_t NewMapEpoch() {
  std::random_device device;
  uint64_t epoch = 0;
  while (epoch == 0) epoch = (static_cast<uint64_t>(device()) << 32) ^ device();
  return epoch;
}

std::string EpochText(uint64_t epoch) {
  char text[24];
  std::snprintf(text, sizeof(text), "%016" PRIx64, epoch);
  return text;
}

proto::SetView ViewToProto(const ViewSettings& v) {
  proto::SetView out;
  out.set_content(v.content);
  out.set_highlight_at_laser(v.highlight_at_laser);
  out.set_near_m(v.near_m);
  out.set_far_m(v.far_m);
  out.set_width(v.width);
  out.set_height(v.height);
  out.set_max_rate_hz(v.max_rate_hz);
  return out;
}

ViewSettings ViewFromProto(const proto::SetView& in,
                           const google::protobuf::RepeatedField<uint32_t>& highlight) {
  ViewSettings v;
  v.content = in.content();
  v.highlight_at_laser = in.highlight_at_laser();
  v.near_m = in.near_m();
  v.far_m = in.far_m();
  v.width = in.width();
  v.height = in.height();
  v.max_rate_hz = in.max_rate_hz();
  for (uint32_t id : highlight) v.highlight.insert(static_cast<semantics::ClassId>(id));
  return v;
}

proto::LaserStroke StrokeToProto(const semantics::Stroke& stroke) {
  proto::LaserStroke out;
  out.set_stroke_id(stroke.id);
  out.set_brush_radius_m(stroke.brush_radius_m);
  for (const Eigen::Vector3f& p : stroke.points_W) {
    out.add_points_w(p.x());
    out.add_points_w(p.y());
    out.add_points_w(p.z());
  }
  return out;
}

semantics::Stroke StrokeFromProto(const proto::LaserStroke& in) {
  semantics::Stroke stroke;
  stroke.id = in.stroke_id();
  stroke.brush_radius_m = in.brush_radius_m();
  for (int i = 0; i + 2 < in.points_w_size(); i += 3) {
    stroke.points_W.emplace_back(in.points_w(i), in.points_w(i + 1), in.points_w(i + 2));
  }
  return stroke;
}

Eigen::Isometry3d PoseOrIdentity(const proto::RigidTransform& pose) {
  Result<Eigen::Isometry3d> T = PoseFromProto(pose);
  return T.ok() ? *T : Eigen::Isometry3d::Identity();
}

// The epoch file's value, or 0 when it is missing or unreadable.
uint64_t ReadEpoch(const std::string& dir) {
  Result<std::string> text = persist::ReadWholeFile((fs::path(dir) / kEpochFile).string());
  if (!text.ok()) return 0;
  try {
    return std::stoull(*text, nullptr, 16);
  } catch (const std::exception&) {
    return 0;
  }
}

}  // namespace

void MapServer::Note(std::string line) {
  std::fprintf(stderr, "paintbrush-server: map folder: %s\n", line.c_str());
  persist_notes_.push_back(std::move(line));
}

// --- Journaling.

std::string MapServer::FrameJournalBody(const ClientKey& who,
                                        const proto::DepthFrame& frame) const {
  if (!journal_) return {};
  proto::JournalRecord record;
  record.set_session_id(who.session_id);
  record.set_client_id(who.client_id);
  record.set_frame(frame.SerializeAsString());
  return record.SerializeAsString();
}

Status MapServer::JournalFrameLocked(const std::string& body) {
  if (!journal_) return Status::Ok();
  // The frame's number follows the record (a second message, so the body need not be parsed
  // again): protobuf merges concatenated messages, the later field wins.
  proto::JournalRecord number;
  number.set_frame_number(frames_journaled_ + 1);
  if (Status s = journal_->Append(body + number.SerializeAsString(), false); !s.ok()) {
    return {StatusCode::kInternal, "the frame was not fused: " + s.message()};
  }
  ++frames_journaled_;
  return Status::Ok();
}

Status MapServer::JournalCommand(const ClientKey& who, const proto::Command& command,
                                 const Status& applied) {
  // Keyframes feed the relative pose, whose result the snapshot keeps; replaying them would
  // re-run registration on a map that differs from the one they met.
  if (!journal_ || command.has_keyframe()) return Status::Ok();
  proto::JournalRecord record;
  record.set_session_id(who.session_id);
  record.set_client_id(who.client_id);
  *record.mutable_command() = command;
  record.set_seq(who.seq);
  record.set_answer_code(static_cast<int32_t>(applied.code()));
  record.set_answer_message(applied.message());
  if (Status s = journal_->Append(record.SerializeAsString(), true); !s.ok()) {
    return {StatusCode::kInternal, "applied (" + applied.message() +
                                       ") but not journaled, so not acknowledged: " + s.message()};
  }
  return Status::Ok();
}

Status MapServer::JournalMembership(const ClientKey& who, const proto::Membership& membership,
                                    const Status& applied) {
  if (!journal_) return applied;
  proto::JournalRecord record;
  record.set_session_id(who.session_id);
  record.set_client_id(who.client_id);
  *record.mutable_membership() = membership;
  if (Status s = journal_->Append(record.SerializeAsString(), true); !s.ok()) {
    return {StatusCode::kInternal, "membership changed but not journaled: " + s.message()};
  }
  return applied;
}

Status MapServer::JournalDetections(const ClientKey& who, const proto::Detections& detections) {
  if (!journal_) return Status::Ok();
  proto::JournalRecord record;
  record.set_session_id(who.session_id);
  record.set_client_id(who.client_id);
  record.set_seq(who.seq);
  *record.mutable_detections() = detections;
  if (Status s = journal_->Append(record.SerializeAsString(), true); !s.ok()) {
    return {StatusCode::kInternal,
            "detections applied but not journaled, so not acknowledged: " + s.message()};
  }
  return Status::Ok();
}

// --- Opening the folder: restore, replay, start the journal.

void MapServer::OpenMapFolder() {
  const std::string& dir = options_.persist().map_dir();
  if (dir.empty()) {
    map_epoch_ = NewMapEpoch();
    return;
  }
  std::error_code error;
  fs::create_directories(dir, error);
  const std::vector<uint64_t> snapshots = persist::ListSnapshots(dir);
  const std::vector<uint64_t> journals = persist::ListJournals(dir);
  map_epoch_ = ReadEpoch(dir);
  bool restored = false;
  for (uint64_t index : snapshots) {
    if (RestoreSnapshot(index)) {
      restored = true;
      break;
    }
  }
  if (!restored && map_epoch_ != 0 && !journals.empty() && journals.front() == 0) {
    // No whole snapshot, but the journal from the folder's start: replay all of it.
    Note("no whole snapshot; replaying the journal from the start");
    ReplayJournals(0, {});
    restored = true;
  }
  if (!restored && (map_epoch_ != 0 || !snapshots.empty() || !journals.empty())) {
    // Unreadable: its files are moved aside, the map starts empty under a new epoch.
    const std::string aside = (fs::path(dir) / ("unreadable-" + EpochText(NewMapEpoch()))).string();
    fs::create_directories(aside, error);
    for (const fs::directory_entry& entry : fs::directory_iterator(dir, error)) {
      const std::string name = entry.path().filename().string();
      if (name.rfind("unreadable-", 0) == 0) continue;
      fs::rename(entry.path(), fs::path(aside) / name, error);
    }
    Note("nothing readable; its files moved to " + aside + ", the map starts empty");
    map_epoch_ = 0;
  }
  if (map_epoch_ == 0) {
    map_epoch_ = NewMapEpoch();
    if (Status s =
            persist::WriteFileDurably((fs::path(dir) / kEpochFile).string(), EpochText(map_epoch_));
        !s.ok()) {
      Note(s.message());
    }
  }
  for (uint64_t i : persist::ListSnapshots(dir)) next_index_ = std::max(next_index_, i + 1);
  for (uint64_t i : persist::ListJournals(dir)) next_index_ = std::max(next_index_, i + 1);
  journal_ = std::make_unique<persist::JournalWriter>();
  if (Status s = journal_->Start(dir, next_index_++); !s.ok()) {
    Note("cannot journal, nothing will be saved: " + s.message());
    journal_.reset();
  }
  Note("map epoch " + EpochText(map_epoch_) + ", " + std::to_string(frames_journaled_) +
       " frames journaled so far");
}

bool MapServer::RestoreSnapshot(uint64_t index) {
  const std::string& dir = options_.persist().map_dir();
  Result<persist::LoadedSnapshot> loaded = persist::LoadSnapshot(dir, index);
  if (!loaded.ok()) {
    Note(loaded.status().message() + "; dropped, trying an older one");
    return false;
  }
  const proto::SnapshotManifest& manifest = loaded->manifest;
  std::map<uint64_t, uint64_t> block_frames;  // block key -> frames its snapshot holds
  {
    std::unique_lock lock(map_mutex_);
    for (int i = 0; i < manifest.files_size(); ++i) {
      const proto::SnapshotFile& file = manifest.files(i);
      const std::string& bytes = loaded->contents[static_cast<size_t>(i)];
      if (file.is_block()) {
        const std::string name = persist::SnapshotPath(dir, index) + "/" + file.name();
        if (Status s = map_->RestoreBlock(file.block_key(), bytes, name); !s.ok()) {
          Note(s.message() + "; that block is dropped");
          continue;
        }
        block_frames[file.block_key()] = file.frames_in();
      } else if (file.name() == kStateFile) {
        proto::ServerState state;
        if (!state.ParseFromString(bytes)) {
          Note("the state file of snapshot " + std::to_string(index) + " is corrupt; dropped");
          continue;
        }
        lock.unlock();
        if (Status s = ApplyState(state); !s.ok()) Note("state not restored: " + s.message());
        lock.lock();
      }
    }
  }
  map_epoch_ = manifest.map_epoch();
  frames_journaled_ = manifest.frames_at_start();
  kept_snapshots_ = {index};
  MarkBlocksDirty(map_->TakeDirtyLeaves());  // restored blocks go to viewers as meshes
  Note("restored snapshot " + std::to_string(index) + " (" + std::to_string(block_frames.size()) +
       " blocks)");
  ReplayJournals(manifest.journal_from(), std::move(block_frames));
  return true;
}

void MapServer::ReplayJournals(uint64_t from_index, std::map<uint64_t, uint64_t> block_frames) {
  const std::string& dir = options_.persist().map_dir();
  Stopwatch watch;
  {
    // Blocks hold the frames up to their copy: no replayed frame may fuse into them again
    // until the replay passes that frame.
    std::vector<uint64_t> keys;
    for (const auto& [key, frames] : block_frames) keys.push_back(key);
    std::unique_lock lock(map_mutex_);
    map_->HoldBlocks(keys, true);
  }
  for (uint64_t index : persist::ListJournals(dir)) {
    if (index < from_index) continue;
    const std::string path = persist::JournalPath(dir, index);
    Result<persist::JournalScan> scan = persist::ScanJournal(path, [&](std::string_view body) {
      proto::JournalRecord record;
      if (!record.ParseFromArray(body.data(), static_cast<int>(body.size()))) {
        Note("journal " + path + ": a record that passed its checksum does not parse");
        return;
      }
      ReplayRecord(record, &block_frames);
      ++journal_replayed_;
    });
    if (!scan.ok()) {
      Note(scan.status().message() + "; skipped");
      continue;
    }
    if (!scan->problem.empty()) {
      Note(scan->problem);
      journal_bytes_cut_ += scan->file_bytes - scan->valid_bytes;
      if (Status s = persist::CutJournal(path, scan->valid_bytes); !s.ok()) Note(s.message());
    }
  }
  std::vector<uint64_t> keys;
  for (const auto& [key, frames] : block_frames) keys.push_back(key);
  std::unique_lock lock(map_mutex_);
  map_->HoldBlocks(keys, false);
  Note("replayed " + std::to_string(journal_replayed_) + " journal records in " +
       std::to_string(static_cast<int>(watch.ElapsedMs())) + " ms");
}

void MapServer::ReplayRecord(const proto::JournalRecord& record,
                             std::map<uint64_t, uint64_t>* held) {
  const ClientKey who{record.session_id(), record.client_id(), record.seq()};
  // A sender bound by sending (no join) is bound again as it was.
  if (!record.has_membership()) CheckClient(who);
  switch (record.record_case()) {
    case proto::JournalRecord::kFrame: {
      proto::DepthFrame message;
      if (!message.ParseFromString(record.frame())) return;
      Result<RgbdFrame> frame = FrameFromProto(message);
      if (!frame.ok()) return;
      std::unique_lock lock(map_mutex_);
      std::vector<uint64_t> release;
      for (auto it = held->begin(); it != held->end();) {
        if (it->second < record.frame_number()) {
          release.push_back(it->first);
          it = held->erase(it);
        } else {
          ++it;
        }
      }
      map_->HoldBlocks(release, false);
      map_->Fuse(*frame);
      MarkBlocksDirty(map_->TakeDirtyLeaves());
      frames_journaled_ = std::max(frames_journaled_, record.frame_number());
      break;
    }
    case proto::JournalRecord::kCommand:
      DispatchCommand(who, record.command());
      RememberAnswer(
          who, Status(static_cast<StatusCode>(record.answer_code()), record.answer_message()));
      break;
    case proto::JournalRecord::kMembership:
      ChangeMembership(who, record.membership(), "");
      break;
    case proto::JournalRecord::kDetections:
      PlaceDetections(who, record.detections());
      break;
    case proto::JournalRecord::RECORD_NOT_SET:
      break;
  }
}

// --- State beside the grids.

proto::ServerState MapServer::CaptureState() {
  proto::ServerState state;
  state.set_map_epoch(map_epoch_);
  {
    std::lock_guard lock(clients_mutex_);
    for (const auto& [session_id, members] : sessions_) {
      for (const auto& [client_id, member] : members) {
        proto::PersistedMember* out = state.add_members();
        out->set_session_id(session_id);
        out->set_client_id(client_id);
        proto::MemberInfo* info = out->mutable_info();
        info->set_role(member.role);
        info->set_present(member.present);
        info->set_implicit(member.implicit);
        info->set_joins(member.joins);
        info->set_vanished(member.vanished);
        info->set_refused_for_role(member.refused_for_role);
        *info->mutable_t_w_o_applied() = PoseToProto(member.alignment.T_W_O_applied);
        for (const auto& e : member.alignment.history) *info->add_alignment_history() = e;
        info->set_alignments_accepted(member.alignment.accepted);
        info->set_alignments_rejected(member.alignment.rejected);
        if (member.T_W_C_latest) {
          *info->mutable_t_w_c_latest() = PoseToProto(*member.T_W_C_latest);
          *info->mutable_camera_latest() = CameraToProto(member.camera_latest);
        }
        *out->mutable_t_w_o_target() = PoseToProto(member.alignment.T_W_O_target);
      }
    }
    for (const auto& [client_id, client] : client_semantics_) {
      proto::PersistedClientStrokes* out = state.add_strokes();
      out->set_client_id(client_id);
      for (const auto& [id, stroke] : client.strokes) *out->add_strokes() = StrokeToProto(stroke);
      out->set_latest_stroke(client.latest_stroke);
      *out->mutable_view() = ViewToProto(client.view);
      for (semantics::ClassId c : client.view.highlight) out->add_highlight(c);
    }
    state.set_strokes_received(strokes_received_);
    state.set_commands_applied(commands_applied_);
    for (const auto& [key, sequence] : sequences_) {
      proto::PersistedSequence* out = state.add_sequences();
      out->set_session_id(key.first);
      out->set_client_id(key.second);
      out->set_highest(sequence.highest);
      for (const auto& [seq, answer] : sequence.answers) {
        out->add_seqs(seq);
        out->add_codes(static_cast<int32_t>(answer.code()));
        out->add_messages(answer.message());
      }
    }
  }
  {
    std::shared_lock lock(map_mutex_);
    state.set_mode(SemanticModeToProto(semantics_->mode()));
    semantics::ClassesToProto(semantics_->classes(), state.mutable_classes());
    state.set_max_classes(semantics_->classes().max_classes());
  }
  // Both are thread safe on their own: no map lock while they are copied.
  semantics::ExamplesToProto(semantics_->examples(), state.mutable_examples());
  semantics_->trainer().Model()->ToProto(state.mutable_forest());
  CaptureObjectLayer(state.mutable_objects());
  return state;
}

Status MapServer::ApplyState(const proto::ServerState& state) {
  Result<semantics::ClassTable> classes =
      semantics::ClassesFromProto(state.classes(), state.max_classes());
  if (!classes.ok()) return classes.status();
  Result<semantics::ForestModel> forest = semantics::ForestModel::FromProto(state.forest());
  {
    std::unique_lock lock(map_mutex_);
    semantics_->mutable_classes() = std::move(classes).value();
    if (Result<semantics::SemanticMode> mode = SemanticModeFromProto(state.mode()); mode.ok())
      semantics_->SetMode(*mode);
    map_->RestoreFramesFused(state.frames_fused());
    if (Status s = semantics::ExamplesFromProto(state.examples(), &semantics_->mutable_examples());
        !s.ok()) {
      Note(s.message());
    }
    if (forest.ok()) {
      semantics_->trainer().Restore(
          std::make_shared<const semantics::ForestModel>(std::move(forest).value()));
    }
  }
  if (state.has_objects()) RestoreObjectLayer(state.objects());
  std::lock_guard lock(clients_mutex_);
  for (const proto::PersistedMember& in : state.members()) {
    Member& member = sessions_[in.session_id()][in.client_id()];
    const proto::MemberInfo& info = in.info();
    member.role = info.role();
    member.present = info.present();
    member.implicit = info.implicit();
    member.joins = info.joins();
    member.vanished = info.vanished();
    member.refused_for_role = info.refused_for_role();
    member.alignment.T_W_O_applied = PoseOrIdentity(info.t_w_o_applied());
    member.alignment.T_W_O_target = PoseOrIdentity(in.t_w_o_target());
    member.alignment.history.assign(info.alignment_history().begin(),
                                    info.alignment_history().end());
    member.alignment.accepted = info.alignments_accepted();
    member.alignment.rejected = info.alignments_rejected();
    clients_seen_.emplace(in.session_id(), in.client_id());
  }
  for (const proto::PersistedClientStrokes& in : state.strokes()) {
    ClientSemantics& client = client_semantics_[in.client_id()];
    for (const proto::LaserStroke& s : in.strokes())
      client.strokes[s.stroke_id()] = StrokeFromProto(s);
    client.latest_stroke = in.latest_stroke();
    client.view = ViewFromProto(in.view(), in.highlight());
  }
  for (const proto::PersistedSequence& in : state.sequences()) {
    Sequence& sequence = sequences_[{in.session_id(), in.client_id()}];
    sequence.highest = in.highest();
    for (int i = 0; i < in.seqs_size() && i < in.codes_size() && i < in.messages_size(); ++i) {
      sequence.answers[in.seqs(i)] = Status(static_cast<StatusCode>(in.codes(i)), in.messages(i));
    }
  }
  strokes_received_ = state.strokes_received();
  commands_applied_ = state.commands_applied();
  return Status::Ok();
}

// --- The snapshot thread.

void MapServer::StartSnapshots() {
  if (!journal_) return;
  snapshot_thread_ = std::thread([this] { SnapshotLoop(); });
}

void MapServer::StopSnapshots() {
  {
    std::lock_guard lock(persist_mutex_);
    persist_stop_ = true;
  }
  persist_cv_.notify_all();
  if (snapshot_thread_.joinable()) snapshot_thread_.join();
}

void MapServer::SnapshotLoop() {
  const proto::PersistOptions& o = options_.persist();
  const auto sync_period = std::chrono::milliseconds(std::max(1, o.journal_sync_ms()));
  const auto snapshot_period =
      std::chrono::milliseconds(static_cast<int64_t>(o.snapshot_period_s() * 1000));
  auto next_snapshot = std::chrono::steady_clock::now() + snapshot_period;
  std::unique_lock lock(persist_mutex_);
  while (!persist_stop_) {
    persist_cv_.wait_for(lock, sync_period);
    if (persist_stop_) break;
    lock.unlock();
    if (Status s = journal_->Sync(); !s.ok())
      std::fprintf(stderr, "journal: %s\n", s.message().c_str());
    if (o.snapshot_period_s() > 0 && std::chrono::steady_clock::now() >= next_snapshot) {
      if (Status s = SaveSnapshot(); !s.ok())
        std::fprintf(stderr, "snapshot: %s\n", s.message().c_str());
      next_snapshot = std::chrono::steady_clock::now() + snapshot_period;
    }
    lock.lock();
  }
}

Status MapServer::SaveSnapshot() {
  if (!journal_) return Status::Ok();
  std::lock_guard serial(snapshot_mutex_);
  const std::string& dir = options_.persist().map_dir();
  const uint64_t index = next_index_++;
  if (Status s = journal_->Prepare(dir, index); !s.ok()) return s;
  proto::SnapshotManifest manifest;
  manifest.set_map_epoch(map_epoch_);
  manifest.set_journal_from(index);
  proto::ServerState state;
  {
    // Commands and membership changes wait while the journal switches and the state is captured,
    // so each is in exactly one of the two.
    const std::unique_lock changes(journaled_changes_mutex_);
    {
      // The journal switches to the new file while fusion waits, so every frame after
      // frames_at_start is in it.
      std::unique_lock lock(map_mutex_);
      Stopwatch hold;  // from when the lock is held: what fusion waits for
      journal_->Switch();
      manifest.set_frames_at_start(frames_journaled_);
      const double held_ms = hold.ElapsedMs();
      lock.unlock();
      std::lock_guard figures(persist_mutex_);
      snapshot_stall_ms_max_ = std::max(snapshot_stall_ms_max_, held_ms);
    }
    state = CaptureState();
    // Frames fused since the switch are in the new journal: the state counts only those before,
    // or a restart would count them twice (and a client resending from that count skip frames).
    state.set_frames_fused(manifest.frames_at_start());
  }
  if (Status s = journal_->Retire(); !s.ok()) return s;
  persist::SnapshotWriter writer;
  if (Status s = writer.Begin(dir, index); !s.ok()) return s;
  if (Status s = writer.AddFile(kStateFile, state.SerializeAsString()); !s.ok()) return s;
  if (Status s = WriteSnapshotBlocks(&writer); !s.ok()) return s;
  if (Status s = writer.Commit(manifest); !s.ok()) return s;
  // The previous snapshot stays (and the journals from its start) in case this one is damaged.
  kept_snapshots_.push_back(index);
  if (kept_snapshots_.size() > 2) kept_snapshots_.erase(kept_snapshots_.begin());
  // With a single snapshot the journals from the folder's start stay too (no fallback else).
  persist::Prune(dir, kept_snapshots_.front(),
                 kept_snapshots_.size() >= 2 ? kept_snapshots_.front() : 0);
  std::lock_guard figures(persist_mutex_);
  ++snapshots_written_;
  return Status::Ok();
}

Status MapServer::WriteSnapshotBlocks(persist::SnapshotWriter* writer) {
  std::vector<uint64_t> keys;
  {
    std::shared_lock lock(map_mutex_);
    keys = map_->SnapshotBlockKeys();
  }
  for (uint64_t key : keys) {
    std::shared_ptr<const map::TsdfMap::BlockCopy> copy;
    proto::SnapshotFile info;
    {
      // One block per slice: fusion waits at most for one block's copy. Between two frames, as
      // fusion runs in slices: frames_in must count only frames the copy holds whole.
      const std::unique_lock turn = TakeTurnBetweenFrames();
      std::shared_lock lock(map_mutex_);
      Stopwatch hold;
      copy = map_->CopyBlockForSnapshot(key);
      info.set_frames_in(frames_journaled_);
      const double held_ms = hold.ElapsedMs();
      lock.unlock();
      std::lock_guard figures(persist_mutex_);
      snapshot_stall_ms_max_ = std::max(snapshot_stall_ms_max_, held_ms);
    }
    if (!copy) continue;
    Result<std::string> bytes = map::TsdfMap::EncodeBlockCopy(*copy);
    if (!bytes.ok()) return bytes.status();
    info.set_block_key(key);
    info.set_is_block(true);
    char name[40];
    std::snprintf(name, sizeof(name), "block-%016" PRIx64 ".vdb", key);
    if (Status s = writer->AddFile(name, *bytes, info); !s.ok()) return s;
  }
  return Status::Ok();
}

std::pair<uint64_t, uint64_t> MapServer::MapChecksums() const {
  std::shared_lock lock(map_mutex_);
  return map_->ContentChecksums();
}

// --- De-duplication.

std::optional<Status> MapServer::KnownSequence(const ClientKey& who) {
  if (who.seq == 0) return std::nullopt;
  std::lock_guard lock(clients_mutex_);
  auto it = sequences_.find({who.session_id, who.client_id});
  if (it == sequences_.end()) return std::nullopt;
  const Sequence& sequence = it->second;
  if (auto known = sequence.answers.find(who.seq); known != sequence.answers.end()) {
    ++duplicates_dropped_;
    return known->second;
  }
  if (who.seq > sequence.highest) return std::nullopt;
  ++sequence_refused_;
  ++errors_[StatusCode::kInvalidArgument];
  return Status(StatusCode::kInvalidArgument,
                "command sequence number " + std::to_string(who.seq) +
                    " is not above the highest applied (" + std::to_string(sequence.highest) +
                    ") and is no resend of a known command: refused as a replay");
}

void MapServer::RememberAnswer(const ClientKey& who, const Status& answer) {
  // Transient refusals are not remembered: a resend may pass.
  if (who.seq == 0 || answer.code() == StatusCode::kRateLimited ||
      answer.code() == StatusCode::kInternal) {
    return;
  }
  constexpr size_t kAnswersKept = 1024;
  std::lock_guard lock(clients_mutex_);
  Sequence& sequence = sequences_[{who.session_id, who.client_id}];
  sequence.highest = std::max(sequence.highest, who.seq);
  sequence.answers[who.seq] = answer;
  while (sequence.answers.size() > kAnswersKept) sequence.answers.erase(sequence.answers.begin());
}

void MapServer::FillPersistStats(proto::ServerStats* stats) const {
  if (journal_) stats->set_journal_records(journal_->records());
  {
    std::lock_guard lock(clients_mutex_);
    stats->set_duplicates_dropped(duplicates_dropped_);
    stats->set_sequence_refused(sequence_refused_);
  }
  std::lock_guard lock(persist_mutex_);
  stats->set_snapshots_written(snapshots_written_);
  stats->set_snapshot_stall_ms_max(snapshot_stall_ms_max_);
  stats->set_journal_replayed(journal_replayed_);
  stats->set_journal_bytes_cut(journal_bytes_cut_);
}

}  // namespace paintbrush::server
