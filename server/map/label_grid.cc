// The label layer beside the TSDF: an Int32 grid on the TSDF's transform holding class id and
// provenance per labelled voxel, written under IncomingLabelWins, with counts kept per write.
#include <cmath>
#include <limits>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {

namespace {

int32_t PackLabel(const VoxelLabel& label) {
  return static_cast<int32_t>(label.class_id) | (static_cast<int32_t>(label.provenance) << 16);
}
VoxelLabel UnpackLabel(int32_t packed) {
  return {static_cast<ClassId>(packed & 0xffff), static_cast<Provenance>((packed >> 16) & 3)};
}
openvdb::Coord ToCoord(const VoxelKey& k) { return openvdb::Coord(k.x, k.y, k.z); }
// The voxel nearest p_W (the map's voxels are cell-centred: centre = index × voxel size).
openvdb::Coord NearestCoord(const Eigen::Vector3f& p_W, float inv_voxel) {
  return openvdb::Coord(static_cast<int>(std::floor(p_W.x() * inv_voxel + 0.5f)),
                        static_cast<int>(std::floor(p_W.y() * inv_voxel + 0.5f)),
                        static_cast<int>(std::floor(p_W.z() * inv_voxel + 0.5f)));
}

}  // namespace

size_t TsdfMap::WriteLabels(std::span<const std::pair<VoxelKey, VoxelLabel>> labels) {
  if (!labels_) {
    labels_ = std::make_shared<LabelLayer>();
    labels_->grid = LabelGrid::create(0);
    labels_->grid->setName("label");
    labels_->grid->setTransform(grids_->tsdf->transformPtr());
  }
  const bool paging = !grids_->pages.paged.empty() || !grids_->pages.refused.empty();
  LabelGrid::Accessor acc = labels_->grid->getAccessor();
  size_t applied = 0;
  for (const auto& [key, incoming] : labels) {
    const openvdb::Coord c = ToCoord(key);
    // A label for a block on disk brings the block back first; a refused block takes none.
    if (paging && !BlockUsable(BlockKey(c))) continue;
    int32_t packed = 0;
    const bool active = acc.probeValue(c, packed);
    const VoxelLabel current = UnpackLabel(packed);
    if (!IncomingLabelWins(current, incoming)) continue;
    acc.setValue(c, PackLabel(incoming));
    grids_->dirty_leaves.insert(LeafKey(c & ~(kLeafDim - 1)));  // viewers' mesh shows classes
    if (active) --labels_->counts.by_provenance[static_cast<int>(current.provenance)];
    ++labels_->counts.by_provenance[static_cast<int>(incoming.provenance)];
    ++applied;
  }
  return applied;
}

std::vector<VoxelLabel> TsdfMap::ReadLabels(std::span<const VoxelKey> keys) const {
  std::vector<VoxelLabel> out(keys.size());
  if (!labels_) return out;
  LabelGrid::ConstUnsafeAccessor acc(labels_->grid->tree());
  for (size_t i = 0; i < keys.size(); ++i) out[i] = UnpackLabel(acc.getValue(ToCoord(keys[i])));
  return out;
}

std::vector<VoxelLabel> TsdfMap::LabelsAtPoints(std::span<const Eigen::Vector3f> points_W) const {
  std::vector<VoxelLabel> out(points_W.size());
  if (!labels_) return out;
  const float voxel = static_cast<float>(options_.voxel_size_m);
  const float inv_voxel = 1.0f / voxel;
  LabelGrid::ConstUnsafeAccessor acc(labels_->grid->tree());
  for (size_t i = 0; i < points_W.size(); ++i) {
    const Eigen::Vector3f& p = points_W[i];
    if (!p.allFinite()) continue;
    const openvdb::Coord n = NearestCoord(p, inv_voxel);
    int32_t packed = acc.getValue(n);
    if (packed != 0) {
      out[i] = UnpackLabel(packed);
      continue;
    }
    float best = std::numeric_limits<float>::infinity();
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const openvdb::Coord c = n.offsetBy(dx, dy, dz);
          packed = acc.getValue(c);
          if (packed == 0) continue;
          const float d2 = (Eigen::Vector3f(c.x(), c.y(), c.z()) * voxel - p).squaredNorm();
          if (d2 < best) {
            best = d2;
            out[i] = UnpackLabel(packed);
          }
        }
      }
    }
  }
  return out;
}

size_t TsdfMap::ClearLabels(Provenance provenance) {
  if (!labels_) return 0;
  size_t cleared = 0;
  for (auto it = labels_->grid->beginValueOn(); it; ++it) {
    if (UnpackLabel(*it).provenance != provenance) continue;
    it.setValue(0);
    it.setValueOff();
    ++cleared;
  }
  labels_->counts.by_provenance[static_cast<int>(provenance)] -= cleared;
  // Blocks on disk lose theirs when they come back.
  for (auto& [key, block] : grids_->pages.paged) {
    const int p = static_cast<int>(provenance);
    labels_->counts.by_provenance[p] -= block.labels_by_provenance[p];
    cleared += block.labels_by_provenance[p];
    block.labels_by_provenance[p] = 0;
    block.cleared_provenances = static_cast<uint8_t>(block.cleared_provenances | (1 << p));
  }
  return cleared;
}

LabelCounts TsdfMap::CountLabels() const { return labels_ ? labels_->counts : LabelCounts{}; }

GridMemory TsdfMap::LabelMemory() const {
  return labels_ ? GridMemoryOf(*labels_->grid) : GridMemory{};
}

}  // namespace paintbrush::map
