// Internal to server/map: the OpenVDB grids behind TsdfMap. Included only by server/map/*.cc and
// raycast/task_graph.cc.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include <openvdb/openvdb.h>
#include <tbb/task_arena.h>

#include "server/map/tsdf_map.h"

namespace paintbrush::map {

using TsdfGrid = openvdb::FloatGrid;  // signed distance in metres, clamped to ±truncation
// Accumulated observation weight, in half precision: 11 significant bits are ample for a weight
// that only scales a running average (and is clamped at max_weight), at half the bytes. Reads
// convert to float; writes round to nearest.
using WeightValue = openvdb::math::half;
using WeightGrid = openvdb::Grid<openvdb::tree::Tree4<WeightValue, 5, 4, 3>::Type>;
using ColourGrid = openvdb::Int32Grid;  // packed 0x00RRGGBB running average
using LabelGrid = openvdb::Int32Grid;  // class id (bits 0–15) | provenance (bits 16–17); 0 = none
using TsdfLeaf = TsdfGrid::TreeType::LeafNodeType;
using WeightLeaf = WeightGrid::TreeType::LeafNodeType;
using ColourLeaf = ColourGrid::TreeType::LeafNodeType;
constexpr int kLeafDim = TsdfLeaf::DIM;  // 8
constexpr int kBrickDim = 4;             // surface bricks: 2x2x2 per leaf

// Brick bit of a voxel offset within a leaf (offset = x << 6 | y << 3 | z).
inline int BrickBit(int offset) {
  return (((offset >> 8) & 1) << 2) | (((offset >> 5) & 1) << 1) | ((offset >> 2) & 1);
}

inline int32_t PackBgr(int b, int g, int r) { return (r << 16) | (g << 8) | b; }
inline int UnpackB(int32_t c) { return c & 0xff; }
inline int UnpackG(int32_t c) { return (c >> 8) & 0xff; }
inline int UnpackR(int32_t c) { return (c >> 16) & 0xff; }

// Key of a leaf origin for hash sets: 21 bits per axis (±1M leaves' worth of voxels).
inline uint64_t LeafKey(const openvdb::Coord& origin) {
  constexpr int64_t kBias = 1 << 20;
  return (static_cast<uint64_t>((origin.x() >> 3) + kBias) << 42) |
         (static_cast<uint64_t>((origin.y() >> 3) + kBias) << 21) |
         static_cast<uint64_t>((origin.z() >> 3) + kBias);
}
inline openvdb::Coord LeafOriginFromKey(uint64_t key) {
  constexpr int64_t kBias = 1 << 20;
  constexpr uint64_t kMask = (1u << 21) - 1;
  return openvdb::Coord(static_cast<int>(static_cast<int64_t>((key >> 42) & kMask) - kBias) * 8,
                        static_cast<int>(static_cast<int64_t>((key >> 21) & kMask) - kBias) * 8,
                        static_cast<int>(static_cast<int64_t>(key & kMask) - kBias) * 8);
}

// The bytes of a grid's leaves and of the rest of its tree.
template <typename GridT>
GridMemory GridMemoryOf(const GridT& grid) {
  GridMemory memory;
  for (auto it = grid.tree().cbeginLeaf(); it; ++it) {
    ++memory.leaves;
    memory.leaf_bytes += it->memUsage();
  }
  const uint64_t total = grid.memUsage();
  memory.node_bytes = total > memory.leaf_bytes ? total - memory.leaf_bytes : 0;
  return memory;
}

// The surface bricks of one leaf.
struct SurfaceBricks {
  uint8_t mask = 0;  // bit BrickBit() per brick that holds a surface voxel
  // Per brick, the inclusive box of its surface voxels relative to the brick's first voxel:
  // 2 bits per bound, in the order lo x, y, z, hi x, y, z from bit 0.
  uint16_t box[8] = {};

  int Lo(int brick, int axis) const { return (box[brick] >> (2 * axis)) & 3; }
  int Hi(int brick, int axis) const { return (box[brick] >> (2 * axis + 6)) & 3; }

