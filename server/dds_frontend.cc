#include "server/dds_frontend.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <iterator>
#include <optional>
#include <random>

#include <google/protobuf/message_lite.h>

#include "common/stage_timer.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/map_block.pb.h"
#include "proto/objects.pb.h"
#include "proto/session.pb.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"
#include "server/mesh/map_block_proto.h"

namespace paintbrush::server {

using transport::Audience;
using transport::Envelope;
using transport::EnvelopeReader;
using transport::EnvelopeWriter;
using transport::MessageKind;
using transport::StreamIndex;
using transport::StreamSpec;

namespace {
constexpr double kPollS = 0.1;  // how often loops look at stop_
// A sender silent this long starts its numbering anew (SequenceGaps).
constexpr double kForgetSenderS = 120;

ClientKey KeyOf(const Envelope& envelope) {
  return {envelope.session_id, envelope.client_id, envelope.seq};
}

// The participant an envelope came from. One whose writer was gone before Take could look it up
// counts as "unknown", a participant that owns no client id it did not bind itself.
const std::string& SenderOf(const Envelope& envelope) {
  static const std::string kUnknown = "unknown";
  return envelope.writer.empty() ? kUnknown : envelope.writer;
}

// Ids the server's id check accepts (non-empty, at most 128 printable characters): only such a
// client, admitted by the new-client budgets, gets writers of its own partition. An envelope with
// other ids is refused and counted but not answered, so that a flood of ever new malformed ids
// cannot make the server create writers for them.
bool AnswerableIds(const Envelope& envelope) {
  constexpr size_t kMaxIdLength = 128;
  const auto well_formed = [](const std::string& id) {
    return !id.empty() && id.size() <= kMaxIdLength &&
           std::all_of(id.begin(), id.end(),
                       [](char c) { return std::isprint(static_cast<unsigned char>(c)) != 0; });
  };
  return well_formed(envelope.session_id) && well_formed(envelope.client_id);
}

}  // namespace

// The handler of every stream the server reads.
constexpr DdsFrontend::HandlerRow DdsFrontend::kHandlers[] = {
    // kind, handler, needs_member, on_gone
    {MessageKind::kDepthFrame, &DdsFrontend::OnDepthFrame, true, nullptr},
    {MessageKind::kViewRequest, &DdsFrontend::OnViewRequest, true, nullptr},
    {MessageKind::kCommand, &DdsFrontend::OnCommand, true, nullptr},
    {MessageKind::kMembership, &DdsFrontend::OnMembership, false, &DdsFrontend::OnMemberGone},
    {MessageKind::kDetections, &DdsFrontend::OnDetections, true, nullptr},
};

Result<std::unique_ptr<DdsFrontend>> DdsFrontend::Create(MapServer* server,
                                                         const proto::ServerOptions& options) {
  static_assert(
      [] {
        for (const StreamSpec& stream : transport::kStreams) {
          int handlers = 0;
          for (const HandlerRow& row : kHandlers) handlers += row.kind == stream.kind;
          if (handlers != (stream.audience == Audience::kServer ? 1 : 0)) return false;
        }
        return std::size(kHandlers) <= transport::kStreamCount;
      }(),
      "kHandlers needs exactly one row per Audience::kServer stream and none for the others");
  const proto::TransportOptions& transport = options.transport();
  std::unique_ptr<DdsFrontend> frontend(new DdsFrontend(server, options));
  auto participant =
      transport::Participant::Create(transport.domain_id(), transport.cyclonedds_config());
  if (!participant.ok()) return participant.status();
  frontend->participant_ = std::move(participant).value();
  if (Status s = frontend->InstallGate(options.admission()); !s.ok()) return s;
  if (Status s = frontend->OpenStreams(transport.partition()); !s.ok()) return s;
  DdsFrontend* f = frontend.get();
  for (const HandlerRow& row : kHandlers) f->threads_.emplace_back([f, &row] { f->Serve(row); });
  for (int i = 0; i < std::max(1, options.frame_workers()); ++i) {
    f->threads_.emplace_back([f] { f->FrameWorker(); });
  }
  f->threads_.emplace_back([f] { f->StatsLoop(); });
  f->viewer_streams_ = server->StartViewerStreams(*f->participant_, transport.partition());
  f->mesh_streamer_ = server->StartMeshStreamer([f](const mesh::EncodedBlock& block) {
    f->PublishBlock(block);
    if (f->viewer_streams_) f->viewer_streams_->Offer(block);
  });
  return frontend;
}

Status DdsFrontend::InstallGate(const proto::AdmissionOptions& admission) {
  // Twice the participant's budget of new client ids, per writer (a participant has one per
  // stream): the gate refuses nothing that admission would admit and bounds the instances a
  // flood under ever new ids makes DDS keep.
  std::vector<MessageKind> kinds;
  for (const StreamSpec& stream : transport::kStreams) {
    if (stream.audience == Audience::kServer) kinds.push_back(stream.kind);
  }
  const double rate = 2 * admission.max_new_clients_per_s_per_participant();
  auto gate = transport::InstanceGate::Install(
      *participant_, kinds, {rate, std::max(1.0, rate), admission.client_idle_timeout_s()});
  if (!gate.ok()) return gate.status();
  gate_ = std::move(gate).value();
  return Status::Ok();
}

uint64_t DdsFrontend::NewMapEpoch() {
  std::random_device device;
  uint64_t epoch = 0;
  while (epoch == 0) epoch = (static_cast<uint64_t>(device()) << 32) ^ device();
  return epoch;
}

Status DdsFrontend::OpenStreams(const std::string& partition) {
  for (const StreamSpec& stream : transport::kStreams) {
    const size_t i = StreamIndex(stream.kind);
    if (stream.audience == Audience::kServer) {
      auto reader = EnvelopeReader::Create(*participant_, stream.kind, partition);
      if (!reader.ok()) return reader.status();
      readers_[i] = std::move(reader).value();
      gaps_[i] = std::make_unique<SequenceGaps>(kForgetSenderS);
    } else if (stream.audience != Audience::kOneClient) {
      auto writer = EnvelopeWriter::Create(*participant_, stream.kind, partition);
      if (!writer.ok()) return writer.status();
      writers_[i] = std::move(writer).value();
    }
  }
  return Status::Ok();
}

DdsFrontend::~DdsFrontend() {
  stop_ = true;
  frames_.Stop();
  for (std::thread& t : threads_) {
    if (t.joinable()) t.join();
  }
}

Status DdsFrontend::CheckEnvelope(const Envelope& envelope, const HandlerRow& row) {
  const MessageKind expected = row.kind;
  if (envelope.kind != static_cast<int32_t>(expected)) {
    return server_->Refuse(
        {StatusCode::kMalformedEnvelope,
         "kind " + std::to_string(envelope.kind) +
             (transport::IsKnownKind(envelope.kind)
                  ? std::string(" (") +
                        transport::KindName(static_cast<MessageKind>(envelope.kind)) + ")"
                  : std::string(" (unknown)")) +
             " does not belong on this stream; expected " + transport::KindName(expected)});
  }
  if (envelope.payload.size() > max_payload_bytes_) {
    return server_->Refuse(
        {StatusCode::kMalformedEnvelope, "payload of " + std::to_string(envelope.payload.size()) +
                                             " bytes exceeds the limit of " +
                                             std::to_string(max_payload_bytes_)});
  }
  if (envelope.payload.empty()) {
    return server_->Refuse({StatusCode::kMalformedEnvelope, "payload is empty"});
  }
  if (!row.needs_member) return server_->CheckIds(KeyOf(envelope), SenderOf(envelope));
  if (Status s = server_->CheckWriter(KeyOf(envelope), SenderOf(envelope)); !s.ok()) return s;
  return server_->CheckClient(KeyOf(envelope));
}

Envelope DdsFrontend::ReplyTo(const Envelope& about, MessageKind kind, std::string payload) {
  Envelope reply;
  reply.session_id = about.session_id;
  reply.client_id = about.client_id;
  reply.seq = next_seq_.fetch_add(1);
  reply.stamp_ns = WallClockNs();
  reply.kind = static_cast<int32_t>(kind);
  reply.payload = std::move(payload);
  return reply;
}

std::shared_ptr<DdsFrontend::ClientChannel> DdsFrontend::ChannelOf(const std::string& client_id,
                                                                   const std::string& sender) {
  const auto now = std::chrono::steady_clock::now();
  std::shared_ptr<ClientChannel> replaced;  // deleted out of the lock
  std::lock_guard<std::mutex> lock(channels_mutex_);
  if (auto it = channels_.find(client_id); it != channels_.end()) {
    if (it->second->sender == sender) {
      it->second->last_used = now;
      return it->second;
    }
    // The id moved to another participant (a restarted client): what the old writers keep for
    // late readers was not written to this one.
    replaced = std::move(it->second);
    channels_.erase(it);
  }
  auto channel = std::make_shared<ClientChannel>();
  channel->sender = sender;
  const std::string partition = transport::ClientPartition(partition_, client_id);
  for (const StreamSpec& stream : transport::kStreams) {
    if (stream.audience != Audience::kOneClient) continue;
    auto writer = EnvelopeWriter::Create(*participant_, stream.kind, partition);
    if (!writer.ok()) {
      std::fprintf(stderr, "paintbrush-server: no %s writer in partition %s: %s\n", stream.topic,
                   partition.c_str(), writer.status().ToString().c_str());
      return nullptr;
    }
    channel->writers[StreamIndex(stream.kind)] = std::move(writer).value();
  }
  channel->last_used = now;
  channels_[client_id] = channel;
  return channel;
}

Status DdsFrontend::WriteToClient(const Envelope& reply, const Envelope& about) {
  const std::shared_ptr<ClientChannel> channel = ChannelOf(reply.client_id, SenderOf(about));
  if (!channel) return Status(StatusCode::kUnavailable, "no writers in the client's partition");
  return channel->writers[StreamIndex(static_cast<MessageKind>(reply.kind))]->Write(reply);
}

void DdsFrontend::ForgetIdleChannels() {
  const auto idle_since = std::chrono::steady_clock::now() -
                          std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                              std::chrono::duration<double>(channel_idle_s_));
  std::vector<std::shared_ptr<ClientChannel>> idle;  // their writers are deleted out of the lock
  std::lock_guard<std::mutex> lock(channels_mutex_);
  for (auto it = channels_.begin(); it != channels_.end();) {
    if (it->second->last_used < idle_since) {
      idle.push_back(std::move(it->second));
      it = channels_.erase(it);
    } else {
      ++it;
    }
  }
}

