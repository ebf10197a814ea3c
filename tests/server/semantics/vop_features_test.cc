// VOP descriptors: CIELab reference values, the layout (patch, normal, height), determinism and
// the parallel batch, the dominant-direction frame (a rotated texture gives nearly the same
// patch), and a forest on VOPs of two synthetic surfaces classifying held-out voxels.
#include "server/semantics/vop_features.h"

#include <cmath>
#include <cstring>
#include <memory>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "server/semantics/streaming_forest.h"

namespace paintbrush::semantics {
namespace {

// Stripes of period 0.2 m across direction `d` (the colour depends on the point only).
class Stripes : public SurfaceColourSource {
 public:
  Stripes(Eigen::Vector3f direction, Eigen::Vector3f a, Eigen::Vector3f b)
      : d_(direction.normalized()), a_(a), b_(b) {}
  bool ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const override {
    const float t = 0.5f + 0.5f * std::sin(2 * std::numbers::pi_v<float> * p_W.dot(d_) / 0.2f);
    *rgb = (1 - t) * a_ + t * b_;
    return true;
  }

 private:
  Eigen::Vector3f d_, a_, b_;
};

class Uniform : public SurfaceColourSource {
 public:
  explicit Uniform(Eigen::Vector3f rgb) : rgb_(rgb) {}
  bool ColourAt(const Eigen::Vector3f&, Eigen::Vector3f* rgb) const override {
    *rgb = rgb_;
    return true;
  }

 private:
  Eigen::Vector3f rgb_;
};

TEST(RgbToLabTest, ReferenceColours) {
  EXPECT_NEAR(RgbToLab({1, 1, 1}).x(), 100.0f, 0.01f);
  EXPECT_NEAR(RgbToLab({1, 1, 1}).tail<2>().norm(), 0.0f, 0.01f);
  EXPECT_NEAR(RgbToLab({0, 0, 0}).norm(), 0.0f, 1e-4f);
  const Eigen::Vector3f red = RgbToLab({1, 0, 0});  // 53.24, 80.09, 67.20
  EXPECT_NEAR(red.x(), 53.24f, 0.05f);
  EXPECT_NEAR(red.y(), 80.09f, 0.05f);
  EXPECT_NEAR(red.z(), 67.20f, 0.05f);
}

// CIELab straight from the definition, in double precision.
Eigen::Vector3d ExactLab(const Eigen::Vector3d& rgb) {
  const auto linear = [](double c) {
    return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
  };
  const double r = linear(rgb.x()), g = linear(rgb.y()), b = linear(rgb.z());
  const double x = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b) / 0.95047;
  const double y = 0.2126729 * r + 0.7151522 * g + 0.0721750 * b;
  const double z = (0.0193339 * r + 0.1191920 * g + 0.9503041 * b) / 1.08883;
  const auto f = [](double t) {
    constexpr double d = 6.0 / 29.0;
    return t > d * d * d ? std::cbrt(t) : t / (3 * d * d) + 4.0 / 29.0;
  };
  return {116 * f(y) - 16, 500 * (f(x) - f(y)), 200 * (f(y) - f(z))};
}

TEST(RgbToLabTest, MatchesTheDefinitionOverRandomColours) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> channel(0.0, 1.0);
  double worst = 0;
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d rgb(channel(rng), channel(rng), channel(rng));
    const Eigen::Vector3d exact = ExactLab(rgb);
    worst =
        std::max(worst, (RgbToLab(rgb.cast<float>()).cast<double>() - exact).cwiseAbs().maxCoeff());
  }
  EXPECT_LT(worst, 0.01);  // Lab units; a just-noticeable difference is ~2
}

TEST(VoxelColourSourceTest, ColoursAtGivesWhatColourAtGivesPointByPoint) {
  constexpr float kVoxel = 0.04f;
  VoxelColourSource colours(kVoxel);
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> channel(0.0f, 1.0f);
  for (int x = 0; x < 40; ++x) {
    for (int y = 0; y < 40; ++y) {
      if ((x * 7 + y * 3) % 5 == 0) continue;  // holes: these points take a neighbour's colour
      colours.Set({x, y, 0}, {channel(rng), channel(rng), channel(rng)});
    }
  }
  colours.Set({3, 4, 0}, {1, 0, 0});  // a replaced colour
  EXPECT_EQ(colours.size(), 1280u);
  std::vector<Eigen::Vector3f> points;
  std::uniform_real_distribution<float> coordinate(-0.1f, 1.7f);
  for (int i = 0; i < 3000; ++i) points.emplace_back(coordinate(rng), coordinate(rng), 0.02f);
  std::vector<Eigen::Vector3f> batch(points.size());
  std::unique_ptr<bool[]> found(new bool[points.size()]);
  colours.ColoursAt(points, batch.data(), found.get());
  size_t hits = 0, misses = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    Eigen::Vector3f one;
    const bool has = colours.ColourAt(points[i], &one);
    ASSERT_EQ(found[i], has) << i;
    if (has) {
      EXPECT_EQ(batch[i], one);
      ++hits;
    } else {
      ++misses;
    }
  }
  EXPECT_GT(hits, 2000u);
  EXPECT_GT(misses, 50u);  // points beyond the filled square
  Eigen::Vector3f red;
  ASSERT_TRUE(colours.ColourAt(VoxelCentre({3, 4, 0}, kVoxel), &red));
  EXPECT_EQ(red, Eigen::Vector3f(1, 0, 0));
}

