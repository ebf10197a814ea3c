// The server's mesh blocks: a background thread takes the blocks fusion changed, copies their
// values in batches (through a callback that holds the map's shared lock only for the copy),
// meshes and Draco-encodes them outside any lock, and hands each encoded block to a sink (the DDS
// side writes it on the map-blocks stream). The policy is MeshStreamer's comment.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <tuple>
#include <vector>

#include <Eigen/Core>

#include "common/stage_timer.h"
#include "common/status.h"
#include "server/map/block_extract.h"
#include "server/mesh/block_mesh.h"
#include "server/mesh/draco_block.h"

namespace paintbrush::mesh {

// Block indices ordered for sets and maps.
struct BlockLess {
  bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const {
    return std::tie(a.x(), a.y(), a.z()) < std::tie(b.x(), b.y(), b.z());
  }
};

// A block fusion changed, and when (the server's wall clock, ns) it first changed unsent; or a
// block sent coarse that is due at full detail (`refine`; changed_ns: when it went out coarse).
struct DirtyBlock {
  Eigen::Vector3i block;
  int64_t changed_ns = 0;
  bool refine = false;
  int lod = 0;  // the level it is meshed at, chosen when it is picked
};

// One block ready for the wire: its Draco mesh (empty: no surface any more) and figures.
struct EncodedBlock {
  Eigen::Vector3i block = Eigen::Vector3i::Zero();
  int block_voxels = 0;
  double voxel_size_m = 0;
  uint64_t map_version = 0;
  int lod = 0;
  std::string draco;
  uint32_t vertex_count = 0, face_count = 0;
  size_t raw_ply_bytes = 0;  // the same mesh as a binary PLY
  int64_t changed_ns = 0;    // 0: no change of the map (a coarse block refined)
  double mesh_ms = 0, encode_ms = 0;
};

// Meshes (at level of detail `lod`) and encodes one block's samples. An empty mesh gives an
// empty `draco`.
Result<EncodedBlock> EncodeBlock(const map::BlockSamples& samples, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco);
// The same for samples already at level `lod` (CoarsenSamples).
Result<EncodedBlock> EncodeLevel(const map::BlockSamples& level_samples, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco);

struct MeshStreamerOptions {
  int block_voxels = 32;           // a multiple of 8
  double max_blocks_per_s = 1000;  // blocks meshed per second at most (a hard cap)
  int period_ms = 100;             // how often the thread looks for changed blocks
  double voxel_size_m = 0.04;      // the map's, for the blocks' distances to members
  // CPU time the mesher may spend, as a fraction of one core (its own thread's CPU clock); the
  // blocks per period follow from the measured cost per block, so the rate adapts to the load.
  double max_cpu_fraction = 0.25;
  // Nice value of the meshing thread (0..19): under contention fusion's threads win the cores.
  int nice = 0;
  // A block this many metres from the nearest member waits as if it changed this many ms later
  // per metre: near blocks first, far ones never starve.
  double far_delay_ms_per_m = 10;
  // Blocks copied under one hold of the map's shared lock (one wait behind fusion per batch),
  // then meshed and sent before the next batch is picked (its last block waits for the others).
  int sample_batch = 8;
  // A block is meshed again at most this often: a block in view changes with every frame, and
  // its changes in between go out as one (less CPU and bandwidth, at most this much latency).
  int min_resend_ms = 250;
  // While a frame fuses, the mesher waits for it (hooks.wait_fusion) at most this long per batch:
  // on a machine of few cores its work falls between frames instead of slowing their fusion.
  int fusion_yield_ms = 40;
  // While a block farther than live_near_m from every member keeps changing, it is meshed at
  // level of detail live_far_lod (0: never; 1: cells of 2 voxels, a quarter of the bytes and of
  // the meshing), and at full detail once it has not changed for settle_ms: far changes reach
  // viewers sooner and cheaper, and what stays is full.
  int live_far_lod = 1;
  double live_near_m = 3;
  int settle_ms = 1000;
  MeshingOptions meshing;
  DracoOptions draco;
  // INVALID_ARGUMENT naming the field when a value is out of its range.
  Status Validate() const;
};

struct MeshStreamerStats {
  uint64_t blocks_sent = 0;      // encoded blocks handed to the sink (empty ones included)
  uint64_t blocks_pending = 0;   // changed, not yet sent
  uint64_t changes_merged = 0;   // changes of a block that was already waiting
  uint64_t encode_failures = 0;  // Draco errors (the block stays pending)
  uint64_t bytes_sent = 0;       // Draco bytes
  uint64_t blocks_taken = 0;     // changes taken from the map (before merging)
  uint64_t blocks_meshed = 0;    // blocks sampled and meshed (sent or not)
  uint64_t paged_skips = 0;      // blocks found (partly) on disk: not sent, retried later
  uint64_t blocks_paged = 0;     // of them, waiting for their retry now
  uint64_t ruled_out = 0;        // of blocks_meshed, without surface bricks: not copied
  uint64_t unchanged = 0;        // of blocks_meshed, the same bytes as last sent: not resent
  uint64_t coarse_sent = 0;      // of blocks_sent, at live_far_lod
  uint64_t refined = 0;          // of blocks_sent, coarse ones sent again at full detail
  // From a block's first unsent change to its batch being picked, and to its publication (the
  // most recent changes), milliseconds; and from a coarse block's last send to its refinement.
  DurationSummary changed_to_picked, changed_to_published, coarse_to_refined;
  // Time the thread spent per stage, milliseconds in all: the copy under the map's lock (waiting
  // for it included), the surface nets, Draco, and the sink (DDS write); and its CPU time.
  double sample_ms = 0, mesh_ms = 0, encode_ms = 0, publish_ms = 0, cpu_ms = 0;
  double fusion_wait_ms = 0;  // waiting for fusing frames to finish (fusion_yield_ms)
};

// What the streamer reads from the map and where it sends blocks. Called on the meshing thread.
struct MeshStreamerHooks {
  // Changed blocks since the last call (the caller's dirty set, emptied).
  std::function<std::vector<DirtyBlock>()> take_dirty;
  // Optional: waits up to the given milliseconds for changed blocks (the mesher wakes when
  // fusion marks them instead of at its next period).
  std::function<bool(int)> wait_dirty;
  // Optional: waits while a frame fuses, at most the given milliseconds; the milliseconds waited.
  std::function<double(int)> wait_fusion;
  // The blocks' samples, in order, copied under one hold of the map's shared lock.
  std::function<std::vector<map::BlockSamples>(const std::vector<Eigen::Vector3i>&)> sample;
  // Members' newest positions in the world (empty: none known; every block is as near).
  std::function<std::vector<Eigen::Vector3d>()> member_positions;
  // Hands an encoded block on.
  std::function<void(const EncodedBlock&)> publish;
};

// Thread safe. Owns the meshing thread, started by the constructor and joined by the destructor.
// Policy: it merges the new changes into its pending set (a block that changes again before it
// is sent is sent once, with the latency of its first change), then meshes the pending blocks in
// order of change time delayed by their distance to the nearest member (far ones coarse while
// they change, refined once settled: live_far_lod), copying them in batches
// (one wait behind fusion's exclusive lock per batch), straight on while blocks wait and its CPU
// budget (max_cpu_fraction of one core, measured on its thread) and max_blocks_per_s last. Its
// thread may run at a higher nice value. Every block with a surface is written on a
// transient-local topic, so the DDS history is the meshed cache a late viewer catches up from.
class MeshStreamer {
 public:
  // Options must be valid (Validate()); every hook set.
  MeshStreamer(const MeshStreamerOptions& options, MeshStreamerHooks hooks);
  ~MeshStreamer();
  MeshStreamer(const MeshStreamer&) = delete;
  MeshStreamer& operator=(const MeshStreamer&) = delete;