void DdsFrontend::Answer(const Envelope& about, const Status& status,
                         const std::vector<proto::LayerObject>& objects) {
  proto::Status message;
  for (const proto::LayerObject& o : objects) *message.add_objects() = o;
  message.set_code(static_cast<proto::StatusCode>(status.code()));
  message.set_message(status.message());
  message.set_seq(about.seq);
  message.set_kind(about.kind);
  message.set_map_epoch(map_epoch_);
  if (Status s =
          WriteToClient(ReplyTo(about, MessageKind::kStatus, message.SerializeAsString()), about);
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot answer %s/%s: %s\n", about.session_id.c_str(),
                 about.client_id.c_str(), s.ToString().c_str());
  }
}

void DdsFrontend::SendView(const Envelope& about, proto::RaycastView* view) {
  view->set_map_epoch(map_epoch_);
  view->set_answers_seq(about.seq);
  if (Status s = WriteToClient(ReplyTo(about, MessageKind::kRaycastView, view->SerializeAsString()),
                               about);
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot send view to %s: %s\n", about.client_id.c_str(),
                 s.ToString().c_str());
  }
}

void DdsFrontend::Serve(const HandlerRow& row) {
  EnvelopeReader& reader = *readers_[StreamIndex(row.kind)];
  while (!stop_) {
    if (!reader.WaitForData(kPollS)) continue;
    std::vector<Envelope> gone;
    // Clients the new-client budgets do not admit are dropped before their payload is copied
    // (counted, not answered): a flood under ever new ids costs the server little.
    const auto admitted = [this](const Envelope& e) {
      return server_->AdmitsSender(KeyOf(e), SenderOf(e));
    };
    for (Envelope& envelope : reader.Take(16, row.on_gone != nullptr ? &gone : nullptr, admitted)) {
      const Status s = CheckEnvelope(envelope, row);
      // Unadmitted and malformed ids and impersonators are counted, not answered (an
      // impersonator's answer would go to the client it claims to be), nor are their numbers kept.
      const bool answered = s.ok() || (!Admission::IsUnadmittedClient(s) &&
                                       !MapServer::IsImpersonation(s) && AnswerableIds(envelope));
      if (answered) NoteSequence(row.kind, envelope);
      if (!s.ok()) {
        if (answered) Answer(envelope, s);
        continue;
      }
      (this->*row.handle)(std::move(envelope));
    }
    for (Envelope& ids : gone) (this->*row.on_gone)(std::move(ids));
  }
}

