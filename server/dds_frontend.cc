#include "server/dds_frontend.h"

#include <chrono>
#include <cstdio>

#include "common/stage_timer.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"

namespace paintbrush::server {

using transport::Envelope;
using transport::EnvelopeReader;
using transport::EnvelopeWriter;
using transport::MessageKind;
using transport::Stream;

namespace {
constexpr double kPollS = 0.1;  // how often loops look at stop_

}  // namespace

Result<std::unique_ptr<DdsFrontend>> DdsFrontend::Create(MapServer* server,
                                                         const proto::TransportOptions& transport,
                                                         int stats_period_ms) {
  std::unique_ptr<DdsFrontend> frontend(
      new DdsFrontend(server, transport.max_payload_bytes(), stats_period_ms));
  auto participant =
      transport::Participant::Create(transport.domain_id(), transport.cyclonedds_config());
  if (!participant.ok()) return participant.status();
  frontend->participant_ = std::move(participant).value();
  const std::string& partition = transport.partition();
  const auto reader = [&](Stream s, std::unique_ptr<EnvelopeReader>* out) {
    auto r = EnvelopeReader::Create(*frontend->participant_, s, partition);
    if (r.ok()) *out = std::move(r).value();
    return r.status();
  };
  const auto writer = [&](Stream s, std::unique_ptr<EnvelopeWriter>* out) {
    auto w = EnvelopeWriter::Create(*frontend->participant_, s, partition);
    if (w.ok()) *out = std::move(w).value();
    return w.status();
  };
  for (const Status& s :
       {reader(Stream::kFrames, &frontend->frames_),
        reader(Stream::kCommands, &frontend->commands_),
        reader(Stream::kViewRequests, &frontend->view_requests_),
        writer(Stream::kViews, &frontend->views_), writer(Stream::kStatus, &frontend->status_),
        writer(Stream::kServerStats, &frontend->stats_)}) {
    if (!s.ok()) return s;
  }
  DdsFrontend* f = frontend.get();
  f->frame_thread_ = std::thread([f] { f->FrameLoop(); });
  f->view_thread_ = std::thread([f] { f->ViewRequestLoop(); });
  f->command_thread_ = std::thread([f] { f->CommandLoop(); });
  f->stats_thread_ = std::thread([f] { f->StatsLoop(); });
  return frontend;
}

DdsFrontend::~DdsFrontend() {
  stop_ = true;
  for (std::thread* t : {&frame_thread_, &view_thread_, &command_thread_, &stats_thread_}) {
    if (t->joinable()) t->join();
  }
}

Status DdsFrontend::CheckEnvelope(const Envelope& envelope, MessageKind expected) {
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
  return server_->CheckClient({envelope.session_id, envelope.client_id});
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

void DdsFrontend::Answer(const Envelope& about, const Status& status) {
  proto::Status message;
  message.set_code(static_cast<proto::StatusCode>(status.code()));
  message.set_message(status.message());
  message.set_seq(about.seq);
  message.set_kind(about.kind);
  if (Status s = status_->Write(ReplyTo(about, MessageKind::kStatus, message.SerializeAsString()));
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot answer %s/%s: %s\n", about.session_id.c_str(),
                 about.client_id.c_str(), s.ToString().c_str());
  }
}

void DdsFrontend::SendView(const Envelope& about, const proto::RaycastView& view) {
  if (Status s = views_->Write(ReplyTo(about, MessageKind::kRaycastView, view.SerializeAsString()));
      !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot send view to %s: %s\n", about.client_id.c_str(),
                 s.ToString().c_str());
  }
}

template <typename Message, typename Handler>
void DdsFrontend::Serve(EnvelopeReader& reader, MessageKind kind, Handler handle) {
  while (!stop_) {
    if (!reader.WaitForData(kPollS)) continue;
    for (const Envelope& envelope : reader.Take(16)) {
      if (Status s = CheckEnvelope(envelope, kind); !s.ok()) {
        Answer(envelope, s);
        continue;
      }
      Message message;
      if (!message.ParseFromString(envelope.payload)) {
        Answer(envelope,
               server_->Refuse({StatusCode::kUnparsablePayload,
                                "payload is not a " + message.GetTypeName() + " (" +
                                    std::to_string(envelope.payload.size()) + " bytes)"}));
        continue;
      }
      handle(envelope, ClientKey{envelope.session_id, envelope.client_id}, message);
    }
  }
}

void DdsFrontend::FrameLoop() {
  Serve<proto::DepthFrame>(
      *frames_, MessageKind::kDepthFrame,
      [this](const Envelope& envelope, const ClientKey& who, const proto::DepthFrame& frame) {
        FrameReply reply = server_->SubmitFrame(who, frame);
        if (reply.view) SendView(envelope, *reply.view);
        Answer(envelope, reply.status);  // OK acknowledges the frame as fused
      });
}

void DdsFrontend::ViewRequestLoop() {
  Serve<proto::ViewRequest>(
      *view_requests_, MessageKind::kViewRequest,
      [this](const Envelope& envelope, const ClientKey& who, const proto::ViewRequest& request) {
        Result<proto::RaycastView> view = server_->RenderView(who, request);
        if (view.ok()) {
          SendView(envelope, *view);
        } else {
          Answer(envelope, view.status());
        }
      });
}

void DdsFrontend::CommandLoop() {
  Serve<proto::Command>(
      *commands_, MessageKind::kCommand,
      [this](const Envelope& envelope, const ClientKey& who, const proto::Command& command) {
        Answer(envelope, server_->ApplyCommand(who, command));
      });
}

void DdsFrontend::StatsLoop() {
  const Envelope server_key{"server", "server", 0, 0, 0, {}};
  auto next = std::chrono::steady_clock::now();
  while (!stop_) {
    next += std::chrono::milliseconds(stats_period_ms_);
    stats_->Write(
        ReplyTo(server_key, MessageKind::kServerStats, server_->Stats().SerializeAsString()));
    while (!stop_ && std::chrono::steady_clock::now() < next) {
      std::this_thread::sleep_for(std::chrono::milliseconds(std::min(50, stats_period_ms_)));
    }
  }
}

}  // namespace paintbrush::server