  // Blocks until nothing is pending and every block taken so far is sent, or timeout_s passed
  // (false then). For tests and benchmarks.
  bool WaitIdle(double timeout_s);
  MeshStreamerStats Stats() const;

 private:
  void Loop();
  // Merges the newly changed blocks into pending_. Caller holds mutex_.
  void TakeChangesLocked();
  // The up to `budget` pending blocks due first, removed from pending_.
  std::vector<DirtyBlock> NextBatchLocked(size_t budget,
                                          const std::vector<Eigen::Vector3d>& members_W);
  // Coarse blocks that settled become pending refinements; sets next_refine_. Caller holds
  // mutex_.
  void QueueRefinesLocked();
  // The distance from a block's centre to the nearest member (infinite: none known), and the
  // level a picked block is meshed at.
  double NearestMemberM(const Eigen::Vector3i& block,
                        const std::vector<Eigen::Vector3d>& members_W) const;
  int LodOf(const DirtyBlock& dirty, double nearest_m) const;
  // Blocks the budget allows this period, from the CPU and block tokens.
  size_t BatchBudget(double elapsed_s);
  // Until new changes arrive, the next resend is due, or a period passed. Caller holds `lock`.
  void WaitForWork(std::unique_lock<std::mutex>& lock);
  // Samples (in batches under the map's lock), meshes, encodes and publishes `batch`.
  void SendBatch(const std::vector<DirtyBlock>& batch);
  void SendBlock(const DirtyBlock& dirty, const map::BlockSamples& samples);
  // Waits while a frame fuses, taking what it waited from *left_ms (the batch's allowance).
  void YieldToFusion(double* left_ms);

  const MeshStreamerOptions options_;
  const MeshStreamerHooks hooks_;

  // The thread's own.
  // Blocks sent with a mesh, and a hash of the Draco bytes last sent: a block meshed again to
  // the same bytes (a neighbour's change that missed its cells) is not sent again.
  std::map<Eigen::Vector3i, size_t, BlockLess> with_surface_;
  // Blocks whose samples were on disk (paging): sent neither empty nor stale; back to pending_
  // every kPagedRetry, meshed once they are resident again.
  std::map<Eigen::Vector3i, DirtyBlock, BlockLess> paged_;
  std::chrono::steady_clock::time_point paged_retry_;
  std::map<Eigen::Vector3i, std::chrono::steady_clock::time_point, BlockLess> last_sent_;
  // The earliest time a pending block held back by min_resend_ms becomes due (NextBatchLocked).
  std::chrono::steady_clock::time_point next_resend_ = std::chrono::steady_clock::time_point::max();
  // The earliest time a coarse block settles (QueueRefinesLocked).
  std::chrono::steady_clock::time_point next_refine_ = std::chrono::steady_clock::time_point::max();
  StageTimings latency_;  // "picked" and "published" (thread safe)
  double block_tokens_ = 0, cpu_tokens_ms_ = 0;
  double cpu_ms_per_block_ = 1;  // measured, smoothed

  mutable std::mutex mutex_;  // guards everything below
  std::condition_variable cv_;
  std::map<Eigen::Vector3i, DirtyBlock, BlockLess> pending_;
  // Blocks whose last send was coarse, and when it went out (the server's wall clock, ns).
  std::map<Eigen::Vector3i, int64_t, BlockLess> coarse_;
  MeshStreamerStats stats_;
  bool busy_ = false;  // a batch is being meshed
  bool stop_ = false;
  std::thread thread_;  // last member: started after everything it uses exists
};

}  // namespace paintbrush::mesh
