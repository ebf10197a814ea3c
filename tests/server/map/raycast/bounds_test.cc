// The rays' depth bounds against exact slab tests: bricks at random places in view, projected,
// split per band and slab-tested a group of lanes at a time (bounds.cc), give every 2x2 block of
// pixels the interval from the first to the last padded box its centre ray meets, computed here
// one ray and one box at a time in double precision; and the interval holds the depth at which
// every ray of the block that meets a box enters and leaves it.
#include "server/map/raycast/bounds.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "server/map/raycast/ray_frame.h"

namespace paintbrush::map::raycast {
namespace {

constexpr int kWidth = 96, kHeight = 64;
constexpr float kVoxel = 0.04f;

PinholeCamera Camera() {
  PinholeCamera cam;
  cam.width = kWidth, cam.height = kHeight;
  cam.fx = cam.fy = 80.0, cam.cx = 47.5, cam.cy = 31.5;
  return cam;
}

// The depth interval where the ray origin + t dir (t > 0) is inside box [lo, hi]; false: none.
bool Slab(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir, const Eigen::Vector3d& lo,
          const Eigen::Vector3d& hi, double* entry, double* exit) {
  double t0 = -1e30, t1 = 1e30;
  for (int a = 0; a < 3; ++a) {
    const double ta = (lo[a] - origin[a]) / dir[a], tb = (hi[a] - origin[a]) / dir[a];
    t0 = std::max(t0, std::min(ta, tb));
    t1 = std::min(t1, std::max(ta, tb));
  }
  *entry = t0, *exit = t1;
  return t0 <= t1 && t1 > 0.0;
}

struct Scene {
  PinholeCamera cam = Camera();
  Eigen::Isometry3f T_W_C = Eigen::Isometry3f::Identity();
  std::vector<BrickInView> bricks;
  Eigen::Vector3f origin_i, ray_a, ray_du, ray_dv;  // as RayFrame's, in voxel index units
};

// Bricks of 1 to 4 voxels a side at depths 1 to 12 m, most in view, some partly out of it.
Scene RandomScene(uint32_t seed, int count) {
  Scene s;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> depth(1.0f, 12.0f), across(-0.7f, 0.7f), size(1.0f, 4.0f);
  const BoxProjector projector(s.cam, s.T_W_C.inverse(), kVoxel, 0.05f, 20.0f);
  for (int i = 0; i < count; ++i) {
    const float z = depth(rng);
    const Eigen::Vector3f centre_i = Eigen::Vector3f(across(rng) * z, across(rng) * z, z) / kVoxel;
    const Eigen::Vector3f half(size(rng) * 0.5f, size(rng) * 0.5f, size(rng) * 0.5f);
    BrickInView b;
    b.lo = centre_i - half, b.hi = centre_i + half;
    float z_far;
    if (!projector.Project(b.lo, b.hi, &b.u0, &b.v0, &b.u1, &b.v1, &z_far)) continue;
    b.pad = projector.BlockPad(z_far);
    s.bricks.push_back(b);
  }
  const float fx = static_cast<float>(s.cam.fx), cx = static_cast<float>(s.cam.cx);
  const float cy = static_cast<float>(s.cam.cy);
  s.origin_i = Eigen::Vector3f::Zero();
  s.ray_a = Eigen::Vector3f(-cx / fx, -cy / fx, 1.0f) / kVoxel;
  s.ray_du = Eigen::Vector3f(1.0f / fx, 0.0f, 0.0f) / kVoxel;
  s.ray_dv = Eigen::Vector3f(0.0f, 1.0f / fx, 0.0f) / kVoxel;
  return s;
}

// Every band's bounds, as the raycaster computes them.
std::vector<DepthInterval> ComputeBounds(const Scene& s) {
  const int blocks_per_row = (kWidth + 1) / 2;
  std::vector<DepthInterval> blocks(static_cast<size_t>(blocks_per_row) * ((kHeight + 1) / 2));
  const BlockBounds bounds{blocks.data(), blocks_per_row};
  const auto per_band = BricksPerBand(s.bricks, kHeight, kBandRows);
  EXPECT_EQ(per_band.size(), static_cast<size_t>((kHeight + kBandRows - 1) / kBandRows));
  std::vector<float> scratch;
  for (size_t band = 0; band < per_band.size(); ++band) {
    const int v0 = static_cast<int>(band) * kBandRows;
    BandBounds(per_band[band], v0, std::min(kHeight, v0 + kBandRows), kWidth, s.origin_i, s.ray_a,
               s.ray_du, s.ray_dv, bounds, &scratch);
  }
  return blocks;
}

Eigen::Vector3d RayOf(const Scene& s, double u, double v) {
  return (s.ray_a.cast<double>() + u * s.ray_du.cast<double>() + v * s.ray_dv.cast<double>());
}

TEST(BandBounds, EachBlockSpansThePaddedBoxesItsCentreRayMeets) {
  const Scene s = RandomScene(7, 400);
  ASSERT_GT(s.bricks.size(), 150u);  // in view, of 400
  const std::vector<DepthInterval> blocks = ComputeBounds(s);
  int non_empty = 0;
  for (int v = 0; v < kHeight; v += 2) {
    for (int u = 0; u < kWidth; u += 2) {
      const Eigen::Vector3d dir = RayOf(s, u + 0.5, v + 0.5);
      double near = 1e30, far = 0.0;
      for (const BrickInView& b : s.bricks) {
        if (v + 1 < b.v0 || v > b.v1 || u + 1 < b.u0 || u > b.u1) continue;
        const Eigen::Vector3d pad = Eigen::Vector3d::Constant(b.pad);
        double entry, exit;
        if (Slab(Eigen::Vector3d::Zero(), dir, b.lo.cast<double>() - pad, b.hi.cast<double>() + pad,
                 &entry, &exit)) {
          near = std::min(near, entry);
          far = std::max(far, exit);
        }
      }
      const DepthInterval& got = blocks[static_cast<size_t>(v / 2) * ((kWidth + 1) / 2) + u / 2];
      SCOPED_TRACE(testing::Message() << "block at pixel " << u << ", " << v);
      if (far == 0.0) {
        EXPECT_TRUE(got.Empty());
        continue;
      }
      ++non_empty;
      ASSERT_FALSE(got.Empty());
      EXPECT_NEAR(got.near, near, 1e-4 * near);
      EXPECT_NEAR(got.far, far, 1e-4 * far);
    }
  }
  EXPECT_GT(non_empty, kWidth * kHeight / 4 / 4);  // the scene covers a good share of the view
}

TEST(BandBounds, HoldWhereEveryRayOfTheBlockMeetsABox) {
  const Scene s = RandomScene(11, 300);
  const std::vector<DepthInterval> blocks = ComputeBounds(s);
  int checked = 0;
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      const Eigen::Vector3d dir = RayOf(s, u, v);
      const DepthInterval& got = blocks[static_cast<size_t>(v / 2) * ((kWidth + 1) / 2) + u / 2];
      for (const BrickInView& b : s.bricks) {
        double entry, exit;
        if (!Slab(Eigen::Vector3d::Zero(), dir, b.lo.cast<double>(), b.hi.cast<double>(), &entry,
                  &exit)) {
          continue;
        }
        ++checked;
        ASSERT_FALSE(got.Empty()) << "pixel " << u << ", " << v;
        EXPECT_LE(got.near, entry * (1 + 1e-5)) << "pixel " << u << ", " << v;
        EXPECT_GE(got.far, exit * (1 - 1e-5)) << "pixel " << u << ", " << v;
      }
    }
  }
  EXPECT_GT(checked, 1000);
}

TEST(BricksPerBand, ListsEachBrickInTheBandsItsRowsReach) {
  std::vector<BrickInView> bricks(3);
  bricks[0].v0 = 0, bricks[0].v1 = 7;    // band 0 only
  bricks[1].v0 = 7, bricks[1].v1 = 8;    // bands 0 and 1
  bricks[2].v0 = 12, bricks[2].v1 = 40;  // bands 1 to 3 (the image ends at row 29)
  const auto bands = BricksPerBand(bricks, 30, 8);
  ASSERT_EQ(bands.size(), 4u);
  EXPECT_EQ(bands[0], (std::vector<const BrickInView*>{&bricks[0], &bricks[1]}));
  EXPECT_EQ(bands[1], (std::vector<const BrickInView*>{&bricks[1], &bricks[2]}));
  EXPECT_EQ(bands[2], (std::vector<const BrickInView*>{&bricks[2]}));
  EXPECT_EQ(bands[3], (std::vector<const BrickInView*>{&bricks[2]}));
}

}  // namespace
}  // namespace paintbrush::map::raycast
