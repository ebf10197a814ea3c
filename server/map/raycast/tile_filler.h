// Internal to server/map/raycast: tile prediction. Rays of neighbouring pixels that meet one
// smooth surface cross it at nearly the same place: a tile whose corner rays agree predicts its
// other rays' crossings from theirs (the inverse depth of a plane is affine in the pixel, so
// bilinear interpolation of it is exact for planes). A prediction is a start: the crossing is
// bracketed on the field and refined as a marched ray's would be, except in tiles whose refined
// centre shows them flat, whose rays keep the interpolation. Tiles whose corners disagree (a
// silhouette, a miss, a grazing surface) are split in four, down to single pixels, which are
// marched, except the midpoint of an edge whose two corners agree and either lie in front of the
// tile's other two (the nearest surface spans that edge) or are two pixels apart (what lies in
// front of the midpoint and meets neither end is a sliver under two pixels wide): it is predicted
// from them.
//
// What a prediction can miss is a surface in front that no corner ray meets. A tile is
// interpolated only while its corner rays are at most kPredictSpacingVoxels apart where they meet
// the surface (anything in front as big as a voxel meets one and makes the tile disagree), and
// refined ray by ray while they are at most kRefineSpacingVoxels apart (each refinement samples
// the field at its own ray); a ray that meets a surface brick well before the corners' is marched.
// What remains are thin layers of a second crossing just in front of the surface, smaller than
// the tile (docs/raycaster.md has how often on real data).
//
// The filler is a template over the caster that finds crossings on the field (RayCaster in
// march.h), so that this part needs no OpenVDB. Defined here, to be inlined where it is used.
#pragma once

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>

#include "server/map/raycast/bounds.h"
#include "server/map/raycast/ray_frame.h"
#include "server/map/tsdf_map.h"

namespace paintbrush::map::raycast {

// What the tile filler asks of the field (RayCaster): a marched ray's crossing, a predicted ray's
// crossing refined near its prediction (negative where there is none there), and the weight
// check a crossing must pass.
template <typename C>
concept CrossingCaster = requires(C caster, const C const_caster, int u, int v, float t,
                                  RaycastWork* work) {
  { caster.Cast(u, v, t, t, work) } -> std::same_as<float>;
  { caster.Predicted(u, v, t, t) } -> std::same_as<float>;
  { const_caster.ChecksWeight() } -> std::same_as<bool>;
  { const_caster.WeightOk(u, v, t) } -> std::same_as<bool>;
};

// Fills tiles of the depth image from their corner rays. Works on the whole image's depth, bounds
// and which pixels are known; tiles that share an edge must not be filled at the same time. NOT
// thread safe.
template <CrossingCaster Caster>
class TileFiller {
 public:
  TileFiller(Caster& caster, const RayFrame& frame, int width, const BlockBounds& bounds,
             float* depth, bool* known, RaycastWork* work)
      : caster_(caster),
        f_(frame),
        width_(width),
        bounds_(bounds),
        depth_(depth),
        known_(known),
        work_(work) {}

  // The ray of pixel (u, v), marched unless known. Out of line: called from every stage of the
  // filler, around a call to the march that is out of line anyway.
  [[gnu::noinline]] void March(int u, int v) {
    const size_t i = Index(u, v);
    if (known_[i]) return;
    known_[i] = true;
    const DepthInterval& b = bounds_.At(u, v);
    if (b.Empty()) return;
    ++work_->rays_marched;
    depth_[i] = caster_.Cast(u, v, b.near, b.far, work_);
  }