void DdsFrontend::NoteSequence(MessageKind stream_kind, const Envelope& envelope) {
  const size_t stream = StreamIndex(stream_kind);
  const uint64_t missing =
      gaps_[stream]->Note(envelope.writer, envelope.session_id, envelope.client_id, envelope.seq,
                          SequenceGaps::Clock::now());
  if (missing > 0) dropped_[stream].fetch_add(missing, std::memory_order_relaxed);
}

void DdsFrontend::FrameWorker() {
  while (!stop_) {
    std::optional<Envelope> frame = frames_.Take(kPollS);
    if (!frame) continue;
    FuseFrame(*frame);
    frames_.Done(*frame);
  }
}

bool DdsFrontend::Parse(const Envelope& envelope, google::protobuf::MessageLite* message) {
  if (message->ParseFromString(envelope.payload)) return true;
  Answer(envelope, server_->Refuse({StatusCode::kUnparsablePayload,
                                    "payload is not a " + message->GetTypeName() + " (" +
                                        std::to_string(envelope.payload.size()) + " bytes)"}));
  return false;
}

void DdsFrontend::OnDepthFrame(Envelope envelope) {
  const uint64_t seq = envelope.seq;
  if (std::optional<Envelope> replaced = frames_.Put(std::move(envelope))) {
    Answer(*replaced, server_->RefuseSupersededFrame(replaced->seq, seq));
  }
}

