// Internal to server/map/raycast: the ray march and the placement of a crossing on the trilinear
// field. A ray marches its depth interval (bounds.h) in index space: through space without a leaf
// it jumps to the leaf's exit, in the band it steps by the stored distance, and the first
// positive-to-negative crossing is refined on the trilinear field. Reads OpenVDB leaves, so it is
// included only by the raycaster's one OpenVDB translation unit (task_graph.cc). The definitions
// are here and have internal linkage (an unnamed namespace: this header belongs to that one
// translation unit), so that GCC inlines the hot functions into the march loop and the tile filler
// as it would within one file; with external linkage it keeps more of them out of line.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include <Eigen/Core>

#include "server/map/raycast/ray_frame.h"
#include "server/map/tsdf_map.h"
#include "server/map/vdb_grids.h"

namespace paintbrush::map::raycast {
namespace {  // see the header comment

// Mixes three coordinates into 32 bits whose top bits index a small direct-mapped cache.
inline uint32_t MixCoords(uint32_t x, uint32_t y, uint32_t z) {
  return x * 0x9E3779B1u ^ y * 0x85EBCA77u ^ z * 0xC2B2AE3Du;
}

// Offset of voxel (x, y, z) in its leaf's buffer.
inline int Offset(int x, int y, int z) { return ((x & 7) << 6) | ((y & 7) << 3) | (z & 7); }

// Leaves by voxel coordinate through a small direct-mapped cache in front of the accessor: rays of
// a band revisit the same few hundred leaves, and a hit costs a hash and a compare. Absent leaves
// are cached too. NOT thread safe (one per thread).
class LeafCache {
 public:
  struct Entry {
    uint64_t key = ~0ull;
    const TsdfLeaf* leaf = nullptr;
    const float* data = nullptr;
    // Whether voxel `offset` of this (present) leaf is observed.
    bool IsOn(int offset) const {
      return (leaf->getValueMask().getWord<uint64_t>(offset >> 6) >> (offset & 63)) & 1;
    }
  };

  explicit LeafCache(const TsdfGrid::ConstAccessor& acc) : acc_(acc) {}

  [[gnu::always_inline]] Entry Get(int x, int y, int z) {
    const uint32_t lx = static_cast<uint32_t>(x >> 3), ly = static_cast<uint32_t>(y >> 3),
                   lz = static_cast<uint32_t>(z >> 3);
    const uint64_t key = (static_cast<uint64_t>(lx & 0x1fffff) << 42) |
                         (static_cast<uint64_t>(ly & 0x1fffff) << 21) | (lz & 0x1fffff);
    Entry& e = entries_[MixCoords(lx, ly, lz) >> (32 - kLog2Size)];
    if (e.key != key) {
      e.key = key;
      e.leaf = acc_.probeConstLeaf(openvdb::Coord(x, y, z));
      e.data = e.leaf != nullptr ? e.leaf->buffer().data() : nullptr;
    }
    return e;
  }

 private:
  static constexpr int kLog2Size = 9;
  const TsdfGrid::ConstAccessor& acc_;
  Entry entries_[1 << kLog2Size];
};

// The eight TSDF values of recently sampled trilinear cells, read once and reused by every sample
// in them (the refinement of a crossing alternates between the cells of its bracket ends, and
// the crossings of neighbouring rays lie in the same few cells). NOT thread safe (one per thread).
class TrilinearCells {
 public:
  explicit TrilinearCells(LeafCache& leaves) : leaves_(leaves) {}

  // Share of a sample's trilinear weight that must be observed for it to count.
  static constexpr float kMinObserved = 0.5f;

  // Trilinear TSDF at index-space point p; false when less than kMinObserved of it is observed.
  bool Sample(const Eigen::Vector3f& p, float* out) {
    const float bx = std::floor(p.x()), by = std::floor(p.y()), bz = std::floor(p.z());
    const Cell* cell = CellAt(static_cast<int>(bx), static_cast<int>(by), static_cast<int>(bz));
    if (!cell->ok) return false;
    const float* v = cell->v;
    const float fx = p.x() - bx, fy = p.y() - by, fz = p.z() - bz;
    if (cell->on != 0xff) {
      // Some corners unobserved: interpolate over the observed ones, renormalised, when they
      // carry at least half of the trilinear weight (the unobserved corners' values are 0, and
      // `observed` is the trilinear weight of the observed ones).
      const float weight = Trilinear(cell->observed, fx, fy, fz);
      if (weight < kMinObserved) return false;
      *out = Trilinear(v, fx, fy, fz) / weight;
      return true;
    }
    *out = Trilinear(v, fx, fy, fz);
    return true;
  }

