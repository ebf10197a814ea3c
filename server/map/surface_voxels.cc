// Surface voxels (centre, normal from the TSDF gradient, colour) for the whole map, a view's
// frustum or a stroke's radius, and fused colours at arbitrary points: what semantic features and
// the CRF read off the map.
#include <algorithm>
#include <cmath>
#include <unordered_set>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

VoxelKey ToKey(const openvdb::Coord& c) { return {c.x(), c.y(), c.z()}; }
// The voxel nearest p_W (the map's voxels are cell-centred: centre = index × voxel size).
openvdb::Coord NearestCoord(const Eigen::Vector3f& p_W, float inv_voxel) {
  return openvdb::Coord(static_cast<int>(std::floor(p_W.x() * inv_voxel + 0.5f)),
                        static_cast<int>(std::floor(p_W.y() * inv_voxel + 0.5f)),
                        static_cast<int>(std::floor(p_W.z() * inv_voxel + 0.5f)));
}

// Reads the three grids around one voxel; one per thread.
class SurfaceProbe {
 public:
  SurfaceProbe(const TsdfGrid& tsdf, const WeightGrid& weight, const ColourGrid& colour,
               float voxel)
      : tsdf_(tsdf.tree()), weight_(weight.tree()), colour_(colour.tree()), voxel_(voxel) {}

  // Fills `out` if the voxel at c is a surface voxel (see SurfaceVoxel).
  bool Make(const openvdb::Coord& c, SurfaceVoxel* out) {
    float sdf;
    if (!tsdf_.probeValue(c, sdf) || !(std::abs(sdf) < 0.5f * voxel_)) return false;
    if (weight_.getValue(c) < 1.0f) return false;
    return MakeKnownSurface(c, out);
  }
  // As Make, without the band and weight test (the caller did it from the leaf's buffers).
  bool MakeKnownSurface(const openvdb::Coord& c, SurfaceVoxel* out) {
    Eigen::Vector3f gradient;
    for (int axis = 0; axis < 3; ++axis) {
      openvdb::Coord lo = c, hi = c;
      lo[axis] -= 1;
      hi[axis] += 1;
      float s_lo, s_hi, s_c;
      const bool has_lo = tsdf_.probeValue(lo, s_lo);
      const bool has_hi = tsdf_.probeValue(hi, s_hi);
      if (has_lo && has_hi) {
        gradient[axis] = 0.5f * (s_hi - s_lo);
      } else {
        tsdf_.probeValue(c, s_c);
        if (has_hi) {
          gradient[axis] = s_hi - s_c;
        } else if (has_lo) {
          gradient[axis] = s_c - s_lo;
        } else {
          return false;
        }
      }
    }
    const float norm = gradient.norm();
    if (!(norm > 1e-6f)) return false;
    out->key = ToKey(c);
    out->centre_W = Eigen::Vector3f(c.x(), c.y(), c.z()) * voxel_;
    out->normal_W = gradient / norm;
    int32_t packed = 0;
    if (colour_.probeValue(c, packed)) {
      out->rgb = Eigen::Vector3f(UnpackR(packed), UnpackG(packed), UnpackB(packed)) / 255.0f;
    } else {
      out->rgb = Eigen::Vector3f::Zero();
    }
    return true;
  }

 private:
  TsdfGrid::ConstUnsafeAccessor tsdf_;
  WeightGrid::ConstUnsafeAccessor weight_;
  ColourGrid::ConstUnsafeAccessor colour_;
  const float voxel_;
};