  // The inclusive index box of brick `brick`'s surface voxels, in the leaf at `leaf_origin`.
  openvdb::CoordBBox BoxOf(const openvdb::Coord& leaf_origin, int brick) const {
    const openvdb::Coord first = leaf_origin.offsetBy(
        (brick >> 2 & 1) * kBrickDim, (brick >> 1 & 1) * kBrickDim, (brick & 1) * kBrickDim);
    return {first.offsetBy(Lo(brick, 0), Lo(brick, 1), Lo(brick, 2)),
            first.offsetBy(Hi(brick, 0), Hi(brick, 1), Hi(brick, 2))};
  }
};

// The surface bricks of a leaf: observed voxels within `surface_band` of the zero crossing, and
// the box of those voxels in each 4x4x4 brick (tsdf_map.cc).
SurfaceBricks SurfaceBricksOf(const TsdfLeaf& leaf, float surface_band);

// A page block: the leaves under one level-1 node of the grids (16^3 leaves, 128^3 voxels), paged
// to disk and back as one file. Its key is LeafKey of the node's origin.
using BlockNode = TsdfGrid::TreeType::RootNodeType::ChildNodeType::ChildNodeType;
constexpr int kBlockDim = BlockNode::DIM;  // 128 voxels
inline openvdb::Coord BlockOrigin(const openvdb::Coord& voxel) {
  return openvdb::Coord(voxel.x() & ~(kBlockDim - 1), voxel.y() & ~(kBlockDim - 1),
                        voxel.z() & ~(kBlockDim - 1));
}
inline uint64_t BlockKey(const openvdb::Coord& voxel) { return LeafKey(BlockOrigin(voxel)); }

// A block's grids as read from a page or snapshot file, checked: every grid there with its own
// type, the three of the TSDF sharing one topology, every leaf inside the block.
struct BlockGrids {
  TsdfGrid::Ptr tsdf;
  WeightGrid::Ptr weight;
  ColourGrid::Ptr colour;
  LabelGrid::Ptr labels;  // null when the block had no labels
};
// A block file's bytes (paging.cc): OpenVDB with zip, and a checksum of the leaves in its
// metadata. Decoding checks it: UNPARSABLE_PAYLOAD "<name> is corrupt: ..." when it fails.
Result<std::string> EncodeBlockFile(const openvdb::GridPtrVec& grids, const std::string& name);
Result<BlockGrids> DecodeBlockFile(const std::string& bytes, const std::string& name,
                                   const openvdb::Coord& origin);

// A block on disk (paging.cc).
struct PagedBlock {
  uint32_t leaves = 0;
  std::array<uint64_t, 4> labels_by_provenance = {};  // labels in the block when it left memory
  uint8_t cleared_provenances = 0;  // bit per Provenance cleared since (applied on the way back)
};

// The paging state: which blocks are on disk, which could not be read back.
struct PageTable {
  std::string dir;                                 // the page folder, created on the first page-out
  std::unordered_map<uint64_t, PagedBlock> paged;  // BlockKey -> block on disk
  std::unordered_map<uint64_t, Status> refused;    // BlockKey -> why it could not be read back
  // Blocks a journal replay keeps out of fusion (their snapshot copy already holds the frames
  // being replayed); labels still go in, see TsdfMap::HoldBlocks().
  std::unordered_set<uint64_t> held;
  uint64_t paged_leaves = 0;
  uint64_t page_outs = 0, page_ins = 0;
};

struct TsdfMap::LabelLayer {
  LabelGrid::Ptr grid;
  // Labelled voxels by provenance (resident and on disk), kept by every write so that
  // CountLabels() (the server's stats, each period) need not walk the whole grid.
  LabelCounts counts;
};

struct TsdfMap::Grids {
  // The three grids always share one topology: a leaf exists in all or none.
  TsdfGrid::Ptr tsdf;
  WeightGrid::Ptr weight;
  ColourGrid::Ptr colour;
  std::unordered_set<uint64_t> dirty_leaves;  // LeafKey of leaves changed since TakeDirtyLeaves
  // Per leaf, the 4x4x4 bricks that hold the surface (observed voxels within half the truncation
  // of the zero crossing) and the box of those voxels in each. The raycaster marches each ray
  // only from the first such box it meets to the last. Leaves without surface have no entry.
  std::unordered_map<uint64_t, SurfaceBricks> surface_bricks;
  uint64_t frames_fused = 0;
  PageTable pages;
  std::unique_ptr<tbb::task_arena> arena;  // bounds the worker threads to num_threads
};

}  // namespace paintbrush::map