  // Trilinear TSDF and its gradient at p as Sample() interpolates it: over the observed corners,
  // renormalised, where some are not; false when less than min_observed of it is observed.
  bool SampleObservedWithGradient(const Eigen::Vector3f& p, float* out, Eigen::Vector3f* gradient,
                                  float min_observed = kMinObserved) {
    const float bx = std::floor(p.x()), by = std::floor(p.y()), bz = std::floor(p.z());
    const Cell* cell = CellAt(static_cast<int>(bx), static_cast<int>(by), static_cast<int>(bz));
    if (!cell->ok) return false;
    const float* v = cell->v;
    const float fx = p.x() - bx, fy = p.y() - by, fz = p.z() - bz;
    if (cell->on == 0xff) return Full(v, fx, fy, fz, out, gradient);
    // f = S / W with S the trilinear interpolation of the values (0 where unobserved) and W that
    // of the observed corners' weights: grad f = (grad S - f grad W) / W.
    float sum, weight;
    Eigen::Vector3f d_sum, d_weight;
    Full(cell->observed, fx, fy, fz, &weight, &d_weight);
    if (weight < min_observed) return false;
    Full(v, fx, fy, fz, &sum, &d_sum);
    const float inv_weight = 1.0f / weight;
    *out = sum * inv_weight;
    *gradient = (d_sum - *out * d_weight) * inv_weight;
    return true;
  }

  uint64_t samples() const { return samples_; }
  uint64_t fetches() const { return fetches_; }

 private:
  // Trilinear interpolation of corner values v at fractions (fx, fy, fz).
  static float Trilinear(const float* v, float fx, float fy, float fz) {
    const float x00 = v[0] + fx * (v[1] - v[0]), x10 = v[2] + fx * (v[3] - v[2]);
    const float x01 = v[4] + fx * (v[5] - v[4]), x11 = v[6] + fx * (v[7] - v[6]);
    const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
    return y0 + fz * (y1 - y0);
  }

  // Trilinear interpolation of corner values v and its gradient at fractions (fx, fy, fz).
  static bool Full(const float* v, float fx, float fy, float fz, float* out,
                   Eigen::Vector3f* gradient) {
    const float dx00 = v[1] - v[0], dx10 = v[3] - v[2], dx01 = v[5] - v[4], dx11 = v[7] - v[6];
    const float x00 = v[0] + fx * dx00, x10 = v[2] + fx * dx10;
    const float x01 = v[4] + fx * dx01, x11 = v[6] + fx * dx11;
    const float y0 = x00 + fy * (x10 - x00), y1 = x01 + fy * (x11 - x01);
    *out = y0 + fz * (y1 - y0);
    const float gx0 = dx00 + fy * (dx10 - dx00), gx1 = dx01 + fy * (dx11 - dx01);
    (*gradient)[0] = gx0 + fz * (gx1 - gx0);
    (*gradient)[1] = (x10 - x00) + fz * ((x11 - x01) - (x10 - x00));
    (*gradient)[2] = y1 - y0;
    return true;
  }

  struct Cell {
    int x = std::numeric_limits<int>::max(), y = 0, z = 0;
    bool ok = false;
    uint8_t on = 0;  // bit c: corner c observed
    // Corner (x + (c & 1), y + (c >> 1 & 1), z + (c >> 2 & 1)) at c: its TSDF (0 where not
    // observed) and, where some corner is not, whether it is observed (1 or 0).
    float v[8];
    float observed[8];
    bool Is(int cx, int cy, int cz) const { return cx == x && cy == y && cz == z; }
  };

