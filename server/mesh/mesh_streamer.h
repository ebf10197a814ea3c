// The server's mesh blocks: a background thread takes the blocks fusion changed, copies each
// block's values (through a callback that holds the map's shared lock only for the copy), meshes
// and Draco-encodes it outside any lock, and hands the encoded block to a sink (the DDS side
// writes it on the map-blocks stream). At most max_blocks_per_s blocks per second, oldest change
// first; a block that changes again before it is sent is sent once.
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

// A block fusion changed, and when (the server's wall clock, ns) it first changed unsent.
struct DirtyBlock {
  Eigen::Vector3i block;
  int64_t changed_ns = 0;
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
  int64_t changed_ns = 0;
  double mesh_ms = 0, encode_ms = 0;
};

// Meshes (at level of detail `lod`) and encodes one block's samples. An empty mesh gives an
// empty `draco`.
Result<EncodedBlock> EncodeBlock(const map::BlockSamples& samples, int lod,
                                 const MeshingOptions& meshing, const DracoOptions& draco);

struct MeshStreamerOptions {
  int block_voxels = 32;          // a multiple of 8
  double max_blocks_per_s = 200;  // blocks meshed and sent per second at most
  int period_ms = 100;            // how often the thread looks for changed blocks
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
};

// Thread safe. Owns the meshing thread, started by the constructor and joined by the destructor.
class MeshStreamer {
 public:
  // Changed blocks since the last call (the caller's dirty set, emptied).
  using TakeDirty = std::function<std::vector<DirtyBlock>()>;
  // A block's samples, copied under the map's shared lock.
  using Sample = std::function<map::BlockSamples(const Eigen::Vector3i& block)>;
  // Hands an encoded block on; called on the meshing thread.
  using Publish = std::function<void(const EncodedBlock&)>;

  // Options must be valid (Validate()).
  MeshStreamer(const MeshStreamerOptions& options, TakeDirty take_dirty, Sample sample,
               Publish publish);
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
  // The up to `budget` pending blocks changed longest ago, removed from pending_.
  std::vector<DirtyBlock> NextBatchLocked(size_t budget);
  void SendBlock(const DirtyBlock& dirty);

  const MeshStreamerOptions options_;
  const TakeDirty take_dirty_;
  const Sample sample_;
  const Publish publish_;

  std::set<Eigen::Vector3i, BlockLess> with_surface_;  // sent with a mesh; the thread's own

  mutable std::mutex mutex_;  // guards everything below
  std::condition_variable cv_;
  std::map<Eigen::Vector3i, DirtyBlock, BlockLess> pending_;
  MeshStreamerStats stats_;
  bool busy_ = false;  // a batch is being meshed
  bool stop_ = false;
  std::thread thread_;  // last member: started after everything it uses exists
};

}  // namespace paintbrush::mesh
