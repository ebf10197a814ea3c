// Map blocks for viewers that asked for a bandwidth limit (paintbrush-viewer --max-kbps). Such a
// viewer reads its own partition of the map-blocks topic (PartitionOf) instead of the shared one,
// and the server writes there only what the viewer's budget allows, so bytes over the budget are
// never sent on its link: first the blocks nearest to the member it follows, far blocks at a
// coarse level of detail, then changed blocks, then the coarse ones refined, each nearest first.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Core>

#include "common/transport/dds_transport.h"
#include "server/mesh/mesh_streamer.h"

namespace paintbrush::mesh {

// A viewer member that asked for a limit, and where it looks (the followed member's newest
// position; unset: no order by distance).
struct LimitedViewer {
  std::string client_id;
  double max_kbps = 0;
  std::optional<Eigen::Vector3d> focus_W;
};

struct ViewerStreamsOptions {
  int period_ms = 50;     // how often each viewer's budget is spent
  double near_m = 6;      // blocks this close to the focus go at full detail from the start
  int far_lod = 2;        // level of detail of the far blocks until they are refined
  double burst_s = 0.25;  // the byte bucket holds this many seconds of a viewer's budget
};

struct ViewerStreamStats {
  uint64_t bytes = 0;    // payload bytes written for the viewer
  uint64_t blocks = 0;   // blocks written (all levels)
  uint64_t coarse = 0;   // of them at a coarse level
  uint64_t refined = 0;  // coarse blocks later sent at full detail
};

// Thread safe. Owns the sending thread, joined by the destructor (before the writers go).
class ViewerStreams {
 public:
  struct Hooks {
    std::function<std::vector<LimitedViewer>()> viewers;  // the limited viewers now
    // Blocks' samples (to mesh far blocks coarsely), copied under the map's shared lock.
    std::function<std::vector<map::BlockSamples>(const std::vector<Eigen::Vector3i>&)> sample;
  };
  // `participant` must outlive this; `partition` is the shared stream's.
  ViewerStreams(const ViewerStreamsOptions& options, const MeshStreamerOptions& meshing,
                Hooks hooks, const transport::Participant& participant, std::string partition);
  ~ViewerStreams();
  ViewerStreams(const ViewerStreams&) = delete;
  ViewerStreams& operator=(const ViewerStreams&) = delete;

  // The limited stream's partition of a viewer.
  static std::string PartitionOf(const std::string& partition, const std::string& client_id);
  // A block the mesher just published (empty: removed): kept as the newest.
  void Offer(const EncodedBlock& block);
  std::map<std::string, ViewerStreamStats> Stats() const;

 private:
  struct Sent {
    uint64_t version = 0;
    int lod = 0;
  };
  struct Viewer {
    std::unique_ptr<transport::EnvelopeWriter> writer;
    double tokens_bytes = 0;
    std::map<Eigen::Vector3i, Sent, BlockLess> sent;
    ViewerStreamStats stats;
  };
  // A block due for a viewer: what it lacks, in order of `rank`.
  struct Due {
    int rank = 0;  // 0 missing, 1 changed, 2 coarse to refine
    double distance_m = 0;
    Eigen::Vector3i block;
    int lod = 0;
  };

  void Loop();
  // Opens or forgets viewers' streams to match `viewers`.
  void MatchViewers(const std::vector<LimitedViewer>& viewers);
  std::vector<Due> DueBlocks(const Viewer& viewer, const LimitedViewer& request) const;
  // Spends the viewer's budget on its due blocks.
  void Serve(Viewer* viewer, const LimitedViewer& request, double elapsed_s);
  // The block at `lod` (the cached newest one when at that level, or meshed at it now).
  std::optional<EncodedBlock> Encode(const Eigen::Vector3i& block, int lod);

  const ViewerStreamsOptions options_;
  const MeshStreamerOptions meshing_;
  const Hooks hooks_;
  const transport::Participant& participant_;
  const std::string partition_;

  mutable std::mutex cache_mutex_;  // guards newest_
  std::map<Eigen::Vector3i, EncodedBlock, BlockLess> newest_;
  mutable std::mutex viewers_mutex_;  // guards viewers_ (written by the thread only) and stop_
  std::condition_variable cv_;
  std::map<std::string, Viewer> viewers_;
  bool stop_ = false;
  uint64_t seq_ = 0;    // the thread's own
  std::thread thread_;  // last member
};

}  // namespace paintbrush::mesh
