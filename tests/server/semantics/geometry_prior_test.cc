// The geometric expert: fitted to examples of a level class on the ground and an upright class a
// metre tall, it moves an undecided posterior to the class whose examples were there, leaves a
// confident one where the other class never was (the floor), ignores classes with too few
// examples.
#include "server/semantics/geometry_prior.h"

#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush::semantics {
namespace {

struct Examples {
  std::vector<float> heights, facings;
  std::vector<uint16_t> labels;
  void Add(float h, float f, uint16_t label) {
    heights.push_back(h);
    facings.push_back(f);
    labels.push_back(label);
  }
};

// Class 1 ("road"): level, at the ground. Classes 2 ("bin") and 3 ("wall"): upright, 0.2–1.0 m up.
Examples Street(int per_class) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0, 1);
  Examples e;
  for (int i = 0; i < per_class; ++i) {
    e.Add(0.02f * u(rng), 0.98f + 0.02f * u(rng), 1);
    e.Add(0.2f + 0.8f * u(rng), 0.1f * (u(rng) - 0.5f), 2);
    e.Add(0.2f + 0.8f * u(rng), 0.1f * (u(rng) - 0.5f), 3);
  }
  return e;
}

TEST(GeometryPriorTest, MovesUndecidedPosteriorsToWhereEachClassWas) {
  GeometryPriorOptions options;
  ASSERT_TRUE(Validate(options).ok());
  GeometryPrior prior(options);
  const Examples e = Street(200);
  prior.Fit(e.heights, e.facings, e.labels, 4);
  // Undecided between road and bin: level at the ground is road, upright at 0.6 m is bin or wall.
  std::vector<float> p = {0, 0.5f, 0.5f, 0};
  prior.Apply(0.01f, 1.0f, p);
  EXPECT_GT(p[1], 0.95f);
  p = {0, 0.5f, 0.5f, 0};
  prior.Apply(0.6f, 0.0f, p);
  EXPECT_GT(p[2], 0.95f);
  // Bin and wall were at the same heights and facings: an even posterior stays about even.
  p = {0, 0, 0.5f, 0.5f};
  prior.Apply(0.6f, 0.0f, p);
  EXPECT_NEAR(p[2], 0.5f, 0.15f);
  // Probabilities stay normalised.
  EXPECT_NEAR(p[0] + p[1] + p[2] + p[3], 1.0f, 1e-5f);
}

TEST(GeometryPriorTest, FloorKeepsAClassTheForestIsSureOf) {
  GeometryPrior prior{GeometryPriorOptions{}};
  const Examples e = Street(200);
  prior.Fit(e.heights, e.facings, e.labels, 4);
  // Upright at 0.6 m is far from every road example, yet a posterior of road alone stays road.
  std::vector<float> p = {0, 1, 0, 0};
  prior.Apply(0.6f, 0.0f, p);
  EXPECT_FLOAT_EQ(p[1], 1.0f);
  // The floor bounds the likelihood ratio: the bin is far likelier there than road, but a forest
  // all but sure of road (1 − 1e-7) keeps road.
  EXPECT_GT(prior.Likelihood(1, 0.6f, 0.0f), 0.0f);
  const float ratio = prior.Likelihood(2, 0.6f, 0.0f) / prior.Likelihood(1, 0.6f, 0.0f);
  EXPECT_GT(ratio, 10.0f);
  EXPECT_LT(ratio, 1e5f);
  p = {0, 1 - 1e-7f, 1e-7f, 0};
  prior.Apply(0.6f, 0.0f, p);
  EXPECT_GT(p[1], 0.5f);
}

TEST(GeometryPriorTest, ClassesWithFewExamplesAndEmptyPriorsChangeNothing) {
  GeometryPriorOptions options;
  options.min_examples = 50;
  GeometryPrior prior(options);
  Examples e = Street(200);
  for (int i = 0; i < 10; ++i) e.Add(5.0f, 0.0f, 4);  // a class of 10 examples only
  prior.Fit(e.heights, e.facings, e.labels, 5);
  EXPECT_FLOAT_EQ(prior.Likelihood(4, 5.0f, 0.0f), 1.0f);
  EXPECT_FLOAT_EQ(prior.Likelihood(4, 0.0f, 1.0f), 1.0f);
  std::vector<float> p = {0.2f, 0.2f, 0.2f, 0.2f, 0.2f};
  GeometryPrior().Apply(0.3f, 0.0f, p);
  for (float v : p) EXPECT_FLOAT_EQ(v, 0.2f);
}


// Height is fine on level surfaces and smoothed far more on upright ones: a facade painted at
// eye level is still likely a metre higher, a road 0.5 m up is not.
TEST(GeometryPriorTest, HeightCountsFinelyOnLevelSurfacesOnly) {
  GeometryPrior prior{GeometryPriorOptions{}};
  Examples e;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < 300; ++i) {
    e.Add(0.02f * u(rng), 1.0f, 1);                   // road
    e.Add(1.0f + 0.8f * u(rng), 0.05f * u(rng), 2);   // facade, painted 1.0–1.8 m up
  }
  prior.Fit(e.heights, e.facings, e.labels, 3);
  const float road_peak = prior.Likelihood(1, 0.01f, 1.0f);
  const float facade_peak = prior.Likelihood(2, 1.4f, 0.0f);
  EXPECT_LT(prior.Likelihood(1, 0.5f, 1.0f), 0.1f * road_peak);
  EXPECT_GT(prior.Likelihood(2, 2.8f, 0.0f), 0.3f * facade_peak);
}

TEST(GeometryPriorTest, ValidateNamesTheField) {
  GeometryPriorOptions options;
  options.floor_share = 0;
  const Status s = Validate(options);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.message().find("floor_share"), std::string::npos);
  options = {};
  options.height_bin_m = 0;
  EXPECT_NE(Validate(options).message().find("height_bin_m"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::semantics
