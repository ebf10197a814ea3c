// TsdfMap::SampleBlock: copies a mesh block's TSDF, weight, colour and labels out of the grids,
// leaf by leaf (a leaf's values are contiguous, so each overlap is a few short row copies).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <unordered_map>

#include "server/map/block_extract.h"
#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

// Copies the part of one leaf of each grid that overlaps the block's samples.
void CopyLeafOverlap(const TsdfLeaf& tsdf, const WeightLeaf* weight, const ColourLeaf* colour,
                     const openvdb::Coord& first, BlockSamples* out) {
  const openvdb::Coord& o = tsdf.origin();
  const int dim = out->dim();
  const int x0 = std::max(o.x(), first.x()), x1 = std::min(o.x() + kLeafDim, first.x() + dim);
  const int y0 = std::max(o.y(), first.y()), y1 = std::min(o.y() + kLeafDim, first.y() + dim);
  const int z0 = std::max(o.z(), first.z()), z1 = std::min(o.z() + kLeafDim, first.z() + dim);
  for (int x = x0; x < x1; ++x) {
    for (int y = y0; y < y1; ++y) {
      for (int z = z0; z < z1; ++z) {
        const openvdb::Index offset = TsdfLeaf::coordToOffset(openvdb::Coord(x, y, z));
        const float w = weight != nullptr ? static_cast<float>(weight->getValue(offset)) : 0.0f;
        if (!(w > 0)) continue;
        const size_t i = out->Index(x - first.x(), y - first.y(), z - first.z());
        out->sdf_m[i] = tsdf.getValue(offset);
        out->weight[i] = w;
        out->colour[i] = colour != nullptr ? colour->getValue(offset) : 0;
        ++out->observed;
      }
    }
  }
}

// The class of every observed sample within a voxel of the surface (where mesh vertices lie).
void ReadBlockLabels(const TsdfMap& map, BlockSamples* out) {
  const int dim = out->dim();
  const float near_m = static_cast<float>(out->voxel_size_m);
  const Eigen::Vector3i first = out->first_sample();
  std::vector<VoxelKey> keys;
  std::vector<size_t> indices;
  for (int x = 0; x < dim; ++x) {
    for (int y = 0; y < dim; ++y) {
      for (int z = 0; z < dim; ++z) {
        const size_t i = out->Index(x, y, z);
        if (out->weight[i] > 0 && std::abs(out->sdf_m[i]) < near_m) {
          keys.push_back({first.x() + x, first.y() + y, first.z() + z});
          indices.push_back(i);
        }
      }
    }
  }
  const std::vector<VoxelLabel> labels = map.ReadLabels(keys);
  for (size_t k = 0; k < keys.size(); ++k) out->class_id[indices[k]] = labels[k].class_id;
}

// Whether a surface voxel (within the band of the zero crossing that fusion, paging and restores
// keep per leaf, as boxes per 4³ brick) lies in the voxels [lo, hi] of the `leaves`³ leaves from
// first_leaf. The outer leaves hold the samples' one-voxel border only, so their bricks count
// only where their boxes reach into it.
bool AnySurfaceIn(const std::unordered_map<uint64_t, SurfaceBricks>& surface_bricks,
                  const openvdb::Coord& first_leaf, int leaves, const openvdb::Coord& lo,
                  const openvdb::Coord& hi) {
  for (int lx = 0; lx < leaves; ++lx) {
    for (int ly = 0; ly < leaves; ++ly) {
      for (int lz = 0; lz < leaves; ++lz) {
        const openvdb::Coord origin =
            first_leaf.offsetBy(lx * kLeafDim, ly * kLeafDim, lz * kLeafDim);
        auto it = surface_bricks.find(LeafKey(origin));
        if (it == surface_bricks.end()) continue;
        const SurfaceBricks& bricks = it->second;
        for (int b = 0; b < 8; ++b) {
          if ((bricks.mask & (1 << b)) != 0 && bricks.BoxOf(origin, b).hasOverlap({lo, hi})) {
            return true;
          }
        }
      }
    }
  }
  return false;
}

