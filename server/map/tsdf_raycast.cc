// TsdfMap::Raycast: renders the zero crossing of the TSDF from a camera pose.
//
// Two passes. (1) The map's nodes are culled against the view frustum and each leaf's box is
// projected into a grid of 8x8-pixel tiles, giving every tile the depth interval in which it can
// meet a leaf; rays start at their tile's nearest leaf, so empty space in front costs nothing.
// (2) Each ray marches in index space: through space without a leaf it jumps to the leaf's exit,
// in the band it steps by the stored distance, and the positive-to-negative crossing is placed by
// trilinear interpolation (two secant steps). Normals come from the depth image, colour from the
// nearest voxel.
#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map {
namespace {

constexpr int kTile = 8;
using Node1 = TsdfGrid::TreeType::RootNodeType::ChildNodeType::ChildNodeType;

struct TileBounds {
  int tiles_x = 0, tiles_y = 0;
  std::vector<float> near, far;  // depth interval per tile; near > far means no leaf
};

// Depth interval per tile from the boxes of the leaves in view.
class TileBoundsBuilder {
 public:
  TileBoundsBuilder(const PinholeCamera& cam, const Eigen::Isometry3f& T_C_W, float voxel,
                    float near_clip, float far_clip)
      : cam_(cam), T_C_W_(T_C_W), voxel_(voxel), near_clip_(near_clip), far_clip_(far_clip) {
    bounds_.tiles_x = (cam.width + kTile - 1) / kTile;
    bounds_.tiles_y = (cam.height + kTile - 1) / kTile;
    const size_t n = static_cast<size_t>(bounds_.tiles_x) * bounds_.tiles_y;
    bounds_.near.assign(n, std::numeric_limits<float>::max());
    bounds_.far.assign(n, 0.0f);
  }

  // The box [lo, hi] in world metres projects where? False when it is certainly out of view.
  bool AddBox(const Eigen::Vector3f& lo, const Eigen::Vector3f& hi, bool record) {
    float zmin = std::numeric_limits<float>::max(), zmax = -zmin;
    float umin = zmin, umax = -zmin, vmin = zmin, vmax = -zmin;
    bool behind = false;
    for (int c = 0; c < 8; ++c) {
      const Eigen::Vector3f p_W(c & 1 ? hi.x() : lo.x(), c & 2 ? hi.y() : lo.y(),
                                c & 4 ? hi.z() : lo.z());
      const Eigen::Vector3f p = T_C_W_ * p_W;
      zmin = std::min(zmin, p.z());
      zmax = std::max(zmax, p.z());
      if (p.z() < near_clip_) {
        behind = true;
        continue;
      }
      const float u = cam_.fx * p.x() / p.z() + cam_.cx, v = cam_.fy * p.y() / p.z() + cam_.cy;
      umin = std::min(umin, u), umax = std::max(umax, u);
      vmin = std::min(vmin, v), vmax = std::max(vmax, v);
    }
    if (zmax < near_clip_ || zmin > far_clip_) return false;
    if (behind) {
      // Part of the box is behind the camera: its image is unbounded, take the whole image.
      umin = vmin = 0;
      umax = cam_.width, vmax = cam_.height;
    }
    if (umax < 0 || vmax < 0 || umin >= cam_.width || vmin >= cam_.height) return false;
    if (!record) return true;
    const int tx0 = std::max(0, static_cast<int>(umin) / kTile);
    const int ty0 = std::max(0, static_cast<int>(vmin) / kTile);
    const int tx1 = std::min(bounds_.tiles_x - 1, static_cast<int>(umax) / kTile);
    const int ty1 = std::min(bounds_.tiles_y - 1, static_cast<int>(vmax) / kTile);
    const float znear = std::max(zmin, near_clip_), zfar = std::min(zmax, far_clip_);
    for (int ty = ty0; ty <= ty1; ++ty) {
      for (int tx = tx0; tx <= tx1; ++tx) {
        const size_t i = static_cast<size_t>(ty) * bounds_.tiles_x + tx;
        bounds_.near[i] = std::min(bounds_.near[i], znear);
        bounds_.far[i] = std::max(bounds_.far[i], zfar);
      }
    }
    return true;
  }

  // Voxel index box [min - 0.5, max + 0.5] in metres.
  void AddIndexBox(const openvdb::CoordBBox& box, bool record, bool* visible) {
    const Eigen::Vector3f lo =
        (Eigen::Vector3f(box.min().x(), box.min().y(), box.min().z()).array() - 0.5f) * voxel_;
    const Eigen::Vector3f hi =
        (Eigen::Vector3f(box.max().x(), box.max().y(), box.max().z()).array() + 0.5f) * voxel_;
    *visible = AddBox(lo, hi, record);
  }

