// The tile filler against an exact caster: on a plane every tile is predicted from its corners
// (its centre refined, the rest interpolated), and across a depth step the tiles that straddle it
// are split and marched, so the image equals the exact one everywhere.
#include "server/map/raycast/tile_filler.h"

#include <cmath>
#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush::map::raycast {
namespace {

constexpr int kWidth = 65, kHeight = 33;  // 8 x 4 tiles

// A caster that knows the exact depth of every pixel (0: no surface).
class ExactCaster {
 public:
  explicit ExactCaster(std::function<float(int, int)> depth) : depth_(std::move(depth)) {}
  float Cast(int u, int v, float, float, RaycastWork*) { return depth_(u, v); }
  // The exact crossing where it lies within the bracket, as the field would find it.
  float Predicted(int u, int v, float t_pred, float half_width) {
    const float d = depth_(u, v);
    return d > 0.0f && std::abs(d - t_pred) <= half_width ? d : -1.0f;
  }
  bool ChecksWeight() const { return false; }
  bool WeightOk(int, int, float) const { return true; }

 private:
  std::function<float(int, int)> depth_;
};
static_assert(CrossingCaster<ExactCaster>);

struct Filled {
  std::vector<float> depth;
  RaycastWork work;
};

// Marches the tile corners as the bands do, then fills every tile.
Filled FillImage(ExactCaster& caster) {
  RayFrame frame{};
  frame.fx = frame.fy = 525.0f;
  frame.cx = kWidth / 2.0f, frame.cy = kHeight / 2.0f;
  frame.voxel = 0.04f;
  std::vector<DepthInterval> intervals(((kWidth + 1) / 2) * ((kHeight + 1) / 2), {0.5f, 5.0f});
  const BlockBounds bounds{intervals.data(), (kWidth + 1) / 2};
  Filled out;
  out.depth.assign(kWidth * kHeight, 0.0f);
  std::unique_ptr<bool[]> known = std::make_unique<bool[]>(kWidth * kHeight);
  TileFiller<ExactCaster> filler(caster, frame, kWidth, bounds, out.depth.data(), known.get(),
                                 &out.work);
  for (int v = 0; v < kHeight; v += kBandRows) {
    for (int u = 0; u < kWidth; u += kBandRows) filler.March(u, v);
  }
  for (int v = 0; v + kBandRows < kHeight; v += kBandRows) {
    for (int u = 0; u + kBandRows < kWidth; u += kBandRows) {
      filler.Fill(u, v, u + kBandRows, v + kBandRows);
    }
  }
  for (int i = 0; i < kWidth * kHeight; ++i) EXPECT_TRUE(known[i]) << "pixel " << i;
  return out;
}

TEST(TileFillerTest, PlaneIsPredictedFromTheCorners) {
  // A plane whose inverse depth is affine in the pixel, 1.01 m to 1.05 m away: near enough for
  // whole tiles to be interpolated.
  ExactCaster caster([](int u, int v) { return 1.0f / (0.99f - 0.0004f * u - 0.0003f * v); });
  const Filled filled = FillImage(caster);
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      const float exact = 1.0f / (0.99f - 0.0004f * u - 0.0003f * v);
      EXPECT_NEAR(filled.depth[v * kWidth + u], exact, 1e-4f) << u << ", " << v;
    }
  }
  const int tiles = (kWidth - 1) / kBandRows * ((kHeight - 1) / kBandRows);
  const int corners = ((kWidth - 1) / kBandRows + 1) * ((kHeight - 1) / kBandRows + 1);
  EXPECT_EQ(filled.work.rays_marched, static_cast<uint64_t>(corners));
  EXPECT_EQ(filled.work.rays_refined, static_cast<uint64_t>(tiles));  // each tile's centre
  EXPECT_EQ(filled.work.rays_searched(), static_cast<uint64_t>(kWidth * kHeight));
}

TEST(TileFillerTest, TilesAcrossADepthStepAreSplitAndMarched) {
  // A wall at 3 m behind a plate at 1 m that covers columns up to 27.
  ExactCaster caster([](int u, int) { return u <= 27 ? 1.0f : 3.0f; });
  const Filled filled = FillImage(caster);
  for (int v = 0; v < kHeight; ++v) {
    for (int u = 0; u < kWidth; ++u) {
      EXPECT_EQ(filled.depth[v * kWidth + u], u <= 27 ? 1.0f : 3.0f) << u << ", " << v;
    }
  }
  // The tiles beside the step are split, down to marched rays; the others are still predicted.
  const int corners = ((kWidth - 1) / kBandRows + 1) * ((kHeight - 1) / kBandRows + 1);
  EXPECT_GT(filled.work.rays_marched, static_cast<uint64_t>(corners));
  EXPECT_GT(filled.work.rays_interpolated, filled.work.rays_marched);
  EXPECT_EQ(filled.work.rays_searched(), static_cast<uint64_t>(kWidth * kHeight));
}

}  // namespace
}  // namespace paintbrush::map::raycast
