// MapServiceInterface over DDS: what paintbrush-client and integration tests use to talk to a
// paintbrush-server in another process.
#pragma once

#include <array>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "common/transport/dds_transport.h"
#include "common/transport/map_service.h"
#include "proto/session.pb.h"
#include "proto/transport_options.pb.h"

namespace paintbrush {

// NOT thread safe: one caller at a time (one client's request/answer sequence).
class RemoteMapService : public MapServiceInterface {
 public:
  // Joins the domain and waits up to connect_timeout_s for the server's readers and writers.
  // UNAVAILABLE when no server shows up in time.
  static Result<std::unique_ptr<RemoteMapService>> Connect(const proto::TransportOptions& transport,
                                                           const std::string& session_id,
                                                           const std::string& client_id,
                                                           double connect_timeout_s);

  FrameReply SubmitFrame(const proto::DepthFrame& frame) override;
  Result<proto::RaycastView> RequestView(const proto::ViewRequest& request) override;
  // ServerStats published after this call (waits up to 3 s; then the newest one seen).
  Result<proto::ServerStats> GetStats() override;
  // On the commands stream (reliable, keep-all); waits for the answer.
  Status SendCommand(const proto::Command& command) override;
  // Joins the session with `role` (a shared session has several members) and waits for the
  // answer. While this object lives, the membership stream's liveliness tells the server that the
  // client is there; a rejoin under the same ids gets the member's state back.
  Status Join(proto::MemberRole role);
  // Leaves the session: the server drops the member and its state.
  Status Leave();
  // Waits until the server has acknowledged every command written (before exiting).
  Status FlushCommands(double timeout_s) {
    return WriterOf(transport::MessageKind::kCommand).Flush(timeout_s);
  }

  // How long to wait for an answer to one message.
  void set_reply_timeout_s(double seconds) { reply_timeout_s_ = seconds; }
  // Sends an envelope as given (ids, kind and payload unchecked) on the stream of `stream_kind`
  // (one the server reads, else INVALID_ARGUMENT) and waits for the server's Status about it.
  // For tests and tools that probe the server's edge.
  Result<proto::Status> SendRawAndWait(transport::MessageKind stream_kind,
                                       const transport::Envelope& envelope);

 private:
  RemoteMapService(std::string session_id, std::string client_id)
      : session_id_(std::move(session_id)), client_id_(std::move(client_id)) {}
  // A writer for every stream the server reads, a reader for every other one.
  Status OpenStreams(const std::string& partition);
  // Waits until the server's side of every volatile stream has matched.
  bool WaitForServer(double timeout_s);
  transport::Envelope MakeEnvelope(transport::MessageKind kind, std::string payload);
  transport::EnvelopeWriter& WriterOf(transport::MessageKind kind) {
    return *writers_[transport::StreamIndex(kind)];
  }
  transport::EnvelopeReader& ReaderOf(transport::MessageKind kind) {
    return *readers_[transport::StreamIndex(kind)];
  }
  // Drains the readers into the pending maps.
  void Drain();
  // Waits for the Status about `seq` (and, if want_view, the view with `view_id`).
  Result<proto::Status> WaitStatus(uint64_t seq);
  Result<proto::RaycastView> WaitView(uint64_t view_id, bool after_frame, uint64_t error_seq);

  const std::string session_id_, client_id_;
  double reply_timeout_s_ = 10.0;
  uint64_t next_seq_ = 1;
  std::unique_ptr<transport::Participant> participant_;
  // By stream index: writers of the Audience::kServer streams, readers of the others (those of
  // Audience::kOneClient keep only this client's envelopes).
  std::array<std::unique_ptr<transport::EnvelopeWriter>, transport::kStreamCount> writers_;
  std::array<std::unique_ptr<transport::EnvelopeReader>, transport::kStreamCount> readers_;
  std::map<uint64_t, proto::Status> statuses_;                             // by the seq they answer
  std::map<std::pair<bool, uint64_t>, proto::RaycastView> views_pending_;  // (after_frame, id)
  std::optional<proto::ServerStats> latest_stats_;
  int64_t latest_stats_stamp_ns_ = 0;  // when the server published latest_stats_
};

}  // namespace paintbrush