  // The cell with lowest corner (x, y, z), kept or read now.
  const Cell* CellAt(int x, int y, int z) {
    ++samples_;
    // Direct-mapped by the cell's coordinates: neighbouring rays' crossings revisit a few cells.
    Cell* cell = &cells_[MixCoords(x, y, z) >> (32 - kLog2Cells)];
    if (!cell->Is(x, y, z)) {
      cell->x = x, cell->y = y, cell->z = z;
      cell->ok = Fetch(x, y, z, cell->v, &cell->on);
      if (cell->on != 0xff) {
        for (int c = 0; c < 8; ++c) {
          const bool on = (cell->on >> c) & 1;
          cell->observed[c] = on ? 1.0f : 0.0f;
          cell->v[c] = on ? cell->v[c] : 0.0f;
        }
      }
    }
    return cell;
  }

  // The cell's corner values and which are observed; false when none is.
  bool Fetch(int x, int y, int z, float* v, uint8_t* on) {
    ++fetches_;
    const bool cross_x = (x & 7) == 7, cross_y = (y & 7) == 7, cross_z = (z & 7) == 7;
    if (!(cross_x | cross_y | cross_z)) {
      // All eight corners in one leaf: read its buffer directly.
      const LeafCache::Entry e = leaves_.Get(x, y, z);
      if (e.leaf == nullptr) return false;
      // The value mask holds 64 bits per x-slab (bit y*8 + z): the 2x2 corners of both slabs.
      const auto& mask = e.leaf->getValueMask();
      const int shift = ((y & 7) << 3) | (z & 7);
      const uint64_t lo = mask.getWord<uint64_t>(x & 7) >> shift;
      const uint64_t hi = mask.getWord<uint64_t>((x & 7) + 1) >> shift;
      // Corner bits: c = dx | dy << 1 | dz << 2; slab bits 0: (y, z), 1: (y, z+1), 8: (y+1, z), 9.
      *on = static_cast<uint8_t>((lo & 1) | (hi & 1) << 1 | (lo >> 8 & 1) << 2 |
                                 (hi >> 8 & 1) << 3 | (lo >> 1 & 1) << 4 | (hi >> 1 & 1) << 5 |
                                 (lo >> 9 & 1) << 6 | (hi >> 9 & 1) << 7);
      const float* data = e.data;
      const int o = Offset(x, y, z);
      v[0] = data[o], v[1] = data[o + 64], v[2] = data[o + 8], v[3] = data[o + 72];
      v[4] = data[o + 1], v[5] = data[o + 65], v[6] = data[o + 9], v[7] = data[o + 73];
      return *on != 0;
    }
    // The cell straddles leaves: look each distinct leaf up once. Corner c lies in the leaf of
    // corner k, where k keeps the bits of c whose axis crosses a leaf face (k <= c).
    LeafCache::Entry leaf_of[8];
    const int crossing = (cross_x ? 1 : 0) | (cross_y ? 2 : 0) | (cross_z ? 4 : 0);
    *on = 0;
    for (int c = 0; c < 8; ++c) {
      const int cx = x + (c & 1), cy = y + ((c >> 1) & 1), cz = z + ((c >> 2) & 1);
      const int k = c & crossing;
      leaf_of[c] = k == c ? leaves_.Get(cx, cy, cz) : leaf_of[k];
      const int o = Offset(cx, cy, cz);
      if (leaf_of[c].leaf == nullptr || !leaf_of[c].IsOn(o)) continue;
      v[c] = leaf_of[c].data[o];
      *on |= 1 << c;
    }
    return *on != 0;
  }

  LeafCache& leaves_;
  static constexpr int kLog2Cells = 6;
  Cell cells_[1 << kLog2Cells];
  uint64_t samples_ = 0, fetches_ = 0;
};

// Marches rays through the grid and places their crossings. NOT thread safe (one per thread).
class RayCaster {
 public:
  RayCaster(const RayFrame& frame, const TsdfGrid::ConstAccessor& acc,
            const WeightGrid::ConstAccessor& weight_acc)
      : f_(frame), weight_acc_(weight_acc), leaves_(acc), cells_(leaves_) {}

