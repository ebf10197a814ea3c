// Internal to server/map/raycast: the depth interval each ray must march. The surface bricks in
// view (bricks_in_view.h) are projected into the image, then slab-tested against the rays of each
// 2x2 pixel block of a band of rows, giving every block the depth interval from its first to its
// last surface brick. No OpenVDB here.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Geometry>

#include "common/geometry.h"

namespace paintbrush::map::raycast {

// The depth interval [near, far] that holds the surface bricks a ray meets (near > far: none).
struct DepthInterval {
  float near, far;
  bool Empty() const { return near > far; }
};

// The depth intervals of an image's rays, one per block of 2x2 pixels (it holds those of all
// four rays).
struct BlockBounds {
  DepthInterval* blocks;
  int blocks_per_row;
  const DepthInterval& At(int u, int v) const {
    return blocks[static_cast<size_t>(v >> 1) * blocks_per_row + (u >> 1)];
  }
};

// A surface brick in view: its voxel box in index space and the pixels it can cover.
struct BrickInView {
  Eigen::Vector3f lo, hi;  // box [min - 0.5, max + 0.5] in voxel index units
  int u0, v0, u1, v1;      // inclusive pixel rectangle, clipped to the image
  // How far (index units) the ray of any point of a pixel strays from the ray of its 2x2 block's
  // centre while inside the box.
  float pad;
};

// Projects world boxes into the image; conservative (a box partly behind the camera covers all).
// Thread safe (const).
class BoxProjector {
 public:
  BoxProjector(const PinholeCamera& cam, const Eigen::Isometry3f& T_C_W, float voxel,
               float near_clip, float far_clip);

  // Pixel rectangle of the index box [lo, hi]; false when the box is certainly out of view.
  // `z_far`, when given, receives the box's greatest depth.
  bool Project(const Eigen::Vector3f& lo_i, const Eigen::Vector3f& hi_i, int* u0, int* v0, int* u1,
               int* v1, float* z_far = nullptr) const;

  // Whether any of the index box [lo, hi] may be in view.
  bool Visible(const Eigen::Vector3f& lo_i, const Eigen::Vector3f& hi_i) const {
    int u0, v0, u1, v1;
    return Project(lo_i, hi_i, &u0, &v0, &u1, &v1);
  }

  // How far apart (index units) at depth z the rays of two points of one 2x2 pixel block can be
  // at most from its centre's: half a pixel along each image axis.
  float BlockPad(float z) const { return z * half_pixel_spread_; }

 private:
  const PinholeCamera& cam_;
  const Eigen::Isometry3f T_C_W_;
  const float voxel_, near_clip_, far_clip_;
  // Index units per unit of depth that rays half a pixel apart along both image axes diverge by.
  const float half_pixel_spread_;
};

// The bricks whose pixel rectangles reach into each band of band_rows rows of an image `height`
// rows high, in the order of `bricks` (which must outlive the result).
std::vector<std::vector<const BrickInView*>> BricksPerBand(const std::vector<BrickInView>& bricks,
                                                           int height, int band_rows);

// The depth interval of the surface bricks whose boxes the rays of each 2x2 block of pixels meet,
// for the blocks of rows [v0, v1) (v0 even), written to `bounds`; `in_band` holds the bricks whose
// rectangles reach into those rows (BricksPerBand()). The slab tests run on the block's centre ray
// against each box widened by how far the block's other rays stray from it at the box's far depth
// (`pad`): the interval then holds those of all four rays, at a quarter of the work. `origin_i`,
// `ray_a`, `ray_du` and `ray_dv` are RayFrame's; `scratch` holds one row of blocks.
void BandBounds(const std::vector<const BrickInView*>& in_band, int v0, int v1, int width,
                const Eigen::Vector3f& origin_i, const Eigen::Vector3f& ray_a,
                const Eigen::Vector3f& ray_du, const Eigen::Vector3f& ray_dv,
                const BlockBounds& bounds, std::vector<float>* scratch);

}  // namespace paintbrush::map::raycast
