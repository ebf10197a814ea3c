// Per-view culling of a World's primary rays (World::Render): every ray of a view starts at the
// camera centre and its parameter at a hit is the depth, so a primitive's world box, projected
// into the image, bounds the pixels whose rays may hit it and its nearest vertex bounds their
// depth. These are the stages: project a box, its pixel rectangle, its convex hull, and the lists
// of candidates per image tile, nearest first. Thread safe (pure functions).
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "common/geometry.h"

namespace paintbrush::client::sim {

inline constexpr int kCullTile = 16;  // pixels per side of a culling tile

// A primitive that the rays of some pixels may hit.
struct CullCandidate {
  double z_near = 0;  // no hit on the primitive is nearer (padded box: margin ≥ 1 µm)
  int index = 0;
  int16_t u0 = 0, u1 = 0, v0 = 0, v1 = 0;  // pixels whose rays may hit it (inclusive)
};

// A world box seen from a camera: the box clipped to the least depth a primary ray can hit (its
// t_min, 1e-9) is a convex polytope whose vertices are the corners at that depth or more and the
// crossings of the box's edges with the plane z = t_min. Every hit point lies in it and projects
// onto its pixel, so the vertices' projections bound the pixels and their depths the hits' depths.
struct BoxProjection {
  std::array<Eigen::Vector2d, 20> points;  // pixel coordinates; 8 corners, 12 edge crossings
  int count = 0;                           // 0: wholly behind the camera
  double z_lo = std::numeric_limits<double>::infinity();  // nearest depth of a vertex
};

// The projection of the world box [lo_W, hi_W] seen from a camera at o_W (rotation R_C_W).
BoxProjection ProjectBox(const Eigen::Vector3d& lo_W, const Eigen::Vector3d& hi_W,
                         const Eigen::Matrix3d& R_C_W, const Eigen::Vector3d& o_W,
                         const PinholeCamera& camera);

// The pixel rectangle around a projection, with one pixel of margin for rounding, clamped to the
// image into *candidate; false when it lies wholly off the image.
bool CoveredPixels(const BoxProjection& projection, const PinholeCamera& camera,
                   CullCandidate* candidate);

// The projection itself: the convex hull of its points (monotone chain, counter-clockwise for
// x right, y up). Long boxes (kerbs, pavements, facades) cover a thin slanted band of their
// bounding rectangle, and tiles off the band need not list them.
std::vector<Eigen::Vector2d> ConvexHull(BoxProjection projection);

// Lists every candidate in each tile it may reach (counting sort: *tile_begin holds tiles + 1
// offsets into *items), then each tile's list by depth (index for equal depths: deterministic).
void BinIntoTiles(const std::vector<CullCandidate>& visible,
                  const std::vector<std::vector<Eigen::Vector2d>>& hulls,
                  const PinholeCamera& camera, int tiles_x, int tiles_y,
                  std::vector<uint32_t>* tile_begin, std::vector<CullCandidate>* items);

}  // namespace paintbrush::client::sim
