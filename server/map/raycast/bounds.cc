#include "server/map/raycast/bounds.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "server/map/raycast/ray_frame.h"

namespace paintbrush::map::raycast {
namespace {

// The slab tests run on whole groups of kLanes blocks (a brick covers a few, too few for the
// vector loop of an exact range), so the arrays are padded to whole groups. Blocks beside a
// brick's rectangle take the same test; the rectangle only spares work.
constexpr int kLanes = 8;

// One row of blocks' slab-test state: inverse ray directions and the interval found so far.
struct BlockRow {
  float* ix;
  float* iy;
  float* iz;
  float* near;
  float* far;
};

// The inverse index-space ray direction per unit depth through the centre of each block (k, v / 2)
// of the row of blocks at pixel row v.
void InvertRowDirections(int v, int padded, const Eigen::Vector3f& ray_a,
                         const Eigen::Vector3f& ray_du, const Eigen::Vector3f& ray_dv,
                         const BlockRow& row) {
  // A component that is exactly zero would give 0 * inf; a huge finite inverse gives the same
  // slab result without NaNs. Branch free, so that it runs on vector lanes.
  const auto inverse = [](float d) {
    return 1.0f / (std::abs(d) > 1e-20f ? d : std::copysign(1e-20f, d));
  };
  const float sv = v + 0.5f;
  for (int k = 0; k < padded; ++k) {
    const float su = 2.0f * k + 0.5f;
    row.ix[k] = inverse(ray_a.x() + su * ray_du.x() + sv * ray_dv.x());
    row.iy[k] = inverse(ray_a.y() + su * ray_du.y() + sv * ray_dv.y());
    row.iz[k] = inverse(ray_a.z() + su * ray_du.z() + sv * ray_dv.z());
  }
}

// Four blocks as a GCC vector (SSE's width, the baseline of x86-64): the slab test's selects stay
// branch free on vector lanes (written as a scalar loop, GCC keeps its compares as branches).
using Quad = float __attribute__((vector_size(4 * sizeof(float))));
static_assert(kLanes % 4 == 0);

void Load(const float* p, Quad* x) { std::memcpy(x, p, sizeof *x); }

// Widens the row's intervals by the box of brick b (padded by b.pad) where the blocks' rays meet
// it, for the groups of blocks its pixel rectangle spans.
void SlabTest(const BrickInView& b, const Eigen::Vector3f& origin_i, const BlockRow& row) {
  const float lx = b.lo.x() - b.pad - origin_i.x(), hx = b.hi.x() + b.pad - origin_i.x();
  const float ly = b.lo.y() - b.pad - origin_i.y(), hy = b.hi.y() + b.pad - origin_i.y();
  const float lz = b.lo.z() - b.pad - origin_i.z(), hz = b.hi.z() + b.pad - origin_i.z();
  const Quad far_away = Quad{} + kFar, zero = Quad{};
  const int k_end = (b.u1 / 2 / kLanes + 1) * kLanes;
  for (int k = b.u0 / 2 / kLanes * kLanes; k < k_end; k += 4) {
    Quad ix, iy, iz, near, far;
    Load(row.ix + k, &ix), Load(row.iy + k, &iy), Load(row.iz + k, &iz);
    Load(row.near + k, &near), Load(row.far + k, &far);
    const Quad ax = lx * ix, bx = hx * ix, ay = ly * iy, by = hy * iy, az = lz * iz, bz = hz * iz;
    const Quad x0 = ax < bx ? ax : bx, x1 = ax < bx ? bx : ax;
    const Quad y0 = ay < by ? ay : by, y1 = ay < by ? by : ay;
    const Quad z0 = az < bz ? az : bz, z1 = az < bz ? bz : az;
    const Quad xy0 = x0 < y0 ? y0 : x0, xy1 = x1 < y1 ? x1 : y1;
    const Quad entry = xy0 < z0 ? z0 : xy0, exit = xy1 < z1 ? xy1 : z1;
    const auto hit = (entry <= exit) & (exit > zero);
    const Quad seen_near = hit ? entry : far_away, seen_far = hit ? exit : zero;
    const Quad new_near = seen_near < near ? seen_near : near;
    const Quad new_far = far < seen_far ? seen_far : far;
    std::memcpy(row.near + k, &new_near, sizeof new_near);
    std::memcpy(row.far + k, &new_far, sizeof new_far);
  }
}

}  // namespace

BoxProjector::BoxProjector(const PinholeCamera& cam, const Eigen::Isometry3f& T_C_W, float voxel,
                           float near_clip, float far_clip)
    : cam_(cam),
      T_C_W_(T_C_W),
      voxel_(voxel),
      near_clip_(near_clip),
      far_clip_(far_clip),
      half_pixel_spread_(
          0.5f * static_cast<float>(std::sqrt(1.0 / (cam.fx * cam.fx) + 1.0 / (cam.fy * cam.fy))) /
          voxel) {}

bool BoxProjector::Project(const Eigen::Vector3f& lo_i, const Eigen::Vector3f& hi_i, int* u0,
                           int* v0, int* u1, int* v1, float* z_far) const {
  const Eigen::Vector3f lo = lo_i * voxel_, hi = hi_i * voxel_;
  float zmin = kFar, zmax = -kFar;
  float umin = kFar, umax = -kFar, vmin = kFar, vmax = -kFar;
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
    const float inv_z = 1.0f / p.z();
    const float u = cam_.fx * p.x() * inv_z + cam_.cx, v = cam_.fy * p.y() * inv_z + cam_.cy;
    umin = std::min(umin, u), umax = std::max(umax, u);
    vmin = std::min(vmin, v), vmax = std::max(vmax, v);
  }
  if (zmax < near_clip_ || zmin > far_clip_) return false;
  if (z_far != nullptr) *z_far = zmax;
  if (behind) {
    umin = vmin = 0;
    umax = cam_.width, vmax = cam_.height;
  }
  if (umax < 0 || vmax < 0 || umin >= cam_.width || vmin >= cam_.height) return false;
  // Pixel centres are at integer (u, v); widen by one so rounding never loses a covered ray.
  *u0 = std::max(0, static_cast<int>(std::floor(umin)) - 1);
  *v0 = std::max(0, static_cast<int>(std::floor(vmin)) - 1);
  *u1 = std::min(cam_.width - 1, static_cast<int>(std::ceil(umax)) + 1);
  *v1 = std::min(cam_.height - 1, static_cast<int>(std::ceil(vmax)) + 1);
  return true;
}