  // Depth of the first front-facing zero crossing on the ray of pixel (u, v) within the depth
  // interval [near, far] of its surface bricks; 0 when there is none. Adds its nearest-voxel
  // samples to work->march_steps.
  float Cast(int u, int v, float near, float far, RaycastWork* work) {
    const Eigen::Vector3f dir_i = f_.Direction(u, v);  // index units per t
    const MarchSpan span = Span(dir_i, near, far);
    MarchState m;
    m.t = span.t_begin;
    uint64_t steps = 0;
    // The count bounds the march, not t: where a step falls below float precision t stops.
    while (m.t < span.t_end && steps < span.max_steps) {
      ++steps;
      const Eigen::Vector3f p = f_.origin_i + m.t * dir_i;
      // The nearest voxel, rounding to nearest in one instruction per axis (ties to even).
      const int ix = static_cast<int>(std::lrint(p.x()));
      const int iy = static_cast<int>(std::lrint(p.y()));
      const int iz = static_cast<int>(std::lrint(p.z()));
      EnterLeafOf(ix, iy, iz, &m);
      if (m.leaf.leaf == nullptr) {
        SkipLeaf(p, dir_i, ix, iy, iz, span, &m);
        continue;
      }
      const int offset = Offset(ix, iy, iz);
      if (!m.leaf.IsOn(offset)) {  // unobserved: a voxel at a time
        m.t += span.t_per_voxel;
        m.prev_t = -1.0f, m.prev_f_known = false;
        continue;
      }
      float f = 0.0f;  // the trilinear value at m.t, when f_known
      bool f_known = false;
      const float sdf = SignedDistance(p, ix, iy, iz, m.leaf.data[offset], &m, &f, &f_known);
      if (sdf > 0.0f) {  // in front: step by the distance
        m.prev_t = m.t;
        m.prev_sdf = sdf;
        m.prev_f = f, m.prev_f_known = f_known;
        m.t += std::min(std::max(sdf * span.step_per_sdf, span.min_step), span.max_step);
        continue;
      }
      if (m.prev_t < 0.0f) {  // entered the inside without seeing the front: a back face
        m.t += span.t_per_voxel;
        continue;
      }
      if (PlaceCrossing(dir_i, ix, iy, iz, f, span, &m)) break;
    }
    work->march_steps += steps;
    return m.hit_t > 0.0f ? m.hit_t : m.doubtful_t;
  }

  // Depth of the crossing of the ray of pixel (u, v) predicted at depth t_pred (within
  // ±half_width of it), or a negative value when there is none there: the caller marches the ray.
  // Newton steps on the trilinear field find it while at least kNewtonMinObserved of it is observed
  // (renormalised over the observed corners where some are not, as everywhere) and the ray enters
  // the surface from the front (the field falls along it); elsewhere the field must change
  // sign from + to − across [t_pred − half_width, t_pred + half_width], which is then refined as
  // by Cast().
  float Predicted(int u, int v, float t_pred, float half_width) {
    const Eigen::Vector3f dir_i = f_.Direction(u, v);
    // Steps are done below kNewtonDoneVoxels voxels: |dt| |dir_i| <= kNewtonDoneVoxels.
    const float done_sq = kNewtonDoneVoxels * kNewtonDoneVoxels / dir_i.squaredNorm();
    float t = t_pred;
    for (int step = 0; step < kNewtonSteps; ++step) {
      float f;
      Eigen::Vector3f gradient;
      if (!cells_.SampleObservedWithGradient(f_.origin_i + t * dir_i, &f, &gradient,
                                             kNewtonMinObserved)) {
        break;
      }
      const float slope = gradient.dot(dir_i);  // metres of TSDF per unit of t
      if (!(slope < 0.0f)) break;
      const float dt = -f / slope;
      t += dt;
      if (!(std::abs(t - t_pred) <= half_width)) break;
      // Newton converges quadratically: after a step this short the rest is about its square over
      // the voxel (0.0025 voxel) on a trilinear field.
      if (dt * dt <= done_sq) return WeightOk(dir_i, t) ? t : -1.0f;
    }
    float f_pred;
    if (!cells_.Sample(f_.origin_i + t_pred * dir_i, &f_pred)) return -1.0f;
    float t0 = t_pred, f0 = f_pred, t1 = t_pred, f1 = f_pred;
    if (f_pred > 0.0f) {
      t1 = t_pred + half_width;
      if (!cells_.Sample(f_.origin_i + t1 * dir_i, &f1) || f1 >= 0.0f) return -1.0f;
    } else {
      t0 = t_pred - half_width;
      if (!cells_.Sample(f_.origin_i + t0 * dir_i, &f0) || f0 <= 0.0f) return -1.0f;
      if (f1 == 0.0f) return WeightOk(dir_i, t1) ? t1 : -1.0f;
    }
    bool straddled;  // it is: f0 > 0 > f1
    const float crossing = Refine(dir_i, 1.0f / dir_i.norm(), t0, f0, t1, f1, &straddled);
    return WeightOk(dir_i, crossing) ? crossing : -1.0f;
  }

