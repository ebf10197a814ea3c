// Meshes of the map's blocks for remote viewers: the zero crossing of a block's TSDF samples as a
// triangle mesh with per-vertex colour and class (naive surface nets: one vertex per cell that
// the surface crosses, at the mean of its edge crossings; one quad per crossed edge). Plain C++
// on map::BlockSamples; no OpenVDB, no lock: the samples are a copy.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "common/status.h"
#include "server/map/block_extract.h"

namespace paintbrush::mesh {

// A triangle mesh in the world frame. Value type.
struct BlockMesh {
  std::vector<Eigen::Vector3f> positions_W;    // metres
  std::vector<std::array<uint8_t, 3>> rgb;     // per vertex, R G B
  std::vector<uint16_t> class_id;              // per vertex, 0 = no class
  std::vector<std::array<uint32_t, 3>> faces;  // counter-clockwise seen from free space

  size_t vertex_count() const { return positions_W.size(); }
  size_t face_count() const { return faces.size(); }
  bool empty() const { return faces.empty(); }
};

struct MeshingOptions {
  double min_weight = 1.0;  // samples observed less count as unobserved
  // A sign change between two samples whose distances differ by more than this many voxels is
  // not a surface (the clamped ±truncation values on both sides of unobserved space).
  double max_jump_voxels = 2.0;
  // INVALID_ARGUMENT naming the field when a value is out of its range.
  Status Validate() const;
};

// The surface of one block: cells with a corner in the block's voxels or on its low border get
// vertices, edges starting in the block get quads, so adjacent blocks' meshes meet without gaps
// (the seam vertices are computed from the same samples by both) or overlaps. Empty when the
// samples hold no surface.
BlockMesh MeshBlock(const map::BlockSamples& samples, const MeshingOptions& options);

// The same block at a lower level of detail: every 2^level-th sample (level 0: the samples as
// they are). The coarse samples keep the block's extent, with voxels 2^level times larger.
map::BlockSamples CoarsenSamples(const map::BlockSamples& samples, int level);

// Size of the mesh written as a binary PLY (float positions, uchar colour, ushort class, int
// faces): the raw size Draco's ratio is measured against.
size_t RawPlyBytes(const BlockMesh& mesh);

}  // namespace paintbrush::mesh
