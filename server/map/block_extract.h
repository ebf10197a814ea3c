// The values of one mesh block of the map (server/mesh/ meshes them): a cube of block_voxels³
// voxels plus a border of one voxel on every side, so that the cells on the seam between two
// blocks are meshed alike by both (their vertices agree) and every quad has one owner. Plain types,
// no OpenVDB: TsdfMap::SampleBlock (block_extract.cc) copies them out under the map's shared lock,
// and the mesher works on the copy without holding any lock.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "server/map/voxel_label.h"

namespace paintbrush::map {

struct BlockSamples {
  Eigen::Vector3i block = Eigen::Vector3i::Zero();  // block index
  int block_voxels = 0;                             // voxels per block edge
  double voxel_size_m = 0;
  uint64_t map_version = 0;  // frames fused when sampled
  // dim()³ samples each, index (x · dim + y) · dim + z from first_sample().
  std::vector<float> sdf_m;       // signed distance, metres (0 where unobserved)
  std::vector<float> weight;      // accumulated weight (0 = unobserved)
  std::vector<int32_t> colour;    // packed 0x00RRGGBB (0 where none was fused)
  std::vector<ClassId> class_id;  // label's class near the surface (kNoClass elsewhere)
  size_t observed = 0;            // samples with weight > 0
  bool paged_out = false;         // part of it is on disk (paging): these samples are not it
  // It cannot hold surface the caller's mesher meshes (TsdfMap::SampleBlock): no surface leaf
  // (nothing copied) or samples on one side of zero (labels not read).
  bool surface_ruled_out = false;

  int dim() const { return block_voxels + 2; }
  size_t Index(int x, int y, int z) const {
    return (static_cast<size_t>(x) * dim() + y) * dim() + z;
  }
  // Voxel index of the block's first voxel, whose centre is first_voxel() × voxel_size_m.
  Eigen::Vector3i first_voxel() const { return block * block_voxels; }
  // Voxel index of sample (0, 0, 0): the border voxel below the first.
  Eigen::Vector3i first_sample() const { return first_voxel() - Eigen::Vector3i::Ones(); }
  bool empty() const { return observed == 0; }
};

// What a mesher of the samples takes for surface, so that TsdfMap::SampleBlock can rule out
// blocks without any: a sign change between two neighbouring samples observed at least
// min_weight whose distances lie at most 2 · within_m apart. within_m = 0: nothing ruled out.
struct SurfaceTest {
  double within_m = 0;
  double min_weight = 0;
};

// The block holding a voxel index (floor division by block_voxels).
inline Eigen::Vector3i BlockOfVoxel(const Eigen::Vector3i& voxel, int block_voxels) {
  const auto floor_div = [block_voxels](int v) {
    return v >= 0 ? v / block_voxels : -((-v + block_voxels - 1) / block_voxels);
  };
  return {floor_div(voxel.x()), floor_div(voxel.y()), floor_div(voxel.z())};
}

}  // namespace paintbrush::map