  // Whether crossings need more weight than any observed voxel has.
  bool ChecksWeight() const { return f_.min_weight > 1.0f; }

  // Whether the voxel at depth t on the ray of pixel (u, v) has enough weight to count.
  bool WeightOk(int u, int v, float t) const {
    if (!ChecksWeight()) return true;
    return WeightOk(f_.Direction(u, v), t);
  }

  uint64_t samples() const { return cells_.samples(); }
  uint64_t fetches() const { return cells_.fetches(); }

 private:
  static constexpr int kNewtonSteps = 3;
  static constexpr float kNewtonDoneVoxels = 0.05f;  // a Newton step this short ends it
  // Observed share of the trilinear weight a predicted ray's Newton steps need (elsewhere its
  // crossing is bracketed, as a marched ray's is). Stricter than Sample()'s kMinObserved: at that
  // share more predicted rays land over 2 mm from the marched crossing (docs/raycaster.md).
  static constexpr float kNewtonMinObserved = 0.75f;

  // The stretch of one ray to march and its step sizes, in units of t.
  struct MarchSpan {
    float t_per_voxel;  // t per voxel of the ray's length
    float t_begin, t_end;
    // A step in front of the surface: step_per_sdf of the distance, within [min_step, max_step].
    float step_per_sdf, min_step, max_step;
    // Samples the ray may take (see Span()).
    uint64_t max_steps;
  };

  // A sane camera's rays are at most this many times longer than their depth (a field of view
  // of 160 degrees: 1 / cos 80 degrees is 5.76); the edge refuses wider ones
  // (server/admission.h).
  static constexpr float kMaxRayLengthPerDepth = 6.0f;
  // Samples per voxel of a ray's length: every sample but a leaf skip advances at least half a
  // voxel, and a skip leaves a leaf (at most three per eight voxels).
  static constexpr float kMaxStepsPerVoxel = 4.0f;

  // Where the march of one ray stands.
  struct MarchState {
    float t = 0.0f;
    float prev_t = -1.0f;  // last sample in front of the surface (observed, sdf > 0)
    float prev_sdf = 0.0f;
    // The trilinear value Refine() would compute at prev_t, when the march already sampled it.
    float prev_f = 0.0f;
    bool prev_f_known = false;
    // The leaf of the last sample's nearest voxel (origin leaf_x, leaf_y, leaf_z).
    int leaf_x = std::numeric_limits<int>::max(), leaf_y = 0, leaf_z = 0;
    LeafCache::Entry leaf;
    float hit_t = 0.0f;
    // A sign change of the nearest voxels whose interpolated field never straddles zero: taken
    // only if the ray finds no real crossing behind it.
    float doubtful_t = 0.0f;
  };

  // The span of the ray with direction dir_i (index units per t) through depth interval
  // [near, far].
  [[gnu::always_inline]] MarchSpan Span(const Eigen::Vector3f& dir_i, float near, float far) const {
    MarchSpan s;
    // |dir_i| is the ray's length in voxels per unit of t.
    s.t_per_voxel = 1.0f / dir_i.norm();
    const float t_per_metre = s.t_per_voxel / f_.voxel;
    s.t_begin = std::max(f_.near_clip, near - s.t_per_voxel);
    // A sample in the last brick may step beyond it before it sees the far side of a crossing.
    s.t_end = std::min(f_.far_clip, far + s.t_per_voxel + f_.max_step_m * t_per_metre);
    // 0.9 of the distance, at least half a voxel, at most 0.9 of the truncation.
    s.step_per_sdf = 0.9f * t_per_metre;
    s.min_step = 0.5f * f_.voxel * t_per_metre;
    s.max_step = 0.9f * f_.trunc * t_per_metre;
    // The voxels the span crosses, at most those of the longest ray a sane camera casts (also
    // where the span is NaN or infinite).
    const float longest_voxels = kMaxRayLengthPerDepth * f_.far_clip / f_.voxel;
    const float voxels = (s.t_end - s.t_begin) / s.t_per_voxel;
    const float bounded = voxels < longest_voxels ? std::max(voxels, 0.0f) : longest_voxels;
    s.max_steps = static_cast<uint64_t>(kMaxStepsPerVoxel * bounded) + 16;
    return s;
  }

