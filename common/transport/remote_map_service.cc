#include "common/transport/remote_map_service.h"

#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <thread>

#include "common/stage_timer.h"

namespace paintbrush {

using transport::Audience;
using transport::Envelope;
using transport::EnvelopeReader;
using transport::EnvelopeWriter;
using transport::MessageKind;
using transport::StreamSpec;

namespace {
using Clock = std::chrono::steady_clock;
constexpr size_t kMaxPendingViews = 8;

Clock::time_point After(double seconds) {
  return Clock::now() +
         std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

double SecondsLeft(Clock::time_point deadline) {
  return std::chrono::duration<double>(deadline - Clock::now()).count();
}

Status FromProtoStatus(const proto::Status& s) {
  return {static_cast<StatusCode>(s.code()), s.message()};
}

std::string EpochText(uint64_t epoch) {
  char text[17];
  std::snprintf(text, sizeof(text), "%016" PRIx64, epoch);
  return text;
}

std::string SecondsText(double seconds) {
  char text[32];
  std::snprintf(text, sizeof(text), "%g s", seconds);
  return text;
}
}  // namespace

Result<std::unique_ptr<RemoteMapService>> RemoteMapService::Connect(
    const proto::TransportOptions& transport, const std::string& session_id,
    const std::string& client_id, double connect_timeout_s) {
  std::unique_ptr<RemoteMapService> service(new RemoteMapService(session_id, client_id));
  // Sequence numbers go on rising across restarts of the client (microseconds of the wall
  // clock), so that the server's de-duplication never mistakes a new process's commands for
  // replays.
  service->next_seq_.fill(static_cast<uint64_t>(WallClockNs() / 1000));
  auto participant =
      transport::Participant::Create(transport.domain_id(), transport.cyclonedds_config());
  if (!participant.ok()) return participant.status();
  service->participant_ = std::move(participant).value();
  const std::string partition =
      transport.partition().empty() ? transport::kDefaultPartition : transport.partition();
  if (Status s = service->OpenStreams(partition); !s.ok()) return s;
  if (!service->WaitForServer(connect_timeout_s)) {
    return Status(StatusCode::kUnavailable, "no paintbrush-server answered on DDS domain " +
                                                std::to_string(transport.domain_id()) + " within " +
                                                std::to_string(connect_timeout_s) + " s");
  }
  // Discovery is asymmetric: this side's writers see the server's readers before those readers
  // know the writers, and a first message in between may miss the server. Give the server's side
  // a moment to match (the join is resent anyway). The answers need no wait: the server's writers
  // of this client's partition come once it knows the client, and are transient-local.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  return service;
}

Status RemoteMapService::OpenStreams(const std::string& partition) {
  for (const StreamSpec& stream : transport::kStreams) {
    const size_t i = transport::StreamIndex(stream.kind);
    if (stream.audience == Audience::kViewers) continue;  // a viewer reads those itself
    if (stream.audience == Audience::kServer) {
      auto writer = EnvelopeWriter::Create(*participant_, stream.kind, partition);
      // A role's permissions (DDS Security) leave some streams out, e.g. frames for a pose-only
      // user: such a stream has no writer, and sending on it says why.
      if (!writer.ok() && writer.status().code() == StatusCode::kPermissionDenied) {
        unpermitted_[i] = writer.status().message();
        continue;
      }
      if (!writer.ok()) return writer.status();
      writers_[i] = std::move(writer).value();
    } else {
      // This client's views and statuses come in its own partition; the client filter is a
      // second line should another writer put other clients' envelopes there.
      const bool mine = stream.audience == Audience::kOneClient;
      auto reader = EnvelopeReader::Create(
          *participant_, stream.kind,
          mine ? transport::ClientPartition(partition, client_id_) : partition,
          mine ? client_id_ : "");
      if (!reader.ok()) return reader.status();
      readers_[i] = std::move(reader).value();
    }
  }
  return Status::Ok();
}

Status RemoteMapService::Write(MessageKind kind, const Envelope& envelope) {
  const size_t i = StreamIndex(kind);
  if (!writers_[i]) return Status(StatusCode::kPermissionDenied, unpermitted_[i]);
  return writers_[i]->Write(envelope);
}

bool RemoteMapService::WaitForServer(double timeout_s) {
  // Volatile readers miss what is written before they match: wait for the server's readers. A
  // transient-local stream delivers what was written before, so it needs no wait: the stats, and
  // this client's views and statuses, whose writers the server creates only once it knows the
  // client (docs/protocol.md, "Partitions").
  const auto deadline = After(timeout_s);
  for (const StreamSpec& stream : transport::kStreams) {
    if (stream.durability != transport::Durability::kVolatile) continue;
    if (stream.audience == Audience::kServer && !writers_[StreamIndex(stream.kind)]) continue;
    const bool matched = stream.audience == Audience::kServer
                             ? WriterOf(stream.kind).WaitForReaders(1, SecondsLeft(deadline))
                             : ReaderOf(stream.kind).WaitForWriters(1, SecondsLeft(deadline));
    if (!matched) return false;
  }
  // The stats writer's liveliness is how a vanished server is noticed: it must have been seen.
  EnvelopeReader& stats = ReaderOf(MessageKind::kServerStats);
  while (stats.AliveWriters() < 1) {
    if (SecondsLeft(deadline) <= 0) return false;
    // Liveliness changes wake no wait of ours: look again shortly.
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  server_seen_alive_ = true;
  server_vanished_ = false;
  return true;
}

bool RemoteMapService::ServerVanished() {
  if (server_vanished_) return true;
  EnvelopeReader& stats = ReaderOf(MessageKind::kServerStats);
  if ((server_writer_.empty() ? stats.AliveWriters() : stats.AliveWritersOf(server_writer_)) > 0) {
    server_seen_alive_ = true;
    return false;
  }
  server_vanished_ = server_seen_alive_;
  return server_vanished_;
}

Status RemoteMapService::VanishedStatus() const {
  return Status(StatusCode::kUnavailable, "the server vanished: its liveliness lease of " +
                                              SecondsText(transport::kServerStatsLeaseS) +
                                              " ran out");
}

bool RemoteMapService::Resumed(Status* failure) {
  if (failure->ok() || !ServerVanished()) return false;
  if (!(resume_timeout_s_ > 0)) {
    *failure = VanishedStatus();
    return false;
  }
  Tell(VanishedStatus().message() + "; waiting up to " + SecondsText(resume_timeout_s_) +
       " for a server");
  if (Status s = AwaitServer(resume_timeout_s_); !s.ok()) {
    *failure = s;
    return false;
  }
  return true;
}

Status RemoteMapService::AwaitServer(double timeout_s) {
  if (!WaitForServer(timeout_s)) {
    return Status(StatusCode::kUnavailable,
                  "the server vanished and none came back within " + SecondsText(timeout_s));
  }
  // Answers and views of the vanished server are of no use any more; the rejoin pins the new one.
  server_writer_.clear();
  statuses_.clear();
  status_writers_.clear();
  views_pending_.clear();
  latest_stats_.reset();
  latest_stats_stamp_ns_ = 0;
  // As in Connect: give the new server's readers a moment to match this side's writers.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  if (joined_role_) {
    if (Status s = Join(*joined_role_); !s.ok()) {
      return Status(s.code(), "rejoining the server that came back: " + s.message());
    }
  }
  Tell("a server is back (map epoch " + EpochText(map_epoch_) + "); resuming");
  return Status::Ok();
}

void RemoteMapService::NoteEpoch(uint64_t epoch) {
  if (epoch == 0 || epoch == map_epoch_) return;
  if (!epochs_seen_.insert(epoch).second) return;  // a late answer of a vanished server
  if (map_epoch_ != 0) {
    ++map_resets_;
    Tell("the map was reset: map epoch " + EpochText(epoch) + ", was " + EpochText(map_epoch_) +
         "; what was sent before is not in it");
  }
  map_epoch_ = epoch;
}

Envelope RemoteMapService::MakeEnvelope(MessageKind kind, std::string payload) {
  Envelope e;
  e.session_id = session_id_;
  e.client_id = client_id_;
  e.seq = next_seq_[transport::StreamIndex(kind)]++;
  e.stamp_ns = WallClockNs();
  e.kind = static_cast<int32_t>(kind);
  e.payload = std::move(payload);
  return e;
}

bool RemoteMapService::FromServer(const Envelope& envelope) {
  if (server_writer_.empty() || envelope.writer == server_writer_) return true;
  ++forged_ignored_;
  return false;
}

void RemoteMapService::Drain() {
  for (const Envelope& e : ReaderOf(MessageKind::kStatus).Take(256)) {
    proto::Status s;
    if (FromServer(e) && e.kind == static_cast<int32_t>(MessageKind::kStatus) &&
        s.ParseFromString(e.payload)) {
      NoteEpoch(s.map_epoch());
      const AnswerKey about{s.kind(), s.seq()};
      statuses_[about] = s;
      status_writers_[about] = e.writer;
      while (statuses_.size() > 1024) statuses_.erase(statuses_.begin());
      while (status_writers_.size() > 1024) status_writers_.erase(status_writers_.begin());
    }
  }
  for (const Envelope& e : ReaderOf(MessageKind::kRaycastView).Take(16)) {
    proto::RaycastView v;
    if (FromServer(e) && e.session_id == session_id_ && v.ParseFromString(e.payload)) {
      NoteEpoch(v.map_epoch());
      views_pending_[{v.after_frame(), v.request_id(), v.answers_seq()}] = std::move(v);
      // Views nobody waits for any more (answers after a timeout) must not pile up.
      while (views_pending_.size() > kMaxPendingViews) views_pending_.erase(views_pending_.begin());
    }
  }
  for (const Envelope& e : ReaderOf(MessageKind::kServerStats).Take(16)) {
    proto::ServerStats s;
    if (FromServer(e) && s.ParseFromString(e.payload) && e.stamp_ns >= latest_stats_stamp_ns_) {
      NoteEpoch(s.map_epoch());
      latest_stats_ = std::move(s);
      latest_stats_stamp_ns_ = e.stamp_ns;
    }
  }
}

Result<proto::Status> RemoteMapService::WaitStatus(const Envelope& about) {
  const auto deadline = After(reply_timeout_s_);
  while (true) {
    Drain();
    if (auto it = statuses_.find(AnswerKeyOf(about)); it != statuses_.end()) {
      proto::Status s = it->second;
      statuses_.erase(it);
      return s;
    }
    if (ServerVanished()) return VanishedStatus();
    const double left = SecondsLeft(deadline);
    if (left <= 0) break;
    ReaderOf(MessageKind::kStatus).WaitForData(std::min(left, 0.05));
  }
  return Status(StatusCode::kTimeout, "no answer from the server to message " +
                                          std::to_string(about.seq) + " within " +
                                          std::to_string(reply_timeout_s_) + " s");
}

Result<proto::RaycastView> RemoteMapService::WaitView(uint64_t view_id, bool after_frame,
                                                      uint64_t answers_seq,
                                                      std::optional<AnswerKey> error_of) {
  const auto deadline = After(reply_timeout_s_);
  while (true) {
    Drain();
    if (auto it = views_pending_.find({after_frame, view_id, answers_seq});
        it != views_pending_.end()) {
      proto::RaycastView v = std::move(it->second);
      views_pending_.erase(it);
      return v;
    }
    if (auto it = error_of ? statuses_.find(*error_of) : statuses_.end();
        it != statuses_.end() && it->second.code() != 0) {
      const Status s = FromProtoStatus(it->second);
      statuses_.erase(it);
      return s;
    }
    if (ServerVanished()) return VanishedStatus();
    const double left = SecondsLeft(deadline);
    if (left <= 0) break;
    ReaderOf(MessageKind::kRaycastView).WaitForData(std::min(left, 0.05));
  }
  return Status(StatusCode::kTimeout, "no view " + std::to_string(view_id) +
                                          " from the server within " +
                                          std::to_string(reply_timeout_s_) + " s");
}

FrameReply RemoteMapService::SubmitFrame(const proto::DepthFrame& frame) {
  FrameReply reply = SubmitFrameOnce(frame);
  if (Resumed(&reply.status)) reply = SubmitFrameOnce(frame);
  return reply;
}

FrameReply RemoteMapService::SubmitFrameOnce(const proto::DepthFrame& frame) {
  FrameReply reply;
  const Envelope envelope = MakeEnvelope(MessageKind::kDepthFrame, frame.SerializeAsString());
  if (Status s = Write(MessageKind::kDepthFrame, envelope); !s.ok()) {
    reply.status = s;
    return reply;
  }
  Result<proto::Status> answer = WaitStatus(envelope);
  if (!answer.ok()) {
    reply.status = answer.status();
    return reply;
  }
  reply.status = FromProtoStatus(*answer);
  if (reply.status.ok() && frame.want_view()) {
    // The server sends the view before the acknowledgement, but topics are not ordered.
    Result<proto::RaycastView> view =
        WaitView(frame.frame_index(), true, envelope.seq, std::nullopt);
    if (!view.ok()) {
      reply.status = view.status();
    } else {
      reply.view = std::move(view).value();
    }
  }
  return reply;
}

Result<proto::RaycastView> RemoteMapService::RequestView(const proto::ViewRequest& request) {
  Result<proto::RaycastView> view = RequestViewOnce(request);
  if (view.ok()) return view;
  Status failure = view.status();
  if (Resumed(&failure)) return RequestViewOnce(request);
  return failure;
}

Result<proto::RaycastView> RemoteMapService::RequestViewOnce(const proto::ViewRequest& request) {
  const Envelope envelope = MakeEnvelope(MessageKind::kViewRequest, request.SerializeAsString());
  if (Status s = Write(MessageKind::kViewRequest, envelope); !s.ok()) return s;
  return WaitView(request.request_id(), false, envelope.seq, AnswerKeyOf(envelope));
}

Result<proto::ServerStats> RemoteMapService::GetStats() {
  // Stats are published periodically and kept (transient-local) for late joiners: wait for one
  // published after this call, so the figures include everything this client was answered for.
  // Should the clocks disagree, the newest one seen is returned after the wait.
  const int64_t asked_ns = WallClockNs();
  const auto deadline = Clock::now() + std::chrono::seconds(3);
  while (SecondsLeft(deadline) > 0) {
    Drain();
    if (latest_stats_ && latest_stats_stamp_ns_ >= asked_ns) return *latest_stats_;
    if (ServerVanished()) return VanishedStatus();
    ReaderOf(MessageKind::kServerStats).WaitForData(std::min(SecondsLeft(deadline), 0.1));
  }
  if (!latest_stats_) return Status(StatusCode::kTimeout, "no ServerStats published within 3 s");
  return *latest_stats_;
}

Status RemoteMapService::SendCommand(const proto::Command& command) {
  // The command is kept until answered: after a timeout and after a resumed connection the same
  // envelope (same seq) goes again, and the server answers a resend of a command it applied
  // with its first answer instead of applying it twice.
  const Envelope envelope = MakeEnvelope(MessageKind::kCommand, command.SerializeAsString());
  Status answer = SendCommandOnce(envelope);
  if (answer.code() == StatusCode::kTimeout) answer = SendCommandOnce(envelope);
  if (Resumed(&answer)) answer = SendCommandOnce(envelope);
  return answer;
}

Status RemoteMapService::SendCommandOnce(const Envelope& envelope) {
  if (Status s = Write(MessageKind::kCommand, envelope); !s.ok()) return s;
  Result<proto::Status> answer = WaitStatus(envelope);
  if (!answer.ok()) return answer.status();
  return FromProtoStatus(*answer);
}

Status RemoteMapService::Join(proto::MemberRole role, const proto::Membership& request) {
  proto::Membership membership = request;
  membership.set_role(role);
  membership.set_session_token(session_token_);
  // The first message of a client: while discovery is still settling (many processes starting
  // at once) its answer can miss this client's status reader, so a join unanswered for a while
  // is sent again; a repeated join is harmless (the server counts it as a rejoin). The server
  // admits new clients at a bounded rate: a join refused as RATE_LIMITED waits for a slot, for
  // at most the whole reply timeout.
  constexpr int kAttempts = 4;
  constexpr auto kRateLimitedPause = std::chrono::milliseconds(100);
  const double timeout_s = reply_timeout_s_;
  const auto give_up = After(timeout_s);
  reply_timeout_s_ = timeout_s / kAttempts;
  Result<proto::Status> answer = Status(StatusCode::kTimeout, "join not sent");
  std::optional<AnswerKey> join_key;
  for (int attempt = 0; attempt < kAttempts;) {
    const Envelope envelope =
        MakeEnvelope(MessageKind::kMembership, membership.SerializeAsString());
    if (Status s = Write(MessageKind::kMembership, envelope); !s.ok()) {
      reply_timeout_s_ = timeout_s;
      return s;
    }
    join_key = AnswerKeyOf(envelope);
    answer = WaitStatus(envelope);
    if (answer.ok() && FromProtoStatus(*answer).code() == StatusCode::kRateLimited &&
        Clock::now() + kRateLimitedPause < give_up) {
      std::this_thread::sleep_for(kRateLimitedPause);
      continue;
    }
    if (answer.ok() || answer.status().code() != StatusCode::kTimeout) break;
    ++attempt;
  }
  reply_timeout_s_ = timeout_s;
  if (!answer.ok()) return answer.status();
  const Status joined = FromProtoStatus(*answer);
  if (joined.ok()) {
    joined_role_ = role;
    // The participant that answered the join is the server from now on.
    if (auto it = join_key ? status_writers_.find(*join_key) : status_writers_.end();
        it != status_writers_.end()) {
      server_writer_ = it->second;
    }
  }
  return joined;
}

Status RemoteMapService::Leave() {
  proto::Membership membership;
  membership.set_leave(true);
  joined_role_.reset();
  const Envelope envelope = MakeEnvelope(MessageKind::kMembership, membership.SerializeAsString());
  if (Status s = Write(MessageKind::kMembership, envelope); !s.ok()) return s;
  Result<proto::Status> answer = WaitStatus(envelope);
  if (!answer.ok()) return answer.status();
  return FromProtoStatus(*answer);
}

Result<proto::Status> RemoteMapService::SendRawAndWait(MessageKind stream_kind,
                                                       const Envelope& envelope) {
  if (!transport::IsKnownKind(static_cast<int32_t>(stream_kind)) ||
      transport::StreamOf(stream_kind).audience != Audience::kServer) {
    return Status(
        StatusCode::kInvalidArgument,
        std::string("the server does not read the stream of ") + transport::KindName(stream_kind));
  }
  if (Status s = Write(stream_kind, envelope); !s.ok()) return s;
  return WaitStatus(envelope);
}

}  // namespace paintbrush
