#include "client/viewer/map_subscriber.h"

#include <algorithm>
#include <chrono>
#include <cstdio>

#include "common/stage_timer.h"
#include "proto/map_block.pb.h"
#include "server/mesh/map_block_proto.h"

namespace paintbrush::viewer {

Result<std::unique_ptr<MapSubscriber>> MapSubscriber::Create(
    const transport::Participant& participant, const std::string& partition,
    const std::string& server_writer) {
  auto reader =
      transport::EnvelopeReader::Create(participant, transport::MessageKind::kMapBlock, partition);
  if (!reader.ok()) return reader.status();
  std::unique_ptr<MapSubscriber> subscriber(
      new MapSubscriber(std::move(reader).value(), server_writer));
  MapSubscriber* s = subscriber.get();
  s->thread_ = std::thread([s] { s->Loop(); });
  return subscriber;
}

MapSubscriber::~MapSubscriber() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

void MapSubscriber::Loop() {
  while (!stop_) {
    if (!reader_->WaitForData(0.1)) continue;
    for (const transport::Envelope& envelope : reader_->Take(64)) Take(envelope);
  }
}

void MapSubscriber::Take(const transport::Envelope& envelope) {
  if (!server_writer_.empty() && envelope.writer != server_writer_) {
    std::lock_guard lock(mutex_);
    ++stats_.forged_ignored;
    return;
  }
  const int64_t now = WallClockNs();
  proto::MapBlock message;
  const bool parsed = envelope.kind == static_cast<int32_t>(transport::MessageKind::kMapBlock) &&
                      message.ParseFromString(envelope.payload);
  std::lock_guard lock(mutex_);
  ++stats_.envelopes;
  stats_.bytes += envelope.payload.size();
  stats_.last_arrival_ns = now;
  if (!parsed) {
    ++stats_.refused;
    return;
  }
  const Status s = merged_.Apply(mesh::BlockFromProto(message));
  if (!s.ok()) {
    ++stats_.refused;
    std::fprintf(stderr, "paintbrush-viewer: %s\n", s.message().c_str());
    return;
  }
  ++stats_.applied;
  stats_.arrivals.push_back(
      {{message.bx(), message.by(), message.bz()}, message.lod(), now, envelope.payload.size()});
  if (message.changed_ns() > 0) stats_.latencies_ms.push_back((now - message.changed_ns()) / 1e6);
}

SubscriberStats MapSubscriber::Stats() const {
  std::lock_guard lock(mutex_);
  SubscriberStats stats = stats_;
  stats.blocks = merged_.blocks().size();
  return stats;
}

mesh::BlockMesh MapSubscriber::Combined() const {
  std::lock_guard lock(mutex_);
  return merged_.Combined();
}

std::vector<BlockSummary> MapSubscriber::Blocks() const {
  std::lock_guard lock(mutex_);
  std::vector<BlockSummary> blocks;
  for (const auto& [key, block] : merged_.blocks()) {
    blocks.push_back({key, block.map_version, block.lod, block.mesh.face_count()});
  }
  return blocks;
}

std::vector<WireBlock> MapSubscriber::ChangedSince(const SentVersions& sent, size_t max,
                                                   const Eigen::Vector3f& near_W) const {
  std::vector<std::pair<float, WireBlock>> changed;
  std::lock_guard lock(mutex_);
  const auto& blocks = merged_.blocks();
  for (const auto& [key, block] : blocks) {
    auto it = sent.find(key);
    if (it != sent.end() && it->second == block.map_version) continue;
    // A vertex of the block stands for its place.
    const Eigen::Vector3f at_W = block.mesh.empty() ? near_W : block.mesh.positions_W.front();
    changed.push_back(
        {(at_W - near_W).squaredNorm(), WireBlock{key, block.map_version, block.lod, block.draco}});
  }
  for (const auto& [key, version] : sent) {
    if (blocks.count(key) == 0) changed.push_back({0.0f, WireBlock{key, version + 1, 0, {}}});
  }
  std::sort(changed.begin(), changed.end(),
            [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<WireBlock> out;
  for (size_t i = 0; i < changed.size() && i < max; ++i)
    out.push_back(std::move(changed[i].second));
  return out;
}

bool MapSubscriber::WaitForBlocks(size_t count, double settle_s, double timeout_s) const {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000));
  while (true) {  // looks at least once, also for a timeout of 0
    const SubscriberStats s = Stats();
    if (s.blocks >= count && s.last_arrival_ns > 0 &&
        (WallClockNs() - s.last_arrival_ns) / 1e9 >= settle_s) {
      return true;
    }
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

}  // namespace paintbrush::viewer
