// Draco compression of block meshes: positions quantised so that every vertex stays within a
// given share of a voxel of where it was, colour as RGB bytes, class as a uint16 attribute.
// Decoding checks what it returns (vertex and face counts, indices, finite positions inside the
// block): a corrupt or hostile block is an error, never a crash.
#pragma once

#include <string>

#include <Eigen/Core>

#include "common/status.h"
#include "server/mesh/block_mesh.h"

namespace paintbrush::mesh {

struct DracoOptions {
  // Largest distance of a decoded vertex from the original, in voxels of the block's level.
  double max_vertex_error_voxels = 0.25;
  // Bits kept of each colour channel (1..8): each channel is rounded to the nearest of 2^bits
  // levels, at most half a level off, so that Draco's colour residuals shrink.
  int colour_bits = 8;
  int encode_speed = 5;  // Draco's 0 (smallest) .. 10 (fastest)
  int decode_speed = 5;
};

// Where a block's vertices may lie: the block's cells and its low border, in metres.
struct BlockBounds {
  Eigen::Vector3f min_W, max_W;
};
BlockBounds BoundsOfBlock(const Eigen::Vector3i& block, int block_voxels, double voxel_size_m);

// The lattice step of quantised positions, metres: the largest power-of-two share of a voxel
// whose half stays below options.max_vertex_error_voxels (the largest error of a vertex).
double QuantisationStepM(double voxel_size_m, const DracoOptions& options);

// Encodes a non-empty mesh whose vertices lie within `bounds` (quantised on a lattice anchored
// at bounds.min_W, so that neighbouring blocks share one lattice and seam vertices stay equal).
// INVALID_ARGUMENT for an empty mesh, INTERNAL when Draco fails.
Result<std::string> EncodeBlockMesh(const BlockMesh& mesh, const BlockBounds& bounds,
                                    double voxel_size_m, const DracoOptions& options);

// Decodes a block; INVALID_ARGUMENT when the bytes are not a Draco mesh with positions, colour
// and class, or hold an index out of range or a position outside `bounds` (with a margin of
// `tolerance_m`).
Result<BlockMesh> DecodeBlockMesh(const std::string& bytes, const BlockBounds& bounds,
                                  float tolerance_m);

}  // namespace paintbrush::mesh
