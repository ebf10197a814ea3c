#include "server/mesh/map_block_proto.h"

namespace paintbrush::mesh {

proto::MapBlock BlockToProto(const EncodedBlock& b) {
  proto::MapBlock m;
  m.set_bx(b.block.x());
  m.set_by(b.block.y());
  m.set_bz(b.block.z());
  m.set_block_voxels(b.block_voxels);
  m.set_voxel_size_m(static_cast<float>(b.voxel_size_m));
  m.set_map_version(b.map_version);
  m.set_draco(b.draco);
  m.set_vertex_count(b.vertex_count);
  m.set_triangle_count(b.face_count);
  m.set_lod(b.lod);
  m.set_changed_ns(b.changed_ns);
  return m;
}

EncodedBlock BlockFromProto(const proto::MapBlock& m) {
  EncodedBlock b;
  b.block = Eigen::Vector3i(m.bx(), m.by(), m.bz());
  b.block_voxels = m.block_voxels();
  b.voxel_size_m = m.voxel_size_m();
  b.map_version = m.map_version();
  b.draco = m.draco();
  b.vertex_count = m.vertex_count();
  b.face_count = m.triangle_count();
  b.lod = m.lod();
  b.changed_ns = m.changed_ns();
  return b;
}

std::string BlockInstanceId(const Eigen::Vector3i& block) {
  return "block/" + std::to_string(block.x()) + "/" + std::to_string(block.y()) + "/" +
         std::to_string(block.z());
}

}  // namespace paintbrush::mesh