TEST(VopTest, LayoutIsPatchThenNormalThenHeightThenColumnTop) {
  VopOptions options;
  options.ground_height_m = 0.5f;
  ASSERT_TRUE(Validate(options).ok());
  const int dim = VopFeatureSize(options);
  ASSERT_EQ(dim, 13 * 13 * 3 + 5);
  const Eigen::Vector3f green(0.2f, 0.7f, 0.3f);
  std::vector<float> out(dim);
  const Eigen::Vector3f normal = Eigen::Vector3f(1, 0, 1).normalized();
  ComputeVop(Uniform(green), {{1, 2, 3}, 2 * normal}, options, out.data());
  const Eigen::Vector3f lab = RgbToLab(green);
  for (int i = 0; i < 169; ++i) {
    ASSERT_EQ(out[3 * i], lab.x());
    ASSERT_EQ(out[3 * i + 1], lab.y());
    ASSERT_EQ(out[3 * i + 2], lab.z());
  }
  EXPECT_NEAR(out[507], normal.x(), 1e-6f);
  EXPECT_NEAR(out[508], normal.y(), 1e-6f);
  EXPECT_NEAR(out[509], normal.z(), 1e-6f);
  EXPECT_NEAR(out[510], 2.5f, 1e-6f);
  EXPECT_NEAR(out[511], 3.0f, 1e-6f);  // surface everywhere above: the column top is the cap
  options.patch_size = 12;
  EXPECT_FALSE(Validate(options).ok());
  options = {};
  options.column_step_m = 0;
  EXPECT_NE(Validate(options).message().find("column_step_m"), std::string::npos);
}

// The column top walks up the surface above a point: a knee-high box's side tops out at its lid,
// a wall's at the cap, and a gap wider than column_max_gap_m (a crown above a bin) ends the walk.
TEST(VopTest, ColumnTopFollowsTheSurfaceAboveAcrossSmallGapsOnly) {
  constexpr float kVoxel = 0.04f;
  VoxelColourSource colours(kVoxel);
  const Eigen::Vector3f grey(0.5f, 0.5f, 0.5f);
  for (int z = 0; z < 28; ++z) colours.Set({0, 0, z}, grey);    // a bin's side, to 1.12 m
  for (int z = 0; z < 125; ++z) colours.Set({10, 0, z}, grey);  // a wall, to 5 m
  for (int z = 0; z < 20; ++z) colours.Set({20, 0, z}, grey);   // to 0.8 m, a 0.12 m hole,
  for (int z = 23; z < 30; ++z) colours.Set({20, 0, z}, grey);  // on to 1.2 m; 0.6 m clear,
  for (int z = 45; z < 60; ++z) colours.Set({20, 0, z}, grey);  // a crown from 1.8 m
  const VopOptions options;
  const auto top = [&](int x, int z) {
    const Eigen::Vector3f p = VoxelCentre({x, 0, z}, kVoxel);
    return ColumnTop(colours, p, p.z(), options);
  };
  EXPECT_NEAR(top(0, 2), 1.12f, 0.05f);
  EXPECT_NEAR(top(0, 25), 1.12f, 0.05f);
  EXPECT_FLOAT_EQ(top(10, 2), 3.0f);
  EXPECT_NEAR(top(20, 2), 1.2f, 0.05f);   // across the hole, not across the clear 0.6 m
  EXPECT_NEAR(top(20, 50), 2.4f, 0.05f);  // the crown's own top
  EXPECT_NEAR(top(5, 2), VoxelCentre({5, 0, 2}, kVoxel).z(), 1e-6f);       // nothing above
  EXPECT_FLOAT_EQ(ColumnTop(colours, {0, 0, 3.5f}, 3.5f, options), 3.5f);  // above the cap
}

TEST(VopTest, DeterministicAndTheBatchMatchesSingleDescriptors) {
  const Stripes source({1, 0.3f, 0}, {0.9f, 0.9f, 0.8f}, {0.1f, 0.1f, 0.2f});
  const VopOptions options;
  const size_t dim = VopFeatureSize(options);
  std::vector<SurfacePoint> points;
  for (int i = 0; i < 200; ++i) {
    points.push_back({{0.013f * i, 0.5f, 0}, Eigen::Vector3f(0.05f * (i % 7), 0, 1).normalized()});
  }
  std::vector<float> batch(points.size() * dim), again(points.size() * dim), one(dim);
  ComputeVops(source, points, options, batch.data());
  ComputeVops(source, points, options, again.data());
  EXPECT_EQ(std::memcmp(batch.data(), again.data(), batch.size() * sizeof(float)), 0);
  for (size_t i = 0; i < points.size(); i += 37) {
    ComputeVop(source, points[i], options, one.data());
    EXPECT_EQ(std::memcmp(one.data(), &batch[i * dim], dim * sizeof(float)), 0);
  }
}