  TileBounds Take() { return std::move(bounds_); }

 private:
  const PinholeCamera& cam_;
  const Eigen::Isometry3f T_C_W_;
  const float voxel_, near_clip_, far_clip_;
  TileBounds bounds_;
};

TileBounds ComputeTileBounds(const TsdfGrid& grid,
                             const std::unordered_map<uint64_t, uint8_t>& surface_bricks,
                             const PinholeCamera& cam,
                             const Eigen::Isometry3f& T_C_W, float voxel, float near_clip,
                             float far_clip) {
  TileBoundsBuilder builder(cam, T_C_W, voxel, near_clip, far_clip);
  const auto& root = grid.tree().root();
  for (auto it2 = root.cbeginChildOn(); it2; ++it2) {
    bool visible = false;
    builder.AddIndexBox(it2->getNodeBoundingBox(), false, &visible);
    if (!visible) continue;
    for (auto it1 = it2->cbeginChildOn(); it1; ++it1) {
      builder.AddIndexBox(it1->getNodeBoundingBox(), false, &visible);
      if (!visible) continue;
      for (auto leaf = it1->cbeginChildOn(); leaf; ++leaf) {
        const auto found = surface_bricks.find(LeafKey(leaf->origin()));
        if (found == surface_bricks.end()) continue;
        for (int bit = 0; bit < 8; ++bit) {
          if (!(found->second & (1 << bit))) continue;
          const openvdb::Coord lo = leaf->origin().offsetBy(
              (bit >> 2 & 1) * kBrickDim, (bit >> 1 & 1) * kBrickDim, (bit & 1) * kBrickDim);
          builder.AddIndexBox(openvdb::CoordBBox(lo, lo.offsetBy(kBrickDim - 1)), true, &visible);
        }
      }
    }
  }
  return builder.Take();
}

inline int Offset(int x, int y, int z) { return ((x & 7) << 6) | ((y & 7) << 3) | (z & 7); }

// Trilinear TSDF at an index-space point; false when a corner is unobserved.
inline bool Trilinear(const TsdfGrid::ConstAccessor& acc, const Eigen::Vector3f& p, float* out) {
  const float bx = std::floor(p.x()), by = std::floor(p.y()), bz = std::floor(p.z());
  const float fx = p.x() - bx, fy = p.y() - by, fz = p.z() - bz;
  const int x = static_cast<int>(bx), y = static_cast<int>(by), z = static_cast<int>(bz);
  float v[8];
  if ((x & 7) != 7 && (y & 7) != 7 && (z & 7) != 7) {
    // All eight corners in one leaf: read its buffer directly.
    const TsdfLeaf* leaf = acc.probeConstLeaf(openvdb::Coord(x, y, z));
    if (leaf == nullptr) return false;
    // The value mask holds 64 bits per x-slab (bit y*8 + z): test the 2x2 corners of both slabs.
    const auto& mask = leaf->getValueMask();
    const int shift = ((y & 7) << 3) | (z & 7);
    constexpr uint64_t kCorners = 0x303;  // (y, z), (y, z+1), (y+1, z), (y+1, z+1)
    if (((mask.getWord<uint64_t>(x & 7) >> shift) & kCorners) != kCorners ||
        ((mask.getWord<uint64_t>((x & 7) + 1) >> shift) & kCorners) != kCorners) {
      return false;
    }
    const float* data = leaf->buffer().data();
    const int o = Offset(x, y, z);
    v[0] = data[o], v[1] = data[o + 64], v[2] = data[o + 8], v[3] = data[o + 72];
    v[4] = data[o + 1], v[5] = data[o + 65], v[6] = data[o + 9], v[7] = data[o + 73];
  } else {
    for (int c = 0; c < 8; ++c) {
      if (!acc.probeValue(openvdb::Coord(x + (c & 1), y + ((c >> 1) & 1), z + ((c >> 2) & 1)),
                          v[c])) {
        return false;
      }
    }
  }
  const float x00 = v[0] + fx * (v[1] - v[0]), x10 = v[2] + fx * (v[3] - v[2]);
  const float x01 = v[4] + fx * (v[5] - v[4]), x11 = v[6] + fx * (v[7] - v[6]);
  const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
  *out = y0 + fz * (y1 - y0);
  return true;
}

}  // namespace