// The frustum test of ViewFrustum, with the pose inverted once.
class FrustumTest {
 public:
  explicit FrustumTest(const ViewFrustum& f) : f_(f), T_C_W_(f.T_W_C.inverse().cast<float>()) {}
  bool Sees(const Eigen::Vector3f& p_W) const {
    const Eigen::Vector3f p_C = T_C_W_ * p_W;
    const float z = p_C.z();
    if (!(z >= f_.min_depth_m && z <= f_.max_depth_m)) return false;
    const PinholeCamera& cam = f_.camera;
    const int u = static_cast<int>(std::floor(cam.fx * p_C.x() / z + cam.cx + 0.5));
    const int v = static_cast<int>(std::floor(cam.fy * p_C.y() / z + cam.cy + 0.5));
    if (u < 0 || v < 0 || u >= cam.width || v >= cam.height) return false;
    if (f_.depth_m.empty()) return true;
    const float d = f_.depth_m.ptr<float>(v)[u];
    // A pixel where the depth image has no surface hides nothing.
    return !(d > 0) || std::abs(d - z) <= f_.depth_tolerance_m;
  }
  // False when no voxel centre of the leaf at `origin` can pass Sees(): all eight corners of the
  // box of its centres are nearer than min depth, or farther than max depth, or (all in front)
  // project beyond one side of the image. The box's image is the hull of its corners' images.
  bool MaySeeLeaf(const openvdb::Coord& origin, float voxel) const {
    const PinholeCamera& cam = f_.camera;
    int nearer = 0, farther = 0, left = 0, right = 0, above = 0, below = 0;
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3f p_W(
          static_cast<float>(origin.x() + ((corner & 1) ? kLeafDim - 1 : 0)) * voxel,
          static_cast<float>(origin.y() + ((corner & 2) ? kLeafDim - 1 : 0)) * voxel,
          static_cast<float>(origin.z() + ((corner & 4) ? kLeafDim - 1 : 0)) * voxel);
      const Eigen::Vector3f p_C = T_C_W_ * p_W;
      const float z = p_C.z();
      nearer += z < f_.min_depth_m;
      farther += z > f_.max_depth_m;
      if (z < f_.min_depth_m) continue;
      const double u = cam.fx * p_C.x() / z + cam.cx, v = cam.fy * p_C.y() / z + cam.cy;
      left += u < -0.5;
      right += u >= cam.width - 0.5;
      above += v < -0.5;
      below += v >= cam.height - 0.5;
    }
    if (nearer == 8 || farther == 8) return false;
    if (nearer > 0) return true;  // the box crosses the near plane: its image is unbounded
    return left < 8 && right < 8 && above < 8 && below < 8;
  }

 private:
  const ViewFrustum& f_;
  const Eigen::Isometry3f T_C_W_;
};

// The fused colour at p_W (see TsdfMap::ColoursAt); false where there is none.
bool LookupColour(ColourGrid::ConstUnsafeAccessor& acc, const Eigen::Vector3f& p_W, float inv_voxel,
                  bool trilinear, Eigen::Vector3f* rgb) {
  int32_t packed;
  if (!trilinear) {
    if (!acc.probeValue(NearestCoord(p_W, inv_voxel), packed)) return false;
    *rgb = Eigen::Vector3f(UnpackR(packed), UnpackG(packed), UnpackB(packed)) / 255.0f;
    return true;
  }
  const Eigen::Vector3f p = p_W * inv_voxel;
  const Eigen::Vector3f base = p.array().floor();
  const Eigen::Vector3f f = p - base;
  const openvdb::Coord b(static_cast<int>(base.x()), static_cast<int>(base.y()),
                         static_cast<int>(base.z()));
  Eigen::Vector3f sum = Eigen::Vector3f::Zero();
  float weight_sum = 0;
  for (int corner = 0; corner < 8; ++corner) {
    const int dx = corner & 1, dy = (corner >> 1) & 1, dz = (corner >> 2) & 1;
    if (!acc.probeValue(b.offsetBy(dx, dy, dz), packed)) continue;
    const float w = (dx ? f.x() : 1 - f.x()) * (dy ? f.y() : 1 - f.y()) * (dz ? f.z() : 1 - f.z());
    sum += w * Eigen::Vector3f(UnpackR(packed), UnpackG(packed), UnpackB(packed));
    weight_sum += w;
  }
  if (!(weight_sum > 1e-4f)) return false;
  *rgb = sum / (255.0f * weight_sum);
  return true;
}
}  // namespace