// Whether two neighbouring samples, both observed at least min_weight, change sign with their
// distances at most 2 · within_m apart (so one lies within within_m of zero): the edges a mesher
// of SurfaceTest finds surface on.
bool AnyCrossing(const BlockSamples& s, const SurfaceTest& test) {
  const int dim = s.dim();
  const float min_weight = static_cast<float>(test.min_weight);
  const float max_jump_m = static_cast<float>(2 * test.within_m);
  const size_t stride[3] = {static_cast<size_t>(dim) * dim, static_cast<size_t>(dim), 1};
  for (int x = 0; x < dim; ++x) {
    for (int y = 0; y < dim; ++y) {
      for (int z = 0; z < dim; ++z) {
        const size_t i = s.Index(x, y, z);
        if (!(s.weight[i] >= min_weight)) continue;
        const int at[3] = {x, y, z};
        for (int axis = 0; axis < 3; ++axis) {
          if (at[axis] + 1 >= dim) continue;
          const size_t j = i + stride[axis];
          if (!(s.weight[j] >= min_weight)) continue;
          const float a = s.sdf_m[i], b = s.sdf_m[j];
          if ((a < 0) != (b < 0) && std::abs(a - b) <= max_jump_m) return true;
        }
      }
    }
  }
  return false;
}

// Whether part of the block's samples lies in a block paged to disk (2 pages per axis at most).
bool AnyPaged(const PageTable& pages, const openvdb::Coord& first, int dim) {
  for (int corner = 0; corner < 8 && !pages.paged.empty(); ++corner) {
    const openvdb::Coord c = first.offsetBy(corner & 1 ? dim - 1 : 0, corner & 2 ? dim - 1 : 0,
                                            corner & 4 ? dim - 1 : 0);
    if (pages.paged.count(BlockKey(c)) != 0) return true;
  }
  return false;
}

}  // namespace

BlockSamples TsdfMap::SampleBlock(const Eigen::Vector3i& block, int block_voxels,
                                  const SurfaceTest& test) const {
  BlockSamples out;
  out.block = block;
  out.block_voxels = block_voxels;
  out.voxel_size_m = options_.voxel_size_m;
  out.map_version = grids_->frames_fused;
  const Eigen::Vector3i first_sample = out.first_sample();
  const openvdb::Coord first(first_sample.x(), first_sample.y(), first_sample.z());
  const Eigen::Vector3i first_voxel = out.first_voxel();
  const openvdb::Coord first_leaf(first_voxel.x() - kLeafDim, first_voxel.y() - kLeafDim,
                                  first_voxel.z() - kLeafDim);
  const int dim = out.dim();
  const size_t count = static_cast<size_t>(dim) * dim * dim;
  out.paged_out = AnyPaged(grids_->pages, first, dim);
  // Leaves overlapping the samples: the block's own and those holding its border.
  const int leaves = block_voxels / kLeafDim + 2;
  // A sign change the caller meshes has an observed sample within test.within_m of zero,
  // inside the band (|TSDF| < half the truncation) of the surface bricks that fusion keeps, so
  // a block without surface bricks has none: most blocks fusion changes are carved free space.
  const bool rule_out = test.within_m > 0 && test.min_weight > 0 &&
                        test.within_m < 0.5 * options_.truncation_m() && !out.paged_out;
  // (Bricks of the outer leaves outside the one-voxel border do not count.)
  if (rule_out &&
      !AnySurfaceIn(grids_->surface_bricks, first_leaf, leaves, first, first.offsetBy(dim - 1))) {
    out.surface_ruled_out = true;
    return out;
  }
  bool allocated = false;
  const auto& tsdf_tree = grids_->tsdf->tree();
  const auto& weight_tree = grids_->weight->tree();
  const auto& colour_tree = grids_->colour->tree();
  for (int lx = 0; lx < leaves; ++lx) {
    for (int ly = 0; ly < leaves; ++ly) {
      for (int lz = 0; lz < leaves; ++lz) {
        const openvdb::Coord origin =
            first_leaf.offsetBy(lx * kLeafDim, ly * kLeafDim, lz * kLeafDim);
        const TsdfLeaf* tsdf = tsdf_tree.probeConstLeaf(origin);
        if (tsdf == nullptr) continue;
        if (!allocated) {
          out.sdf_m.assign(count, 0.0f);
          out.weight.assign(count, 0.0f);
          out.colour.assign(count, 0);
          out.class_id.assign(count, kNoClass);
          allocated = true;
        }
        CopyLeafOverlap(*tsdf, weight_tree.probeConstLeaf(origin),
                        colour_tree.probeConstLeaf(origin), first, &out);
      }
    }
  }
  if (rule_out && allocated && !AnyCrossing(out, test)) {
    out.surface_ruled_out = true;  // near the surface but without a crossing: no labels read
    return out;
  }
  if (allocated) ReadBlockLabels(*this, &out);
  return out;
}

}  // namespace paintbrush::map