  // Makes m->leaf the leaf of voxel (ix, iy, iz), looked up only when the march enters a new one.
  [[gnu::always_inline]] void EnterLeafOf(int ix, int iy, int iz, MarchState* m) {
    if ((ix & ~7) != m->leaf_x || (iy & ~7) != m->leaf_y || (iz & ~7) != m->leaf_z) {
      m->leaf_x = ix & ~7, m->leaf_y = iy & ~7, m->leaf_z = iz & ~7;
      m->leaf = leaves_.Get(ix, iy, iz);
    }
  }

  // No leaf at sample p (nearest voxel ix, iy, iz): jumps to where the ray leaves this leaf-sized
  // cell.
  [[gnu::always_inline]] static void SkipLeaf(const Eigen::Vector3f& p,
                                              const Eigen::Vector3f& dir_i, int ix, int iy, int iz,
                                              const MarchSpan& span, MarchState* m) {
    float t_exit = kFar;
    const int ijk[3] = {ix, iy, iz};
    for (int a = 0; a < 3; ++a) {
      if (std::abs(dir_i[a]) < 1e-9f) continue;
      const float lo = static_cast<float>(ijk[a] & ~7) - 0.5f;
      const float bound = dir_i[a] > 0 ? lo + kLeafDim : lo;
      t_exit = std::min(t_exit, (bound - p[a]) / dir_i[a]);
    }
    m->t += std::max(t_exit, 0.0f) + 0.01f * span.t_per_voxel;
    m->prev_t = -1.0f, m->prev_f_known = false;
  }

  // The sign rule: the signed distance the march goes by at sample p, whose nearest (observed)
  // voxel (ix, iy, iz) holds `sdf`. Within a voxel of the surface the nearest voxel's sign leads
  // the interpolated field's by up to half a voxel, and can flip alone where the surface ends
  // (edges, silhouettes): there the interpolated field decides, and *f receives it. Where it keeps
  // the ray in front, the march goes on at short steps (which find its crossing if it has one);
  // the first such place is kept as a doubtful hit in case nothing better follows (a surface seen
  // at a grazing angle).
  [[gnu::always_inline]] float SignedDistance(const Eigen::Vector3f& p, int ix, int iy, int iz,
                                              float sdf, MarchState* m, float* f, bool* f_known) {
    if (!(sdf < f_.voxel && m->prev_t >= 0.0f)) return sdf;
    float interpolated;
    *f = cells_.Sample(p, &interpolated) ? interpolated : sdf;
    *f_known = true;
    if (sdf <= 0.0f && *f > 0.0f && m->doubtful_t == 0.0f && Weighty(openvdb::Coord(ix, iy, iz))) {
      m->doubtful_t = m->t;
    }
    return (*f > 0.0f) != (sdf > 0.0f) ? *f : sdf;
  }

  // The nearest voxel (ix, iy, iz) at m->t is inside, the last sample m->prev_t in front: places
  // the crossing between them on the trilinear field (f1, the field at m->t, was sampled by the
  // sign rule). True when the march ends (m->hit_t holds the crossing if its voxel has the weight);
  // false where the interpolated field does not change sign after all (a corner of the field, or
  // too little of it observed): the march goes on as from the inside, with this place kept as a
  // doubtful hit in case nothing better follows (a surface seen at a grazing angle).
  [[gnu::always_inline]] bool PlaceCrossing(const Eigen::Vector3f& dir_i, int ix, int iy, int iz,
                                            float f1, const MarchSpan& span, MarchState* m) {
    const float f0 = m->prev_f_known ? m->prev_f : SampleOr(dir_i, m->prev_t, m->prev_sdf);
    bool straddled;
    const float crossing = Refine(dir_i, span.t_per_voxel, m->prev_t, f0, m->t, f1, &straddled);
    const bool weighty = Weighty(openvdb::Coord(ix, iy, iz));
    if (!straddled) {
      if (m->doubtful_t == 0.0f && weighty) m->doubtful_t = crossing;
      m->prev_t = -1.0f, m->prev_f_known = false;
      m->t += span.t_per_voxel;
      return false;
    }
    if (weighty) m->hit_t = crossing;
    return true;
  }

