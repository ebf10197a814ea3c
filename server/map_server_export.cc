// MapServer's export: the grids as one OpenVDB file and the surface as a binary PLY mesh with
// colours and classes, meshed block by block (server/mesh's surface nets) under the shared lock.
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "server/map_server.h"
#include "server/mesh/block_mesh.h"

namespace paintbrush::server {
namespace {

// Binary little-endian PLY: x y z (float), red green blue (uchar), class (ushort); faces as
// uchar count + int indices.
Status WritePly(const std::string& path, const mesh::BlockMesh& mesh) {
  std::ofstream out(path, std::ios::binary);
  if (!out) return {StatusCode::kUnavailable, "cannot write " + path};
  out << "ply\nformat binary_little_endian 1.0\ncomment paintbrush map export\n"
      << "element vertex " << mesh.vertex_count() << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property uchar red\nproperty uchar green\nproperty uchar blue\n"
      << "property ushort class\n"
      << "element face " << mesh.face_count() << "\n"
      << "property list uchar int vertex_indices\nend_header\n";
  for (size_t i = 0; i < mesh.vertex_count(); ++i) {
    out.write(reinterpret_cast<const char*>(mesh.positions_W[i].data()), 3 * sizeof(float));
    out.write(reinterpret_cast<const char*>(mesh.rgb[i].data()), 3);
    out.write(reinterpret_cast<const char*>(&mesh.class_id[i]), sizeof(uint16_t));
  }
  for (const std::array<uint32_t, 3>& f : mesh.faces) {
    const uint8_t three = 3;
    out.write(reinterpret_cast<const char*>(&three), 1);
    for (uint32_t v : f) {
      const int32_t index = static_cast<int32_t>(v);
      out.write(reinterpret_cast<const char*>(&index), sizeof(index));
    }
  }
  out.close();
  return out ? Status::Ok() : Status(StatusCode::kUnavailable, "cannot write " + path);
}

void Append(const mesh::BlockMesh& block, mesh::BlockMesh* all) {
  const uint32_t base = static_cast<uint32_t>(all->positions_W.size());
  all->positions_W.insert(all->positions_W.end(), block.positions_W.begin(),
                          block.positions_W.end());
  all->rgb.insert(all->rgb.end(), block.rgb.begin(), block.rgb.end());
  all->class_id.insert(all->class_id.end(), block.class_id.begin(), block.class_id.end());
  for (const std::array<uint32_t, 3>& f : block.faces) {
    all->faces.push_back({f[0] + base, f[1] + base, f[2] + base});
  }
}

}  // namespace

Status MapServer::ExportMap(const std::string& dir) {
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  {
    std::unique_lock lock(map_mutex_);  // every block resident: paged ones come back
    if (Status s = map_->PageInNear(Eigen::Vector3d::Zero(), 1e9); !s.ok())
      std::fprintf(stderr, "map export: %s\n", s.message().c_str());
  }
  std::vector<uint64_t> keys;
  {
    std::shared_lock lock(map_mutex_);
    if (Status s = map_->ExportGrids(dir + "/map.vdb"); !s.ok()) return s;
    keys = map_->SnapshotBlockKeys();
  }
  // The mesh blocks (SampleBlock's size) that overlap each map block, each once.
  const int block_voxels = options_.mesh().block_voxels();
  const auto floor_div = [](int a, int b) { return a >= 0 ? a / b : -((-a + b - 1) / b); };
  std::set<Eigen::Vector3i, mesh::BlockLess> mesh_blocks;
  for (uint64_t key : keys) {
    const Eigen::Vector3i origin = map::TsdfMap::SnapshotBlockOrigin(key);
    Eigen::Vector3i lo, hi;
    for (int a = 0; a < 3; ++a) {
      lo[a] = floor_div(origin[a], block_voxels);
      hi[a] = floor_div(origin[a] + map::TsdfMap::kSnapshotBlockVoxels - 1, block_voxels);
    }
    for (int x = lo.x(); x <= hi.x(); ++x) {
      for (int y = lo.y(); y <= hi.y(); ++y) {
        for (int z = lo.z(); z <= hi.z(); ++z) mesh_blocks.insert(Eigen::Vector3i(x, y, z));
      }
    }
  }
  mesh::MeshingOptions meshing;
  meshing.min_weight = options_.mesh().min_weight();
  mesh::BlockMesh all;
  for (const Eigen::Vector3i& block : mesh_blocks) {
    const map::BlockSamples samples = SampleBlock(block);
    if (!samples.empty()) Append(mesh::MeshBlock(samples, meshing), &all);
  }
  return WritePly(dir + "/mesh.ply", all);
}

}  // namespace paintbrush::server
