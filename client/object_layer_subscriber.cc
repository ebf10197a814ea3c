#include "client/object_layer_subscriber.h"

#include <chrono>

namespace paintbrush::client {

Result<std::unique_ptr<ObjectLayerSubscriber>> ObjectLayerSubscriber::Create(
    const proto::TransportOptions& transport, const std::string& server_writer) {
  std::unique_ptr<ObjectLayerSubscriber> subscriber(new ObjectLayerSubscriber());
  subscriber->server_writer_ = server_writer;
  auto participant =
      transport::Participant::Create(transport.domain_id(), transport.cyclonedds_config());
  if (!participant.ok()) return participant.status();
  subscriber->participant_ = std::move(participant).value();
  const std::string partition =
      transport.partition().empty() ? transport::kDefaultPartition : transport.partition();
  auto reader = transport::EnvelopeReader::Create(*subscriber->participant_,
                                                  transport::MessageKind::kObjects, partition);
  if (!reader.ok()) return reader.status();
  subscriber->reader_ = std::move(reader).value();
  return subscriber;
}

bool ObjectLayerSubscriber::Poll() {
  bool changed = false;
  for (const transport::Envelope& e : reader_->Take(16)) {
    if (!server_writer_.empty() && e.writer != server_writer_) {
      ++forged_ignored_;  // not the server this client joined
      continue;
    }
    proto::ObjectLayer layer;
    if (e.kind != static_cast<int32_t>(transport::MessageKind::kObjects) ||
        !layer.ParseFromString(e.payload)) {
      continue;  // not a layer: nothing a client can act on
    }
    const bool newer = !latest_ || layer.map_epoch() != latest_->map_epoch() ||
                       layer.version() > latest_->version();
    if (newer) {
      latest_ = std::move(layer);
      changed = true;
    }
  }
  return changed;
}

bool ObjectLayerSubscriber::WaitForLayer(size_t min_objects, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (true) {
    Poll();
    if (latest_ && static_cast<size_t>(latest_->objects_size()) >= min_objects) return true;
    const double left =
        std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) return false;
    reader_->WaitForData(std::min(left, 0.1));
  }
}

}  // namespace paintbrush::client