  // Fills the tile with corners (u0, v0), (u1, v1), all four already known; `flat` when it is a
  // quarter of a tile shown flat at its corners, centre and edge midpoints (Predict()).
  void Fill(int u0, int v0, int u1, int v1, bool flat = false) {
    if (u1 - u0 <= 1 && v1 - v0 <= 1) return;
    if (AllMiss(u0, v0, u1, v1)) return;
    float half_width;
    bool may_interpolate;
    if (Agree(u0, v0, u1, v1, &half_width, &may_interpolate)) {
      Predict(Tile(u0, v0, u1, v1, half_width), may_interpolate, flat);
      return;
    }
    const int um = u1 - u0 > 1 ? (u0 + u1) / 2 : u0;
    const int vm = v1 - v0 > 1 ? (v0 + v1) / 2 : v0;
    if (um != u0) {
      Between(um, v0, u0, v0, u1, v0, Nearer(u0, v1, u1, v1));
      Between(um, v1, u0, v1, u1, v1, Nearer(u0, v0, u1, v0));
    }
    if (vm != v0) {
      Between(u0, vm, u0, v0, u0, v1, Nearer(u1, v0, u1, v1));
      Between(u1, vm, u1, v0, u1, v1, Nearer(u0, v0, u0, v1));
    }
    if (um != u0 && vm != v0) March(um, vm);
    Fill(u0, v0, um, vm);
    if (um != u0) Fill(um, v0, u1, vm);
    if (vm != v0) Fill(u0, vm, um, v1);
    if (um != u0 && vm != v0) Fill(um, vm, u1, v1);
  }

 private:
  // Tiles are interpolated while their corner rays are at most this many voxels apart on the
  // surface (and all-miss tiles settled as a whole).
  static constexpr float kPredictSpacingVoxels = 0.5f;
  // Wider tiles are predicted too while their corners are at most this many voxels apart, but
  // each of their rays is refined on the field (which checks it locally) rather than interpolated.
  static constexpr float kRefineSpacingVoxels = 2.0f;
  // Steepest depth change along a tile edge, per metre across the view, still taken for one
  // surface (about 76 degrees from facing the camera); steeper edges are split.
  static constexpr float kMaxDepthSlope = 4.0f;
  // A predicted tile's rays are interpolated when its centre ray's crossing lies this close (in
  // voxels of depth) to where the corners predict it.
  static constexpr float kInterpolateVoxels = 0.02f;

  // A tile whose corners agree, and the corners' prediction inside it.
  struct Tile {
    Tile(int u0_in, int v0_in, int u1_in, int v1_in, float half_width_in)
        : u0(u0_in),
          v0(v0_in),
          u1(u1_in),
          v1(v1_in),
          uc((u0_in + u1_in) / 2),
          vc((v0_in + v1_in) / 2),
          half_width(half_width_in),
          inv_du(1.0f / static_cast<float>(std::max(1, u1_in - u0_in))),
          inv_dv(1.0f / static_cast<float>(std::max(1, v1_in - v0_in))) {}
    int u0, v0, u1, v1;
    int uc, vc;        // the centre pixel
    float half_width;  // of the bracket (depth) that holds the crossings inside the tile
    float inv_du, inv_dv;
    float w00 = 0, w10 = 0, w01 = 0, w11 = 0;  // the corners' inverse depths
    // Rays that meet a surface brick before this depth are marched (see Predict()).
    float earliest_near = 0;

    // The corners' bilinear inverse depth at pixel (u, v).
    float CornersW(int u, int v) const {
      const float a = (u - u0) * inv_du, b = (v - v0) * inv_dv;
      const float w0 = w00 + b * (w01 - w00), w1 = w10 + b * (w11 - w10);
      return w0 + a * (w1 - w0);
    }
  };

  // The corners' interpolation of one row, corrected by the centre's bubble, at column u0 + k.
  struct Row {
    float w_left, w_right, bubble_v;
    float Depth(int k, float inv_du) const {
      const float a = static_cast<float>(k) * inv_du;
      return 1.0f / (w_left + a * (w_right - w_left) + bubble_v * a * (1.0f - a));
    }
  };

  size_t Index(int u, int v) const { return static_cast<size_t>(v) * width_ + u; }

  // The nearer of two corners' crossings (kFar for misses).
  float Nearer(int ua, int va, int ub, int vb) const {
    const float da = depth_[Index(ua, va)], db = depth_[Index(ub, vb)];
    return std::min(da > 0.0f ? da : kFar, db > 0.0f ? db : kFar);
  }

