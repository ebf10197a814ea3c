// The map's fused colours as VOP features sample them (MapColourSource): the fused colour, batch
// calls that agree with single ones, and memoised Lab conversions that give RgbToLab's bits.
#include "server/map_colour_source.h"

#include <memory>
#include <vector>

#include <gtest/gtest.h>

#include "tests/server/map/fused_plane.h"

namespace paintbrush {
namespace {

using map::testing::FusedPlane;

TEST(MapColourSourceTest, GivesTheFusedColour) {
  FusedPlane plane;
  const Eigen::Vector3f p = (plane.offset * plane.n).cast<float>();
  for (const bool trilinear : {true, false}) {
    const std::unique_ptr<semantics::SurfaceColourSource> source =
        std::make_unique<MapColourSource>(plane.map, trilinear);
    Eigen::Vector3f rgb;
    ASSERT_TRUE(source->ColourAt(p, &rgb));
    EXPECT_NEAR(rgb.x(), 200 / 255.0f, 2 / 255.0f);
    EXPECT_NEAR(rgb.y(), 120 / 255.0f, 2 / 255.0f);
    EXPECT_NEAR(rgb.z(), 40 / 255.0f, 2 / 255.0f);
    EXPECT_FALSE(source->ColourAt(Eigen::Vector3f(0, 0, -5), &rgb));
    // The batch calls that VOP patches make agree with ColourAt point by point, and LabsAt is
    // RgbToLab of those colours to the bit (the nearest-voxel source memoises it), twice over so
    // that the second pass reads the memo.
    std::vector<Eigen::Vector3f> points;
    for (int i = -20; i <= 20; ++i) {
      for (int j = -20; j <= 20; ++j) {
        points.push_back(
            p + Eigen::Vector3f(0.013f * i, 0.017f * j, 0.011f * static_cast<float>((i - j) % 3)));
      }
    }
    points.push_back(Eigen::Vector3f(0, 0, -5));
    std::vector<Eigen::Vector3f> colours(points.size()), labs(points.size());
    std::unique_ptr<bool[]> found(new bool[points.size()]), lab_found(new bool[points.size()]);
    source->ColoursAt(points, colours.data(), found.get());
    for (int pass = 0; pass < 2; ++pass) {
      source->LabsAt(points, labs.data(), lab_found.get());
      size_t hits = 0;
      for (size_t i = 0; i < points.size(); ++i) {
        Eigen::Vector3f one;
        ASSERT_EQ(found[i], source->ColourAt(points[i], &one));
        ASSERT_EQ(lab_found[i], found[i]);
        if (!found[i]) continue;
        ++hits;
        EXPECT_EQ(colours[i], one);
        EXPECT_EQ(labs[i], semantics::RgbToLab(one));
      }
      EXPECT_GT(hits, points.size() / 2);
      EXPECT_FALSE(lab_found[points.size() - 1]);
    }
  }
}

}  // namespace
}  // namespace paintbrush
