// The map's mesh as a viewer holds it: the newest decoded mesh of every block, built from the
// encoded blocks of the map-blocks stream. Blocks from the network are checked (geometry fields,
// Draco bytes, vertices inside their block); a bad one is refused, counted, and changes nothing.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "common/status.h"
#include "server/mesh/block_mesh.h"
#include "server/mesh/mesh_streamer.h"

namespace paintbrush::mesh {

// NOT thread safe: one owner applies blocks and reads the mesh.
class MergedMesh {
 public:
  struct Block {
    BlockMesh mesh;
    uint64_t map_version = 0;
    int lod = 0;
    std::string draco;  // the block's Draco bytes as received (for forwarding, e.g. to a page)
  };

  // Takes one block: its mesh replaces the block's (an empty one removes it) unless the block
  // already holds a newer map version at the same or a finer level. INVALID_ARGUMENT (counted in
  // refused()) for geometry fields out of range or bytes that are not a valid block mesh.
  Status Apply(const EncodedBlock& block);

  const std::map<Eigen::Vector3i, Block, BlockLess>& blocks() const { return blocks_; }
  // Every block's mesh in one (block order).
  BlockMesh Combined() const;
  uint64_t applied() const { return applied_; }
  uint64_t refused() const { return refused_; }
  uint64_t stale() const { return stale_; }  // older than what the block holds; ignored

 private:
  std::map<Eigen::Vector3i, Block, BlockLess> blocks_;
  uint64_t applied_ = 0, refused_ = 0, stale_ = 0;
};

}  // namespace paintbrush::mesh