void DdsFrontend::FuseFrame(const Envelope& envelope) {
  proto::DepthFrame frame;
  if (!Parse(envelope, &frame)) return;
  FrameReply reply = server_->SubmitFrame(KeyOf(envelope), frame);
  if (reply.view) SendView(envelope, &*reply.view);
  Answer(envelope, reply.status);  // OK acknowledges the frame as fused
}

void DdsFrontend::OnViewRequest(Envelope envelope) {
  proto::ViewRequest request;
  if (!Parse(envelope, &request)) return;
  Result<proto::RaycastView> view = server_->RenderView(KeyOf(envelope), request);
  if (view.ok()) {
    SendView(envelope, &*view);
  } else {
    Answer(envelope, view.status());
  }
}

void DdsFrontend::OnCommand(Envelope envelope) {
  proto::Command command;
  if (!Parse(envelope, &command)) return;
  std::vector<proto::LayerObject> found;  // an object query's answer
  const Status status = server_->ApplyCommand(KeyOf(envelope), command, &found);
  Answer(envelope, status, found);
}

void DdsFrontend::OnMembership(Envelope envelope) {
  proto::Membership membership;
  if (!Parse(envelope, &membership)) return;
  const Status status = server_->ApplyMembership(KeyOf(envelope), membership, SenderOf(envelope));
  if (!MapServer::IsImpersonation(status)) Answer(envelope, status);
}

void DdsFrontend::OnMemberGone(Envelope ids) { server_->MemberGone(KeyOf(ids)); }

void DdsFrontend::OnDetections(Envelope envelope) {
  proto::Detections detections;
  if (!Parse(envelope, &detections)) return;
  Answer(envelope, server_->ApplyDetections(KeyOf(envelope), detections));
  PublishObjectLayer();
}

void DdsFrontend::PublishObjectLayer() {
  std::optional<proto::ObjectLayer> layer = server_->TakeObjectLayerUpdate();
  if (!layer) return;
  layer->set_map_epoch(map_epoch_);
  const Envelope key{"map", "objects", 0, 0, 0, {}};
  if (Status s = WriterOf(MessageKind::kObjects)
                     .Write(ReplyTo(key, MessageKind::kObjects, layer->SerializeAsString()));
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot send the object layer: %s\n",
                 s.ToString().c_str());
  }
}

void DdsFrontend::PublishBlock(const mesh::EncodedBlock& block) {
  Envelope key;
  key.session_id = "map";
  key.client_id = mesh::BlockInstanceId(block.block);
  if (Status s = WriterOf(MessageKind::kMapBlock)
                     .Write(ReplyTo(key, MessageKind::kMapBlock,
                                    mesh::BlockToProto(block).SerializeAsString()));
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot send map block %s: %s\n", key.client_id.c_str(),
                 s.ToString().c_str());
  }
}

void DdsFrontend::StatsLoop() {
  Envelope server_key;
  server_key.session_id = server_key.client_id = "server";
  auto next = std::chrono::steady_clock::now();
  while (!stop_) {
    next += std::chrono::milliseconds(stats_period_ms_);
    proto::ServerStats stats = server_->Stats();
    stats.set_map_epoch(map_epoch_);
    for (const StreamSpec& stream : transport::kStreams) {
      const size_t i = StreamIndex(stream.kind);
      if (!readers_[i]) continue;
      stats.set_transport_samples_lost(stats.transport_samples_lost() + readers_[i]->SamplesLost());
      stats.set_transport_samples_rejected(stats.transport_samples_rejected() +
                                           readers_[i]->SamplesRejected());
      (*stats.mutable_transport_dropped())[stream.kind_name] =
          dropped_[i].load(std::memory_order_relaxed);
    }
    stats.set_frames_waiting(frames_.Waiting());
    if (const uint64_t refused = gate_->refused(); refused > 0) {
      (*stats.mutable_refusals())["admission.new_keys_per_writer"] = refused;
    }
    WriterOf(MessageKind::kServerStats)
        .Write(ReplyTo(server_key, MessageKind::kServerStats, stats.SerializeAsString()));
    PublishObjectLayer();  // what changed since the last detections (frames' detections too)
    ForgetIdleChannels();
    while (!stop_ && std::chrono::steady_clock::now() < next) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::min(50, stats_period_ms_)));
    }
  }
}

}  // namespace paintbrush::server