// A soft edge through the origin across direction `d` (dark to light): one dominant direction.
class SoftEdge : public SurfaceColourSource {
 public:
  explicit SoftEdge(float degrees)
      : d_(std::cos(degrees * std::numbers::pi_v<float> / 180),
           std::sin(degrees * std::numbers::pi_v<float> / 180), 0) {}
  bool ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const override {
    const float t = 1 / (1 + std::exp(-p_W.dot(d_) / 0.08f));
    *rgb = Eigen::Vector3f(0.1f, 0.1f, 0.15f) + t * Eigen::Vector3f(0.8f, 0.75f, 0.6f);
    return true;
  }

 private:
  Eigen::Vector3f d_;
};

TEST(VopTest, DominantDirectionMakesARotatedTextureLookTheSame) {
  const VopOptions options;
  const int dim = VopFeatureSize(options);
  const auto descriptor = [&](float degrees) {
    std::vector<float> out(dim);
    ComputeVop(SoftEdge(degrees), {{0, 0, 0}, Eigen::Vector3f::UnitZ()}, options, out.data());
    return out;
  };
  const auto mean_l_difference = [&](const std::vector<float>& x, const std::vector<float>& y) {
    double sum = 0;
    for (int i = 0; i < 169; ++i) sum += std::abs(x[3 * i] - y[3 * i]);
    return sum / 169;
  };
  const std::vector<float> base = descriptor(0);
  for (const float degrees : {25.0f, 40.0f, 70.0f, 130.0f, 250.0f}) {
    const std::vector<float> turned = descriptor(degrees);
    const double oriented = mean_l_difference(base, turned);
    // The same texture sampled in a fixed frame: what the descriptor would see without the
    // dominant direction.
    double fixed = 0;
    Eigen::Vector3f a, b;
    for (int v = -6; v <= 6; ++v) {
      for (int u = -6; u <= 6; ++u) {
        const Eigen::Vector3f p(0.04f * u, 0.04f * v, 0);
        SoftEdge(0).ColourAt(p, &a);
        SoftEdge(degrees).ColourAt(p, &b);
        fixed += std::abs(RgbToLab(a).x() - RgbToLab(b).x()) / 169;
      }
    }
    EXPECT_LT(oriented, 1.0) << degrees << "°";  // L spans ~80 over the patch
    if (degrees >= 40) {
      EXPECT_GT(fixed, 10 * oriented) << degrees << "°";
    }
  }
}

TEST(VopTest, ForestOnVopsOfTwoSurfacesClassifiesHeldOutVoxels) {
  // Class 1: a grey road with faint noise (normal +z, height 0). Class 2: a striped, brick-red
  // facade (normal -y, heights 0.5 to 3 m). Voxels from a map-like colour grid.
  constexpr float kVoxel = 0.04f;
  VoxelColourSource colours(kVoxel);
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> noise(-0.05f, 0.05f);
  std::vector<SurfacePoint> points;
  std::vector<ClassId> labels;
  for (int y = 0; y < 60; ++y) {
    for (int x = 0; x < 100; ++x) {
      const float g = 0.4f + noise(rng);
      colours.Set({x, y, 0}, {g, g, g + 0.02f});
      points.push_back({VoxelCentre({x, y, 0}, kVoxel), Eigen::Vector3f::UnitZ()});
      labels.push_back(1);
    }
  }
  for (int z = 12; z < 75; ++z) {
    for (int x = 0; x < 100; ++x) {
      const bool mortar = z % 6 == 0 || (x + 3 * (z / 6)) % 12 == 0;
      const Eigen::Vector3f rgb = mortar ? Eigen::Vector3f(0.8f, 0.8f, 0.75f)
                                         : Eigen::Vector3f(0.6f + noise(rng), 0.25f, 0.2f);
      colours.Set({x, 61, z}, rgb);
      points.push_back({VoxelCentre({x, 61, z}, kVoxel), -Eigen::Vector3f::UnitY()});
      labels.push_back(2);
    }
  }
  const VopOptions options;
  const size_t dim = VopFeatureSize(options);
  std::vector<float> features(points.size() * dim);
  ComputeVops(colours, points, options, features.data());
  // Train on 1 voxel in 20 (a stroke's worth), test on the rest.
  StreamingForest forest(StreamingForestOptions{}, static_cast<int>(dim));
  std::vector<size_t> held_out;
  for (size_t i = 0; i < points.size(); ++i) {
    if (i % 20 == 0) {
      forest.AddExample(&features[i * dim], labels[i]);
    } else {
      held_out.push_back(i);
    }
  }
  for (int u = 0; u < 10; ++u) forest.Update();
  const ForestModel model = forest.Snapshot();
  size_t correct = 0;
  for (const size_t i : held_out) correct += model.Classify(&features[i * dim]) == labels[i];
  EXPECT_GE(static_cast<double>(correct), 0.99 * static_cast<double>(held_out.size()));
}

}  // namespace
}  // namespace paintbrush::semantics