void BandBounds(const std::vector<const BrickInView*>& in_band, int v0, int v1, int width,
                const Eigen::Vector3f& origin_i, const Eigen::Vector3f& ray_a,
                const Eigen::Vector3f& ray_du, const Eigen::Vector3f& ray_dv,
                const BlockBounds& bounds, std::vector<float>* scratch) {
  const int blocks = (width + 1) / 2;
  const int padded = (blocks + kLanes - 1) / kLanes * kLanes;
  scratch->resize(5 * padded);
  BlockRow row;
  row.ix = scratch->data();
  row.iy = row.ix + padded;
  row.iz = row.iy + padded;
  row.near = row.iz + padded;
  row.far = row.near + padded;
  for (int v = v0; v < v1; v += 2) {
    std::fill(row.near, row.near + padded, kFar);
    std::fill(row.far, row.far + padded, 0.0f);
    bool row_inverted = false;  // the directions are inverted for the first brick that needs them
    for (const BrickInView* brick : in_band) {
      if (v + 1 < brick->v0 || v > brick->v1) continue;
      if (!row_inverted) {
        InvertRowDirections(v, padded, ray_a, ray_du, ray_dv, row);
        row_inverted = true;
      }
      SlabTest(*brick, origin_i, row);
    }
    DepthInterval* out = &bounds.blocks[static_cast<size_t>(v >> 1) * bounds.blocks_per_row];
    for (int k = 0; k < blocks; ++k) out[k] = {row.near[k], row.far[k]};
  }
}

std::vector<std::vector<const BrickInView*>> BricksPerBand(const std::vector<BrickInView>& bricks,
                                                           int height, int band_rows) {
  std::vector<std::vector<const BrickInView*>> bands((height + band_rows - 1) / band_rows);
  for (const BrickInView& b : bricks) {
    const int last = std::min(static_cast<int>(bands.size()) - 1, b.v1 / band_rows);
    for (int band = std::max(0, b.v0 / band_rows); band <= last; ++band) bands[band].push_back(&b);
  }
  return bands;
}

}  // namespace paintbrush::map::raycast
