// The server's DDS side: takes client envelopes from the frames and view-request streams,
// validates them at the edge, hands them to the MapServer, and answers each client on its own
// key (views, statuses). Publishes ServerStats periodically.
#pragma once

#include <atomic>
#include <memory>
#include <thread>

#include "common/transport/dds_transport.h"
#include "proto/transport_options.pb.h"
#include "server/map_server.h"

namespace paintbrush::server {

// Owns four threads (frames, view requests, commands, stats); the destructor stops and joins them.
// Thread safe: nothing is called on it after construction but the destructor.
class DdsFrontend {
 public:
  static Result<std::unique_ptr<DdsFrontend>> Create(MapServer* server,
                                                     const proto::TransportOptions& transport,
                                                     int stats_period_ms);
  ~DdsFrontend();
  DdsFrontend(const DdsFrontend&) = delete;
  DdsFrontend& operator=(const DdsFrontend&) = delete;

 private:
  DdsFrontend(MapServer* server, uint64_t max_payload_bytes, int stats_period_ms)
      : server_(server), max_payload_bytes_(max_payload_bytes), stats_period_ms_(stats_period_ms) {}

  // Takes envelopes of `kind` from `reader` until stopped; refuses bad envelopes and payloads
  // and hands each parsed message to handle(envelope, who, message).
  template <typename Message, typename Handler>
  void Serve(transport::EnvelopeReader& reader, transport::MessageKind kind, Handler handle);
  void FrameLoop();
  void ViewRequestLoop();
  void CommandLoop();
  void StatsLoop();
  // Envelope-level checks (kind for the stream, payload size, ids and session binding).
  Status CheckEnvelope(const transport::Envelope& envelope, transport::MessageKind expected);
  void Answer(const transport::Envelope& about, const Status& status);
  void SendView(const transport::Envelope& about, const proto::RaycastView& view);
  transport::Envelope ReplyTo(const transport::Envelope& about, transport::MessageKind kind,
                              std::string payload);

  MapServer* const server_;  // not owned; outlives this
  const uint64_t max_payload_bytes_;
  const int stats_period_ms_;
  std::unique_ptr<transport::Participant> participant_;
  std::unique_ptr<transport::EnvelopeReader> frames_, view_requests_, commands_;
  std::unique_ptr<transport::EnvelopeWriter> views_, status_, stats_;
  std::atomic<uint64_t> next_seq_{1};
  std::atomic<bool> stop_{false};
  std::thread frame_thread_, view_thread_, command_thread_, stats_thread_;
};

}  // namespace paintbrush::server