std::vector<SurfaceVoxel> TsdfMap::SurfaceVoxels(size_t max_count,
                                                 const std::optional<ViewFrustum>& frustum) const {
  std::vector<uint64_t> leaf_keys;
  leaf_keys.reserve(grids_->surface_bricks.size());
  for (const auto& [key, bricks] : grids_->surface_bricks) leaf_keys.push_back(key);
  std::sort(leaf_keys.begin(), leaf_keys.end());  // a deterministic order
  const float voxel = static_cast<float>(options_.voxel_size_m);
  const float band = 0.5f * voxel;
  std::optional<FrustumTest> test;
  if (frustum) test.emplace(*frustum);
  // Leaves whose box of voxel centres is outside the frustum's depth range or image are skipped
  // whole.
  std::vector<std::vector<SurfaceVoxel>> per_leaf(leaf_keys.size());
  grids_->arena->execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, leaf_keys.size(), 16),
                      [&](const tbb::blocked_range<size_t>& range) {
                        SurfaceProbe probe(*grids_->tsdf, *grids_->weight, *grids_->colour, voxel);
                        TsdfGrid::ConstUnsafeAccessor tsdf_acc(grids_->tsdf->tree());
                        WeightGrid::ConstUnsafeAccessor weight_acc(grids_->weight->tree());
                        for (size_t i = range.begin(); i != range.end(); ++i) {
                          const openvdb::Coord origin = LeafOriginFromKey(leaf_keys[i]);
                          if (test && !test->MaySeeLeaf(origin, voxel)) continue;
                          const TsdfLeaf* tsdf_leaf = tsdf_acc.probeConstLeaf(origin);
                          const WeightLeaf* weight_leaf = weight_acc.probeConstLeaf(origin);
                          if (tsdf_leaf == nullptr || weight_leaf == nullptr) continue;
                          const WeightValue* weights = weight_leaf->buffer().data();
                          for (auto it = tsdf_leaf->cbeginValueOn(); it; ++it) {
                            if (!(std::abs(*it) < band) || weights[it.pos()] < 1.0f) continue;
                            const openvdb::Coord c = it.getCoord();
                            if (test && !test->Sees(Eigen::Vector3f(c.x(), c.y(), c.z()) * voxel))
                              continue;
                            SurfaceVoxel sv;
                            if (probe.MakeKnownSurface(c, &sv)) per_leaf[i].push_back(sv);
                          }
                        }
                      });
  });
  size_t total = 0;
  for (const auto& v : per_leaf) total += v.size();
  std::vector<SurfaceVoxel> all;
  all.reserve(total);
  for (auto& v : per_leaf) all.insert(all.end(), v.begin(), v.end());
  if (all.size() <= max_count) return all;
  std::vector<SurfaceVoxel> subset;
  subset.reserve(max_count);
  for (size_t i = 0; i < max_count; ++i) subset.push_back(all[i * all.size() / max_count]);
  return subset;
}

std::vector<SurfaceVoxel> TsdfMap::SurfaceVoxelsNear(std::span<const Eigen::Vector3f> points_W,
                                                     float radius_m) const {
  const float voxel = static_cast<float>(options_.voxel_size_m);
  SurfaceProbe probe(*grids_->tsdf, *grids_->weight, *grids_->colour, voxel);
  std::unordered_set<VoxelKey, VoxelKeyHash> visited;
  std::vector<SurfaceVoxel> out;
  const float r2 = radius_m * radius_m;
  for (const Eigen::Vector3f& p : points_W) {
    if (!p.allFinite()) continue;
    const Eigen::Vector3i lo = ((p.array() - radius_m) / voxel).ceil().cast<int>();
    const Eigen::Vector3i hi = ((p.array() + radius_m) / voxel).floor().cast<int>();
    for (int x = lo.x(); x <= hi.x(); ++x) {
      for (int y = lo.y(); y <= hi.y(); ++y) {
        for (int z = lo.z(); z <= hi.z(); ++z) {
          if ((Eigen::Vector3f(x, y, z) * voxel - p).squaredNorm() > r2) continue;
          const VoxelKey key{x, y, z};
          if (!visited.insert(key).second) continue;
          SurfaceVoxel sv;
          if (probe.Make(openvdb::Coord(x, y, z), &sv)) out.push_back(sv);
        }
      }
    }
  }
  std::sort(out.begin(), out.end(),
            [](const SurfaceVoxel& a, const SurfaceVoxel& b) { return a.key < b.key; });
  return out;
}

void TsdfMap::ColoursAt(std::span<const Eigen::Vector3f> points_W, bool trilinear,
                        Eigen::Vector3f* rgb, bool* found) const {
  // An unregistered accessor per call: no shared state between threads, no registration cost.
  ColourGrid::ConstUnsafeAccessor acc(grids_->colour->tree());
  const float inv_voxel = 1.0f / static_cast<float>(options_.voxel_size_m);
  for (size_t i = 0; i < points_W.size(); ++i) {
    found[i] = LookupColour(acc, points_W[i], inv_voxel, trilinear, &rgb[i]);
  }
}

void TsdfMap::PackedColoursAt(std::span<const Eigen::Vector3f> points_W, int32_t* packed,
                              bool* found) const {
  ColourGrid::ConstUnsafeAccessor acc(grids_->colour->tree());
  const float inv_voxel = 1.0f / static_cast<float>(options_.voxel_size_m);
  for (size_t i = 0; i < points_W.size(); ++i) {
    found[i] = acc.probeValue(NearestCoord(points_W[i], inv_voxel), packed[i]);
  }
}

}  // namespace paintbrush::map
