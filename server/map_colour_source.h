// The map's fused colours as VOP features sample them: a semantics::SurfaceColourSource over the
// colour queries of TsdfMap, so that the feature code needs no map and the map no features.
#pragma once

#include <span>

#include <Eigen/Core>

#include "server/map/tsdf_map.h"
#include "server/semantics/vop_features.h"

namespace paintbrush {

// ColourAt gives the trilinear blend of the coloured voxels around p_W (or the nearest voxel's
// colour when `trilinear` is false), false where none of them has colour. Thread safe for
// concurrent calls; valid while the map lives and is not being fused into.
class MapColourSource : public semantics::SurfaceColourSource {
 public:
  MapColourSource(const map::TsdfMap& map, bool trilinear) : map_(map), trilinear_(trilinear) {}

  bool ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const override;
  // One map query for the whole batch.
  void ColoursAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* rgb,
                 bool* found) const override;
  // Nearest-voxel colours are 8 bits a channel, and a voxel's colour is sampled by the patches of
  // all its neighbours: a per-thread memo of RgbToLab by packed colour (direct-mapped) saves most
  // conversions and gives the same bits.
  void LabsAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* lab,
              bool* found) const override;

 private:
  const map::TsdfMap& map_;
  const bool trilinear_;
};

}  // namespace paintbrush
