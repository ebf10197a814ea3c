#include "server/mesh/viewer_streams.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <set>
#include <utility>

#include "common/stage_timer.h"
#include "server/mesh/map_block_proto.h"

namespace paintbrush::mesh {

ViewerStreams::ViewerStreams(const ViewerStreamsOptions& options,
                             const MeshStreamerOptions& meshing, Hooks hooks,
                             const transport::Participant& participant, std::string partition)
    : options_(options),
      meshing_(meshing),
      hooks_(std::move(hooks)),
      participant_(participant),
      partition_(std::move(partition)) {
  thread_ = std::thread([this] { Loop(); });
}

ViewerStreams::~ViewerStreams() {
  {
    std::lock_guard lock(viewers_mutex_);
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::string ViewerStreams::PartitionOf(const std::string& partition, const std::string& client_id) {
  return partition + ".blocks." + client_id;
}

void ViewerStreams::Offer(const EncodedBlock& block) {
  std::lock_guard lock(cache_mutex_);
  newest_[block.block] = block;
}

std::map<std::string, ViewerStreamStats> ViewerStreams::Stats() const {
  std::lock_guard lock(viewers_mutex_);
  std::map<std::string, ViewerStreamStats> out;
  for (const auto& [id, viewer] : viewers_) out[id] = viewer.stats;
  return out;
}

void ViewerStreams::MatchViewers(const std::vector<LimitedViewer>& viewers) {
  std::set<std::string> wanted;
  for (const LimitedViewer& v : viewers) wanted.insert(v.client_id);
  std::lock_guard lock(viewers_mutex_);
  for (auto it = viewers_.begin(); it != viewers_.end();) {
    it = wanted.count(it->first) == 0 ? viewers_.erase(it) : std::next(it);
  }
  for (const std::string& id : wanted) {
    if (viewers_.count(id) != 0) continue;
    auto writer = transport::EnvelopeWriter::Create(participant_, transport::MessageKind::kMapBlock,
                                                    PartitionOf(partition_, id));
    if (!writer.ok()) {
      std::fprintf(stderr, "paintbrush-server: no limited map stream for %s: %s\n", id.c_str(),
                   writer.status().ToString().c_str());
      continue;
    }
    viewers_[id].writer = std::move(writer).value();
  }
}

std::vector<ViewerStreams::Due> ViewerStreams::DueBlocks(const Viewer& viewer,
                                                         const LimitedViewer& request) const {
  const double block_m = meshing_.block_voxels * meshing_.voxel_size_m;
  std::vector<Due> due;
  std::lock_guard lock(cache_mutex_);
  for (const auto& [key, block] : newest_) {
    const Eigen::Vector3d centre_W = (key.cast<double>().array() + 0.5) * block_m;
    const double d = request.focus_W ? (centre_W - *request.focus_W).norm() : 0.0;
    const int lod = d <= options_.near_m ? 0 : options_.far_lod;
    auto sent = viewer.sent.find(key);
    if (sent == viewer.sent.end()) {
      if (!block.draco.empty()) due.push_back({0, d, key, lod});
    } else if (sent->second.version < block.map_version) {
      due.push_back({1, d, key, block.draco.empty() ? 0 : lod});
    } else if (sent->second.lod > 0) {
      due.push_back({2, d, key, 0});
    }
  }
  std::sort(due.begin(), due.end(), [](const Due& a, const Due& b) {
    return a.rank != b.rank ? a.rank < b.rank : a.distance_m < b.distance_m;
  });
  return due;
}

std::optional<EncodedBlock> ViewerStreams::Encode(const Eigen::Vector3i& block, int lod) {
  EncodedBlock full;
  {
    std::lock_guard lock(cache_mutex_);
    auto it = newest_.find(block);
    if (it == newest_.end()) return std::nullopt;
    full = it->second;
  }
  // The newest block may itself be coarse (the shared stream's far blocks while they change).
  if (lod == full.lod || full.draco.empty()) return full;
  const std::vector<map::BlockSamples> samples = hooks_.sample({block});
  if (samples.empty()) return std::nullopt;
  Result<EncodedBlock> coarse = EncodeBlock(samples[0], lod, meshing_.meshing, meshing_.draco);
  if (!coarse.ok() || coarse->draco.empty()) return full;  // no coarse surface: the newest
  coarse->block = block;
  coarse->block_voxels = meshing_.block_voxels;
  coarse->map_version = full.map_version;  // what the viewer holds is judged by the full one's
  coarse->changed_ns = full.changed_ns;
  return std::move(coarse).value();
}

void ViewerStreams::Serve(Viewer* viewer, const LimitedViewer& request, double elapsed_s) {
  const double bytes_per_s = request.max_kbps * 1000 / 8;
  // A bucket of burst_s of budget; a block larger than what is left is sent when the bucket is
  // positive and paid back from the next periods (so a block is never too large to send).
  viewer->tokens_bytes =
      std::min(bytes_per_s * options_.burst_s, viewer->tokens_bytes + bytes_per_s * elapsed_s);
  if (viewer->tokens_bytes <= 0) return;
  for (const Due& due : DueBlocks(*viewer, request)) {
    if (viewer->tokens_bytes <= 0) break;
    std::optional<EncodedBlock> block = Encode(due.block, due.lod);
    if (!block) continue;
    transport::Envelope envelope;
    envelope.session_id = "map";
    envelope.client_id = BlockInstanceId(due.block);
    envelope.seq = ++seq_;
    envelope.stamp_ns = WallClockNs();
    envelope.kind = static_cast<int32_t>(transport::MessageKind::kMapBlock);
    envelope.payload = BlockToProto(*block).SerializeAsString();
    if (Status s = viewer->writer->Write(envelope); !s.ok()) {
      std::fprintf(stderr, "paintbrush-server: limited map stream: %s\n", s.ToString().c_str());
      return;
    }
    viewer->tokens_bytes -= static_cast<double>(envelope.payload.size());
    std::lock_guard lock(viewers_mutex_);
    viewer->stats.bytes += envelope.payload.size();
    ++viewer->stats.blocks;
    viewer->stats.coarse += block->lod > 0;
    viewer->stats.refined += due.rank == 2;
    viewer->sent[due.block] = {block->map_version, block->lod};
  }
}

void ViewerStreams::Loop() {
  auto last = std::chrono::steady_clock::now();
  std::unique_lock lock(viewers_mutex_);
  while (!stop_) {
    cv_.wait_for(lock, std::chrono::milliseconds(options_.period_ms), [this] { return stop_; });
    if (stop_) break;
    lock.unlock();
    const std::vector<LimitedViewer> requests = hooks_.viewers();
    MatchViewers(requests);
    const auto now = std::chrono::steady_clock::now();
    const double elapsed_s = std::chrono::duration<double>(now - last).count();
    last = now;
    for (const LimitedViewer& request : requests) {
      Viewer* viewer = nullptr;
      {
        std::lock_guard viewers_lock(viewers_mutex_);
        auto it = viewers_.find(request.client_id);
        if (it != viewers_.end()) viewer = &it->second;
      }
      // Only this thread adds or erases viewers, so the pointer stays valid here.
      if (viewer != nullptr) Serve(viewer, request, elapsed_s);
    }
    lock.lock();
  }
}

}  // namespace paintbrush::mesh
