// The procedural materials: the two-colour patterns where they must alternate, and the noise
// functions' range and determinism.
#include "client/sim/procedural_texture.h"

#include <gtest/gtest.h>

#include "client/sim/world_building.h"

namespace paintbrush::client::sim {
namespace {

const cv::Vec3b kBase{40, 80, 120}, kAccent{200, 180, 160};

Eigen::Vector3f Bgr(const cv::Vec3b& c) { return {float(c[0]), float(c[1]), float(c[2])}; }

// Albedo of a grain-free material of `pattern` (squares or stripes 0.1 m) at face point (s, t).
Eigen::Vector3f AlbedoAt(Pattern pattern, float s, float t) {
  Material m = MakeMaterial(pattern, kBase, kAccent, 0.1f);
  m.grain = false;
  TexturePoint x;
  x.s = s;
  x.t = t;
  return MaterialAlbedo(m, x);
}

TEST(ProceduralTexture, CheckerAlternatesInBothDirections) {
  // Centres of squares: (i + 0.5, j + 0.5) · 0.1 m, accent where i + j is odd.
  for (int i = -3; i < 3; ++i) {
    for (int j = -3; j < 3; ++j) {
      const Eigen::Vector3f albedo =
          AlbedoAt(Pattern::kChecker, 0.1f * (i + 0.5f), 0.1f * (j + 0.5f));
      EXPECT_EQ(albedo, Bgr(((i + j) & 1) != 0 ? kAccent : kBase)) << i << "," << j;
    }
  }
}

TEST(ProceduralTexture, StripesAlternateAcrossSOnly) {
  for (int i = -3; i < 3; ++i) {
    for (const float t : {-1.23f, 0.0f, 0.05f, 2.5f}) {
      EXPECT_EQ(AlbedoAt(Pattern::kStripes, 0.1f * (i + 0.5f), t),
                Bgr((i & 1) != 0 ? kAccent : kBase))
          << i << "," << t;
    }
  }
}

TEST(ProceduralTexture, GrainVariesTheAlbedoAroundThePattern) {
  Material m = MakeMaterial(Pattern::kStripes, kBase, kAccent, 0.1f);
  float lo = 1e9f, hi = -1e9f;
  for (int k = 0; k < 200; ++k) {
    TexturePoint x;
    x.s = 0.05f;  // one stripe (base)
    x.t = 0.013f * k;
    const float b = MaterialAlbedo(m, x).x();
    lo = std::min(lo, b);
    hi = std::max(hi, b);
  }
  EXPECT_LT(lo, kBase[0] * 0.97f);
  EXPECT_GT(hi, kBase[0] * 1.03f);
  EXPECT_GT(lo, kBase[0] * 0.8f);
  EXPECT_LT(hi, kBase[0] * 1.2f);
}

TEST(ProceduralTexture, ValueNoiseIsInTheUnitIntervalAndDeterministic) {
  for (int k = 0; k < 1000; ++k) {
    const float x = 0.37f * k - 100, y = 0.71f * k - 300;
    const float n = ValueNoise2(x, y, 5);
    EXPECT_GE(n, 0.0f);
    EXPECT_LE(n, 1.0f);
    EXPECT_EQ(n, ValueNoise2(x, y, 5));
    const float n3 = ValueNoise3(x, y, 0.1f * k, 9);
    EXPECT_GE(n3, 0.0f);
    EXPECT_LE(n3, 1.0f);
  }
  EXPECT_NE(ValueNoise2(0.5f, 0.5f, 1), ValueNoise2(0.5f, 0.5f, 2));
}

}  // namespace
}  // namespace paintbrush::client::sim
