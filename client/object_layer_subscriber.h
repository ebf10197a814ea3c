// The server's object layer as a client reads it: the newest snapshot of the objects stream
// (pb_objects, transient-local, so a client that starts late gets the current layer at once).
// Glasses fill their ObjectBoard from it (spoken cues); tools and tests read it whole.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include "common/status.h"
#include "common/transport/dds_transport.h"
#include "proto/objects.pb.h"
#include "proto/transport_options.pb.h"

namespace paintbrush::client {

// NOT thread safe: one caller polls it.
class ObjectLayerSubscriber {
 public:
  // Its own participant on the transport's domain (sharing the process's DDS domain with a
  // RemoteMapService there) and a reader of the objects stream in the transport's partition.
  // `server_writer`: the participant GUID of the server (RemoteMapService::server_writer()); a
  // layer any other participant writes is ignored and counted. Empty: every writer's is taken
  // (tools and tests without a session).
  static Result<std::unique_ptr<ObjectLayerSubscriber>> Create(
      const proto::TransportOptions& transport, const std::string& server_writer = "");

  // Takes what arrived; a newer layer (by version, or a new map epoch) replaces the one held.
  // True when it did.
  bool Poll();
  // Polls until a layer with at least `min_objects` objects is held or `timeout_s` passes
  // (false then).
  bool WaitForLayer(size_t min_objects, double timeout_s);
  // The newest layer, if any arrived.
  const std::optional<proto::ObjectLayer>& latest() const { return latest_; }
  // Layers ignored because another participant than the server wrote them.
  uint64_t forged_ignored() const { return forged_ignored_; }

 private:
  ObjectLayerSubscriber() = default;

  std::unique_ptr<transport::Participant> participant_;
  std::unique_ptr<transport::EnvelopeReader> reader_;  // destroyed before participant_
  std::optional<proto::ObjectLayer> latest_;
  std::string server_writer_;
  uint64_t forged_ignored_ = 0;
};

}  // namespace paintbrush::client