  // Whether no ray of the tile meets a surface, settling them if so: all four corner rays miss and
  // they are at most kPredictSpacingVoxels apart as deep as any ray of the tile could meet one
  // (the far end of its surface bricks), so that a surface as big as a voxel there would have met
  // a corner ray.
  bool AllMiss(int u0, int v0, int u1, int v1) {
    if (depth_[Index(u0, v0)] > 0.0f || depth_[Index(u1, v0)] > 0.0f ||
        depth_[Index(u0, v1)] > 0.0f || depth_[Index(u1, v1)] > 0.0f) {
      return false;
    }
    const float spacing = std::max((u1 - u0) / f_.fx, (v1 - v0) / f_.fy);
    const float deepest = kPredictSpacingVoxels * f_.voxel / spacing;
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) {
        const size_t i = Index(u, v);
        const DepthInterval& b = bounds_.At(u, v);
        if (!known_[i] && !b.Empty() && b.far > deepest) return false;
      }
    }
    for (int v = v0; v <= v1; ++v) {
      for (int u = u0; u <= u1; ++u) known_[Index(u, v)] = true;  // depth_ stays 0: no hit
    }
    return true;
  }

  // Settles the ray of pixel (u, v) with the crossing predicted at depth t_pred (within
  // ±half_width of it), or marches it when it meets a surface brick before earliest_near (or none:
  // March() settles those) or the prediction fails.
  void Settle(int u, int v, float t_pred, float half_width, float earliest_near) {
    const size_t i = Index(u, v);
    const DepthInterval& b = bounds_.At(u, v);
    const float d =
        b.Empty() || b.near < earliest_near ? -1.0f : caster_.Predicted(u, v, t_pred, half_width);
    if (d < 0.0f) {
      March(u, v);
      return;
    }
    known_[i] = true;
    depth_[i] = d;
    ++work_->rays_refined;
  }

  // Settles the ray of pixel (u, v) of `tile` from the corners' prediction, unless known.
  void Settle(const Tile& tile, int u, int v) {
    if (!known_[Index(u, v)]) {
      Settle(u, v, 1.0f / tile.CornersW(u, v), tile.half_width, tile.earliest_near);
    }
  }

  // Whether crossings at depths da and db of two rays `across` metres apart (at the farther depth)
  // may lie on one surface: their depths differ by at most kMaxDepthSlope across, plus half a
  // voxel.
  bool OneSurface(float da, float db, float across) const {
    return std::abs(da - db) <= kMaxDepthSlope * across + 0.5f * f_.voxel;
  }

  // The ray of pixel (u, v) midway along the edge between corners a and b of a tile whose
  // corners do not agree, the other two corners' nearer crossing `other_near`: predicted from a
  // and b where they agree and lie in front of the other two (the tile's nearest surface spans
  // the edge) or are two pixels apart, else marched.
  void Between(int u, int v, int ua, int va, int ub, int vb, float other_near) {
    if (known_[Index(u, v)]) return;
    const float da = depth_[Index(ua, va)], db = depth_[Index(ub, vb)];
    const float far_ab = std::max(da, db);
    const float across = std::max(std::abs(ub - ua) / f_.fx, std::abs(vb - va) / f_.fy) * far_ab;
    const bool agree = da > 0.0f && db > 0.0f && across <= kRefineSpacingVoxels * f_.voxel &&
                       OneSurface(da, db, across);
    const bool two_pixels = std::abs(ub - ua) + std::abs(vb - va) <= 2;
    if (!agree || (far_ab > other_near && !two_pixels)) {
      March(u, v);
      return;
    }
    const float half_width = 0.5f * f_.voxel + 0.5f * std::abs(da - db);
    const float earliest_near =
        std::min(bounds_.At(ua, va).near, bounds_.At(ub, vb).near) - half_width - f_.voxel;
    Settle(u, v, 2.0f / (1.0f / da + 1.0f / db), half_width, earliest_near);
  }

  // Whether the four corners lie on one smooth surface, the bracket half-width (depth) that
  // holds the crossings inside the tile, and whether the corners are close enough together for
  // the tile's rays to be interpolated rather than refined.
  bool Agree(int u0, int v0, int u1, int v1, float* half_width, bool* may_interpolate) const {
    const float d00 = depth_[Index(u0, v0)], d10 = depth_[Index(u1, v0)];
    const float d01 = depth_[Index(u0, v1)], d11 = depth_[Index(u1, v1)];
    if (!(d00 > 0.0f && d10 > 0.0f && d01 > 0.0f && d11 > 0.0f)) return false;
    const float d_max = std::max(std::max(d00, d10), std::max(d01, d11));
    // Corner rays' distance apart at the far corner's depth, along u and v.
    const float across_u = (u1 - u0) * d_max / f_.fx, across_v = (v1 - v0) * d_max / f_.fy;
    const float across = std::max(across_u, across_v);
    if (across > kRefineSpacingVoxels * f_.voxel) return false;
    *may_interpolate = across <= kPredictSpacingVoxels * f_.voxel;
    if (!OneSurface(d00, d10, across_u) || !OneSurface(d01, d11, across_u) ||
        !OneSurface(d00, d01, across_v) || !OneSurface(d10, d11, across_v)) {
      return false;
    }
    const float slack = 0.5f * f_.voxel;
    // A plane's inverse depth is affine: both diagonals then meet at the centre. How far apart
    // they land measures the surface's bend over the tile.
    const float bend =
        std::abs(2.0f / (1.0f / d00 + 1.0f / d11) - 2.0f / (1.0f / d10 + 1.0f / d01));
    if (bend > slack) return false;
    *half_width = slack + bend;
    return true;
  }

  // Predicts the rays of a tile whose corners agree. The centre ray, refined on the field, tests
  // the corners' prediction first: where it lands within kInterpolateVoxels of it and the tile
  // `may_interpolate` (its corners are close enough together), the tile is as flat as a plane at
  // that scale, and its other rays take the corners' interpolation (corrected to pass through the
  // centre's crossing) without sampling the field. Elsewhere the tile's edge midpoints are
  // refined too and its quarters are filled in turn; a tile of 2 px refines its rays one by one.
  // Where the centre and the midpoints all land within kInterpolateVoxels of the corners'
  // prediction, the quarters are known `flat` and interpolated from their corners without a
  // centre of their own, when close enough together. Out of line, so that Fill(), which recurses
  // through it, keeps a small frame.
  [[gnu::noinline]] void Predict(Tile tile, bool may_interpolate, bool flat) {
    SetCorners(&tile);
    const int uc = tile.uc, vc = tile.vc;
    float bubble = 0.0f;
    bool interpolate = flat && may_interpolate;
    if (!interpolate && uc != tile.u0 && vc != tile.v0 && !known_[Index(uc, vc)]) {
      Settle(tile, uc, vc);
      if (may_interpolate && AsPredicted(tile, uc, vc)) {
        interpolate = true;
        bubble = Bubble(tile);
      } else if (tile.u1 - tile.u0 > 2 || tile.v1 - tile.v0 > 2) {
        FillQuarters(tile);
        return;
      }
    }
    if (!interpolate) {
      for (int v = tile.v0; v <= tile.v1; ++v) {
        for (int u = tile.u0; u <= tile.u1; ++u) Settle(tile, u, v);
      }
      return;
    }
    SettleExceptions(tile, bubble);
    Interpolate(tile, bubble);
  }

  // The corners' inverse depths, and how early a ray of the tile may meet a surface brick and
  // still be predicted: one that meets one well before the corner rays meet theirs may see a
  // sliver of a nearer surface between them (a convex edge seen at a grazing angle).
  void SetCorners(Tile* tile) const {
    const int u0 = tile->u0, v0 = tile->v0, u1 = tile->u1, v1 = tile->v1;
    tile->w00 = 1.0f / depth_[Index(u0, v0)], tile->w10 = 1.0f / depth_[Index(u1, v0)];
    tile->w01 = 1.0f / depth_[Index(u0, v1)], tile->w11 = 1.0f / depth_[Index(u1, v1)];
    tile->earliest_near = std::min(std::min(bounds_.At(u0, v0).near, bounds_.At(u1, v0).near),
                                   std::min(bounds_.At(u0, v1).near, bounds_.At(u1, v1).near)) -
                          tile->half_width - f_.voxel;
  }

  // Whether pixel (u, v)'s crossing lies where the tile's corners predict it.
  bool AsPredicted(const Tile& tile, int u, int v) const {
    const float d = depth_[Index(u, v)];
    return d > 0.0f && std::abs(d - 1.0f / tile.CornersW(u, v)) <= kInterpolateVoxels * f_.voxel;
  }

  // The inverse-depth correction at the centre, spread over the tile as 16 a (1 - a) b (1 - b):
  // the interpolation then meets the centre's crossing and stays continuous with neighbours.
  float Bubble(const Tile& tile) const {
    const float w_pred = tile.CornersW(tile.uc, tile.vc), d = depth_[Index(tile.uc, tile.vc)];
    const float a = (tile.uc - tile.u0) * tile.inv_du, b = (tile.vc - tile.v0) * tile.inv_dv;
    return (1.0f / d - w_pred) / (16.0f * a * (1.0f - a) * b * (1.0f - b));
  }

  // A tile whose centre is not where its corners predict it: its edge midpoints are refined and
  // its quarters filled in turn, known flat where all five land where the corners predict them.
  void FillQuarters(const Tile& tile) {
    const int u0 = tile.u0, v0 = tile.v0, u1 = tile.u1, v1 = tile.v1, uc = tile.uc, vc = tile.vc;
    Settle(tile, uc, v0), Settle(tile, uc, v1), Settle(tile, u0, vc), Settle(tile, u1, vc);
    const bool quarters_flat = AsPredicted(tile, uc, vc) && AsPredicted(tile, uc, v0) &&
                               AsPredicted(tile, uc, v1) && AsPredicted(tile, u0, vc) &&
                               AsPredicted(tile, u1, vc);
    Fill(u0, v0, uc, vc, quarters_flat);
    Fill(uc, v0, u1, vc, quarters_flat);
    Fill(u0, vc, uc, v1, quarters_flat);
    Fill(uc, vc, u1, v1, quarters_flat);
  }

  // The interpolation of row v of the tile.
  static Row RowOf(const Tile& tile, float bubble, int v) {
    const float b = (v - tile.v0) * tile.inv_dv;
    return Row{tile.w00 + b * (tile.w01 - tile.w00), tile.w10 + b * (tile.w11 - tile.w10),
               16.0f * bubble * b * (1.0f - b)};
  }

  // The rays of an interpolated tile that must not take the interpolation (usually none): those
  // that meet no surface brick or one well before the corners' (a sliver in front) are settled,
  // and where crossings need weight, those whose voxel lacks it are marched.
  void SettleExceptions(const Tile& tile, float bubble) {
    const bool check_weight = caster_.ChecksWeight();
    if (!check_weight && BoundsAllow(tile)) return;
    for (int v = tile.v0; v <= tile.v1; ++v) {
      for (int u = tile.u0; u <= tile.u1; ++u) {
        if (known_[Index(u, v)]) continue;
        const DepthInterval& bounds = bounds_.At(u, v);
        if (bounds.Empty() || bounds.near < tile.earliest_near) {
          Settle(tile, u, v);
        } else if (check_weight &&
                   !caster_.WeightOk(u, v,
                                     RowOf(tile, bubble, v).Depth(u - tile.u0, tile.inv_du))) {
          March(u, v);
        }
      }
    }
  }

  // The other rays of an interpolated tile, a row at a time.
  void Interpolate(const Tile& tile, float bubble) {
    uint64_t interpolated = 0;
    for (int v = tile.v0; v <= tile.v1; ++v) {
      const Row r = RowOf(tile, bubble, v);
      float* depth = depth_ + Index(tile.u0, v);
      bool* known = known_ + Index(tile.u0, v);
      const int n = tile.u1 - tile.u0 + 1;
      // The divisions on vector lanes (a tile spans at most kBandRows columns), then the row's
      // unknown pixels take them.
      float row_depth[kBandRows + 1];
      for (int k = 0; k < n; ++k) row_depth[k] = r.Depth(k, tile.inv_du);
      for (int k = 0; k < n; ++k) {
        if (known[k]) continue;
        known[k] = true;
        depth[k] = row_depth[k];
        ++interpolated;
      }
    }
    // Booked once: the counter would otherwise be reloaded around every pixel's stores.
    work_->rays_interpolated += interpolated;
  }

  // Whether every ray of the tile meets a surface brick, none much before its earliest_near.
  bool BoundsAllow(const Tile& tile) const {
    bool allow = true;
    for (int v = tile.v0 & ~1; v <= tile.v1; v += 2) {
      for (int u = tile.u0 & ~1; u <= tile.u1; u += 2) {
        const DepthInterval& b = bounds_.At(u, v);
        allow &= !b.Empty() && b.near >= tile.earliest_near;
      }
    }
    return allow;
  }

  Caster& caster_;
  const RayFrame& f_;
  const int width_;
  const BlockBounds& bounds_;
  float* depth_;
  bool* known_;  // depth_ holds the pixel's result
  RaycastWork* work_;
};

}  // namespace paintbrush::map::raycast