RenderedView TsdfMap::Raycast(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C_d,
                              const RaycastOptions& options) const {
  RenderedView view;
  view.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  view.shaded_bgr = cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(0, 0, 0));
  const float voxel = static_cast<float>(options_.voxel_size_m);
  const float inv_voxel = 1.0f / voxel;
  const float trunc = static_cast<float>(options_.truncation_m());
  const float near_clip = static_cast<float>(std::max(0.01, options_.min_depth_m * 0.5));
  const float far_clip = static_cast<float>(options.max_range_m);
  const float min_weight = static_cast<float>(options.min_weight);
  const Eigen::Isometry3f T_W_C = T_W_C_d.cast<float>();
  const TileBounds tiles =
      ComputeTileBounds(*grids_->tsdf, grids_->surface_bricks, cam, T_W_C.inverse(), voxel, near_clip, far_clip);

  const float fx = static_cast<float>(cam.fx), fy = static_cast<float>(cam.fy);
  const float cx = static_cast<float>(cam.cx), cy = static_cast<float>(cam.cy);
  const Eigen::Matrix3f R_W_C = T_W_C.linear();
  const Eigen::Vector3f origin_i = T_W_C.translation() * inv_voxel;
  // Rays are parametrised by depth t along the optical axis: point = origin + t * dir.
  grids_->arena->execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, cam.height, 4),
                      [&](const tbb::blocked_range<int>& rows) {
      TsdfGrid::ConstAccessor acc = grids_->tsdf->getConstAccessor();
      WeightGrid::ConstAccessor weight_acc = grids_->weight->getConstAccessor();
      for (int v = rows.begin(); v != rows.end(); ++v) {
        float* depth_row = view.depth_m.ptr<float>(v);
        for (int u = 0; u < cam.width; ++u) {
          const size_t tile = static_cast<size_t>(v / kTile) * tiles.tiles_x + u / kTile;
          if (tiles.near[tile] > tiles.far[tile]) continue;
          const Eigen::Vector3f dir_C((u - cx) / fx, (v - cy) / fy, 1.0f);
          const float metres_per_t = dir_C.norm();
          const Eigen::Vector3f dir_i = R_W_C * dir_C * inv_voxel;  // index units per unit t
          const float t_per_metre = 1.0f / metres_per_t;
          const float t_per_voxel = voxel * t_per_metre;
          float t = std::max(near_clip, tiles.near[tile] - t_per_voxel);
          const float t_end = std::min(far_clip, tiles.far[tile] + t_per_voxel);
          float prev_t = -1.0f;  // last sample in front of the surface (observed, sdf > 0)
          float prev_sdf = 0.0f;
          float hit_t = 0.0f;
          openvdb::Coord cached_origin(std::numeric_limits<int>::max());
          const TsdfLeaf* leaf = nullptr;
          const float* leaf_data = nullptr;
          while (t < t_end) {
            const Eigen::Vector3f p = origin_i + t * dir_i;
            const openvdb::Coord ijk(static_cast<int>(std::floor(p.x() + 0.5f)),
                                     static_cast<int>(std::floor(p.y() + 0.5f)),
                                     static_cast<int>(std::floor(p.z() + 0.5f)));
            const openvdb::Coord origin(ijk.x() & ~7, ijk.y() & ~7, ijk.z() & ~7);
            if (origin != cached_origin) {
              cached_origin = origin;
              leaf = acc.probeConstLeaf(ijk);
              leaf_data = leaf != nullptr ? leaf->buffer().data() : nullptr;
            }
            if (leaf == nullptr) {
              // No leaf: jump to where the ray leaves this leaf-sized cell.
              float t_exit = std::numeric_limits<float>::max();
              for (int a = 0; a < 3; ++a) {
                if (std::abs(dir_i[a]) < 1e-9f) continue;
                const float lo = static_cast<float>(ijk[a] & ~7) - 0.5f;
                const float bound = dir_i[a] > 0 ? lo + kLeafDim : lo;
                t_exit = std::min(t_exit, (bound - p[a]) / dir_i[a]);
              }
              t += std::max(t_exit, 0.0f) + 0.01f * t_per_voxel;
              prev_t = -1.0f;
              continue;
            }
            const int offset = Offset(ijk.x(), ijk.y(), ijk.z());
            if (!leaf->isValueOn(offset)) {
              t += t_per_voxel;
              prev_t = -1.0f;
              continue;
            }
            const float sdf = leaf_data[offset];
            if (sdf > 0.0f) {
              prev_t = t;
              prev_sdf = sdf;
              t += std::max(0.9f * std::min(sdf, trunc), 0.5f * voxel) * t_per_metre;
              continue;
            }
            if (prev_t < 0.0f) {  // entered the inside without seeing the front: a back face
              t += t_per_voxel;
              continue;
            }
            // Bracketed: refine by false position inside [prev_t, t] on trilinear values
            // (the nearest voxel's value where a trilinear neighbourhood is incomplete).
            const auto sample = [&](float at, float fallback) {
              float f;
              return Trilinear(acc, origin_i + at * dir_i, &f) ? f : fallback;
            };
            float t0 = prev_t, t1 = t;
            float f0 = sample(t0, prev_sdf), f1 = sample(t1, sdf);
            // Nearest-voxel signs can disagree with the interpolated field by up to half a voxel:
            // widen the bracket until its interpolated ends straddle zero.
            for (int k = 0; k < 4 && f0 <= 0.0f; ++k) t0 -= 0.5f * t_per_voxel, f0 = sample(t0, 1.0f);
            for (int k = 0; k < 4 && f1 >= 0.0f; ++k) t1 += 0.5f * t_per_voxel, f1 = sample(t1, -1.0f);
            // Illinois variant: the TSDF is clamped at the truncation, so plain false position
            // would creep toward the crossing from one side.
            float tm = t1;
            int side = 0;
            for (int iter = 0; iter < 5 && f0 > 0.0f && f1 < 0.0f; ++iter) {
              tm = t0 + (t1 - t0) * f0 / (f0 - f1);
              const float fm = sample(tm, 0.0f);
              if (std::abs(fm) < 1e-4f) break;  // within 0.1 mm
              if (fm > 0.0f) {
                t0 = tm, f0 = fm;
                if (side == 1) f1 *= 0.5f;
                side = 1;
              } else {
                t1 = tm, f1 = fm;
                if (side == -1) f0 *= 0.5f;
                side = -1;
              }
            }
            if (min_weight > 1.0f && weight_acc.getValue(ijk) < min_weight) break;
            hit_t = tm;
            break;
          }
          depth_row[u] = hit_t;
        }
      }
    });
  });

  // Shading: normals from the depth image, colour from the nearest voxel.
  size_t hits = 0;
  std::vector<size_t> row_hits(cam.height, 0);
  grids_->arena->execute([&] {
    tbb::parallel_for(tbb::blocked_range<int>(0, cam.height, 8),
                      [&](const tbb::blocked_range<int>& rows) {
      ColourGrid::ConstAccessor colour_acc = grids_->colour->getConstAccessor();
      for (int v = rows.begin(); v != rows.end(); ++v) {
        const float* d = view.depth_m.ptr<float>(v);
        cv::Vec3b* out = view.shaded_bgr.ptr<cv::Vec3b>(v);
        for (int u = 0; u < cam.width; ++u) {
          if (d[u] <= 0.0f) continue;
          ++row_hits[v];
          const Eigen::Vector3f p(((u - cx) / fx) * d[u], ((v - cy) / fy) * d[u], d[u]);
          const auto point = [&](int uu, int vv) -> Eigen::Vector3f {
            const float z = view.depth_m.ptr<float>(vv)[uu];
            return {((uu - cx) / fx) * z, ((vv - cy) / fy) * z, z};
          };
          // Neighbours on the same surface (within a voxel or two of depth) give the tangents.
          const auto neighbour = [&](int du, int dv, Eigen::Vector3f* q) {
            for (int s : {1, -1}) {
              const int uu = u + s * du, vv = v + s * dv;
              if (uu < 0 || vv < 0 || uu >= cam.width || vv >= cam.height) continue;
              const float z = view.depth_m.ptr<float>(vv)[uu];
              if (z > 0.0f && std::abs(z - d[u]) < 2.0f * voxel + 0.02f * d[u]) {
                *q = (point(uu, vv) - p) * static_cast<float>(s);
                return true;
              }
            }
            return false;
          };
          Eigen::Vector3f tu, tv;
          float shade = 0.6f;
          if (neighbour(1, 0, &tu) && neighbour(0, 1, &tv)) {
            const Eigen::Vector3f n = tu.cross(tv).normalized();
            shade = 0.25f + 0.75f * std::abs(n.dot(p.normalized()));
          }
          const Eigen::Vector3f p_W = T_W_C * p * inv_voxel;
          int32_t packed;
          Eigen::Vector3f bgr(170, 170, 170);
          if (colour_acc.probeValue(openvdb::Coord(static_cast<int>(std::floor(p_W.x() + 0.5f)),
                                                   static_cast<int>(std::floor(p_W.y() + 0.5f)),
                                                   static_cast<int>(std::floor(p_W.z() + 0.5f))),
                                    packed)) {
            bgr = Eigen::Vector3f(UnpackB(packed), UnpackG(packed), UnpackR(packed));
          }
          for (int c = 0; c < 3; ++c) {
            out[u][c] = static_cast<uint8_t>(std::min(255.0f, bgr[c] * shade + 0.5f));
          }
        }
      }
    });
  });
  for (size_t h : row_hits) hits += h;
  view.hit_fraction = static_cast<double>(hits) / (static_cast<double>(cam.width) * cam.height);
  return view;
}

}  // namespace paintbrush::map
