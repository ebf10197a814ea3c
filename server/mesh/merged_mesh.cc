#include "server/mesh/merged_mesh.h"

#include <cmath>
#include <cstdlib>
#include <string>

#include "server/mesh/draco_block.h"

namespace paintbrush::mesh {
namespace {

constexpr int kMaxBlockIndex = 1 << 20;  // as the map's leaf keys
constexpr int kMaxLod = 4;

Status CheckGeometry(const EncodedBlock& b) {
  const auto bad = [](const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "map block refused: " + why);
  };
  if (b.block_voxels < 8 || b.block_voxels > 256 || b.block_voxels % 8 != 0)
    return bad("block_voxels " + std::to_string(b.block_voxels) +
               " is not a multiple of 8 in 8..256");
  if (!(b.voxel_size_m > 1e-4 && b.voxel_size_m < 10))
    return bad("voxel size " + std::to_string(b.voxel_size_m) + " m is out of range");
  if (b.lod < 0 || b.lod > kMaxLod || (b.block_voxels >> b.lod) < 2)
    return bad("level of detail " + std::to_string(b.lod) + " is out of range");
  for (int axis = 0; axis < 3; ++axis) {
    if (std::abs(b.block[axis]) > kMaxBlockIndex) return bad("block index is out of range");
  }
  return Status::Ok();
}

}  // namespace

Status MergedMesh::Apply(const EncodedBlock& b) {
  if (Status s = CheckGeometry(b); !s.ok()) {
    ++refused_;
    return s;
  }
  auto it = blocks_.find(b.block);
  if (it != blocks_.end() && it->second.map_version > b.map_version && it->second.lod <= b.lod) {
    ++stale_;
    return Status::Ok();
  }
  if (b.draco.empty()) {
    if (it != blocks_.end()) blocks_.erase(it);
    ++applied_;
    return Status::Ok();
  }
  const int step = 1 << b.lod;
  const double voxel = b.voxel_size_m * step;
  const BlockBounds bounds = BoundsOfBlock(b.block, b.block_voxels / step, voxel);
  Result<BlockMesh> mesh = DecodeBlockMesh(b.draco, bounds, static_cast<float>(voxel * 0.5));
  if (!mesh.ok()) {
    ++refused_;
    return mesh.status();
  }
  Block& block = blocks_[b.block];
  block.mesh = std::move(mesh).value();
  block.map_version = b.map_version;
  block.lod = b.lod;
  block.draco = b.draco;
  ++applied_;
  return Status::Ok();
}

BlockMesh MergedMesh::Combined() const {
  BlockMesh out;
  for (const auto& [key, block] : blocks_) {
    const auto base = static_cast<uint32_t>(out.positions_W.size());
    const BlockMesh& m = block.mesh;
    out.positions_W.insert(out.positions_W.end(), m.positions_W.begin(), m.positions_W.end());
    out.rgb.insert(out.rgb.end(), m.rgb.begin(), m.rgb.end());
    out.class_id.insert(out.class_id.end(), m.class_id.begin(), m.class_id.end());
    for (const auto& f : m.faces) out.faces.push_back({f[0] + base, f[1] + base, f[2] + base});
  }
  return out;
}

}  // namespace paintbrush::mesh