  // Whether voxel ijk has enough weight for a crossing there to count.
  bool Weighty(const openvdb::Coord& ijk) const {
    return f_.min_weight <= 1.0f || weight_acc_.getValue(ijk) >= f_.min_weight;
  }

  // Whether the voxel nearest depth t on the ray has enough weight to count (as Cast() asks of
  // the voxel where it found the inside).
  bool WeightOk(const Eigen::Vector3f& dir_i, float t) const {
    if (f_.min_weight <= 1.0f) return true;
    const Eigen::Vector3f p = f_.origin_i + t * dir_i;
    return Weighty(openvdb::Coord(static_cast<int>(std::floor(p.x() + 0.5f)),
                                  static_cast<int>(std::floor(p.y() + 0.5f)),
                                  static_cast<int>(std::floor(p.z() + 0.5f))));
  }

  // Trilinear TSDF at depth t on the ray, `fallback` where less than half of the cell is observed.
  float SampleOr(const Eigen::Vector3f& dir_i, float t, float fallback) {
    float f;
    return cells_.Sample(f_.origin_i + t * dir_i, &f) ? f : fallback;
  }

  // The crossing bracketed by nearest-voxel samples sdf(t0) > 0 >= sdf(t1), placed on the
  // trilinear field; f0, f1 are its values at t0, t1 (SampleOr() with the nearest-voxel values as
  // fallback). Newton steps where a step stays in the bracket (on the renormalised field where
  // a cell is partly observed, as at most crossings a march ends on), else false position.
  // *straddled is false (and the result the bracket's widened far end) when the interpolated ends
  // never straddle zero. Out of line so that the march loop keeps its registers.
  [[gnu::noinline]] float Refine(const Eigen::Vector3f& dir_i, float t_per_voxel, float t0,
                                 float f0, float t1, float f1, bool* straddled) {
    const auto sample = [&](float at, float fallback) { return SampleOr(dir_i, at, fallback); };
    // Nearest-voxel signs can disagree with the interpolated field by up to half a voxel: widen
    // the bracket until its interpolated ends straddle zero.
    for (int k = 0; k < 4 && f0 <= 0.0f; ++k) t0 -= 0.5f * t_per_voxel, f0 = sample(t0, 1.0f);
    for (int k = 0; k < 4 && f1 >= 0.0f; ++k) t1 += 0.5f * t_per_voxel, f1 = sample(t1, -1.0f);
    *straddled = f0 > 0.0f && f1 < 0.0f;
    if (!*straddled) return t1;
    // False position in the Illinois variant: the TSDF is clamped at the truncation, so plain
    // false position would creep toward the crossing from one side.
    float tm = t1;
    int side = 0;
    bool newton = false;
    float t_newton = 0.0f;
    for (int iter = 0; iter < 5 && f0 > 0.0f && f1 < 0.0f; ++iter) {
      tm = newton ? t_newton : t0 + (t1 - t0) * f0 / (f0 - f1);
      float fm = 0.0f;  // unobserved: taken for the crossing
      Eigen::Vector3f gradient = Eigen::Vector3f::Zero();
      const bool has_gradient =
          cells_.SampleObservedWithGradient(f_.origin_i + tm * dir_i, &fm, &gradient);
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
      newton = false;
      const float slope = has_gradient ? gradient.dot(dir_i) : 0.0f;
      if (slope < 0.0f) {
        t_newton = tm - fm / slope;
        if (t_newton > t0 && t_newton < t1) {
          if (std::abs(t_newton - tm) <= kNewtonDoneVoxels * t_per_voxel) return t_newton;
          newton = true;
        }
      }
    }
    return tm;
  }

  const RayFrame& f_;
  const WeightGrid::ConstAccessor& weight_acc_;
  LeafCache leaves_;
  TrilinearCells cells_;
};

}  // namespace
}  // namespace paintbrush::map::raycast
