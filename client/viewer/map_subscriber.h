// A viewer's side of the map-blocks stream: reads every block the server publishes (a late
// reader gets the whole map, transient-local), checks and merges it into a MergedMesh, and keeps
// the figures a viewer reports (blocks, bytes, refusals, change-to-merge latency). Blocks written
// by any DDS participant but the server the viewer joined are ignored and counted.
#pragma once

#include <atomic>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "common/status.h"
#include "common/transport/dds_transport.h"
#include "proto/transport_options.pb.h"
#include "server/mesh/merged_mesh.h"

namespace paintbrush::viewer {

// One block as it arrived: when (wall clock, ns), its level of detail and payload bytes.
struct Arrival {
  Eigen::Vector3i block;
  int lod = 0;
  int64_t at_ns = 0;
  size_t bytes = 0;
};

struct SubscriberStats {
  uint64_t envelopes = 0;       // map-block envelopes taken
  uint64_t applied = 0;         // blocks merged (removals included)
  uint64_t refused = 0;         // unparsable envelopes and blocks the merged mesh refused
  uint64_t forged_ignored = 0;  // envelopes of another participant than the server, dropped
  uint64_t bytes = 0;           // payload bytes received
  size_t blocks = 0;            // blocks held now
  int64_t last_arrival_ns = 0;  // wall clock of the newest envelope (0: none yet)
  // Per merged block: the server's change (fusion) to this merge, milliseconds.
  std::vector<double> latencies_ms;
  std::vector<Arrival> arrivals;  // every merged block in arrival order
};

// One merged block, as listed in a viewer's blocks.txt.
struct BlockSummary {
  Eigen::Vector3i block;
  uint64_t map_version = 0;
  int lod = 0;
  size_t faces = 0;
};

// A block as forwarded to a web page: its key, version and Draco bytes (empty: removed).
struct WireBlock {
  Eigen::Vector3i block;
  uint64_t map_version = 0;
  int lod = 0;
  std::string draco;
};
// What one page holds: block → map version sent.
using SentVersions = std::map<Eigen::Vector3i, uint64_t, mesh::BlockLess>;

// Thread safe. Owns the reading thread, stopped and joined by the destructor.
class MapSubscriber {
 public:
  // `participant` must outlive the subscriber. `server_writer`: the server's participant
  // (Envelope::writer, as RemoteMapService::server_writer() pinned it at the join); the blocks of
  // every other participant are dropped (forged_ignored). Empty: no check, for benchmarks and
  // tests that read an in-process server without joining; paintbrush-viewer always pins.
  static Result<std::unique_ptr<MapSubscriber>> Create(const transport::Participant& participant,
                                                       const std::string& partition,
                                                       const std::string& server_writer = "");
  ~MapSubscriber();
  MapSubscriber(const MapSubscriber&) = delete;
  MapSubscriber& operator=(const MapSubscriber&) = delete;

  SubscriberStats Stats() const;
  // The merged mesh now (a copy), and its blocks in block order.
  mesh::BlockMesh Combined() const;
  std::vector<BlockSummary> Blocks() const;
  // Up to `max` blocks whose version differs from what `sent` holds (removed blocks with empty
  // Draco bytes), nearest to `near_W` first.
  std::vector<WireBlock> ChangedSince(const SentVersions& sent, size_t max,
                                      const Eigen::Vector3f& near_W) const;
  // Waits until `count` blocks are held and none arrived for settle_s; false after timeout_s.
  bool WaitForBlocks(size_t count, double settle_s, double timeout_s) const;

 private:
  MapSubscriber(std::unique_ptr<transport::EnvelopeReader> reader, std::string server_writer)
      : reader_(std::move(reader)), server_writer_(std::move(server_writer)) {}
  void Loop();
  void Take(const transport::Envelope& envelope);

  std::unique_ptr<transport::EnvelopeReader> reader_;
  const std::string server_writer_;
  mutable std::mutex mutex_;  // guards merged_ and stats_
  mesh::MergedMesh merged_;
  SubscriberStats stats_;
  std::atomic<bool> stop_{false};
  std::thread thread_;  // last member
};

}  // namespace paintbrush::viewer
