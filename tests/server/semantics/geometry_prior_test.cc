// The geometric expert: fitted to examples of a level class on the ground, an upright class a
// metre tall and an upright class that tops out far higher, it moves an undecided posterior to
// the class whose examples were there (by height and facing, and on upright surfaces by column
// top); its floors bound it against the forest; a class with too few examples is an average one.
#include "server/semantics/geometry_prior.h"

#include <random>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush::semantics {
namespace {

struct Examples {
  std::vector<float> heights, facings, tops;
  std::vector<uint16_t> labels;
  void Add(float h, float f, uint16_t label, float top) {
    heights.push_back(h);
    facings.push_back(f);
    tops.push_back(top);
    labels.push_back(label);
  }
};

// Class 1 ("road"): level, at the ground. Classes 2 ("bin") and 3 ("wall"): upright, 0.2–1.0 m
// up; the bin's surface tops out at 1.0–1.2 m, the wall's at the 3 m cap.
Examples Street(int per_class) {
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0, 1);
  Examples e;
  for (int i = 0; i < per_class; ++i) {
    const float road = 0.02f * u(rng);
    e.Add(road, 0.98f + 0.02f * u(rng), 1, road + 0.1f);
    e.Add(0.2f + 0.8f * u(rng), 0.1f * (u(rng) - 0.5f), 2, 1.0f + 0.2f * u(rng));
    e.Add(0.2f + 0.8f * u(rng), 0.1f * (u(rng) - 0.5f), 3, 3.0f);
  }
  return e;
}

// `posterior` after the prior at (height, facing, top).
std::vector<float> Applied(const GeometryPrior& prior, std::vector<float> posterior, float height,
                           float facing, float top) {
  prior.Apply(height, facing, top, posterior);
  return posterior;
}

TEST(GeometryPriorTest, MovesUndecidedPosteriorsToWhereEachClassWas) {
  GeometryPriorOptions options;
  ASSERT_TRUE(Validate(options).ok());
  GeometryPrior prior(options);
  const Examples e = Street(200);
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  // Undecided between road and bin: level at the ground is road, upright at 0.6 m is bin or wall.
  EXPECT_GT(Applied(prior, {0, 0.5f, 0.5f, 0}, 0.01f, 1.0f, 0.11f)[1], 0.95f);
  EXPECT_GT(Applied(prior, {0, 0.5f, 0.5f, 0}, 0.6f, 0.0f, 1.1f)[2], 0.95f);
  // Bin and wall were at the same heights and facings but not the same column tops: an even
  // posterior goes to the bin where the surface tops out at 1.1 m, to the wall where it reaches
  // the cap.
  EXPECT_GT(Applied(prior, {0, 0, 0.5f, 0.5f}, 0.6f, 0.0f, 1.1f)[2], 0.95f);
  const std::vector<float> p = Applied(prior, {0, 0, 0.5f, 0.5f}, 0.6f, 0.0f, 3.0f);
  EXPECT_GT(p[3], 0.95f);
  EXPECT_NEAR(p[0] + p[1] + p[2] + p[3], 1.0f, 1e-5f);  // still a distribution
  // Without column tops, bin and wall are alike: an even posterior stays about even.
  GeometryPrior no_tops(GeometryPriorOptions{});
  no_tops.Fit(e.heights, e.facings, {}, e.labels, 4);
  EXPECT_NEAR(Applied(no_tops, {0, 0, 0.5f, 0.5f}, 0.6f, 0.0f, 1.1f)[2], 0.5f, 0.15f);
  EXPECT_FLOAT_EQ(no_tops.TopLikelihood(2, 1.1f), 1.0f);
}

// The top factor is for upright surfaces only: on level ones height already says it, and the
// two are not independent there.
TEST(GeometryPriorTest, TopCountsOnUprightSurfacesOnly) {
  GeometryPrior prior{GeometryPriorOptions{}};
  const Examples e = Street(200);
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  EXPECT_GT(prior.TopLikelihood(2, 1.1f), 10 * prior.TopLikelihood(2, 3.0f));
  EXPECT_GT(prior.TopLikelihood(3, 3.0f), 10 * prior.TopLikelihood(3, 1.1f));
  // A level surface at a bin's height: the top does not count, so bin and wall stay even.
  EXPECT_NEAR(Applied(prior, {0, 0, 0.5f, 0.5f}, 0.6f, 1.0f, 3.0f)[2], 0.5f, 0.05f);
}

// The floor on the geometric likelihoods bounds their ratio; the floor on the forest's posterior
// is what lets them overrule a forest that is sure of a class where its examples never were.
TEST(GeometryPriorTest, FloorsBoundTheExpertsAgainstEachOther) {
  const Examples e = Street(200);
  GeometryPriorOptions options;
  options.posterior_floor_share = 0;
  GeometryPrior strict(options);
  strict.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  // Upright at 0.6 m is far from every road example, yet with no posterior floor a posterior of
  // road alone stays road.
  EXPECT_FLOAT_EQ(Applied(strict, {0, 1, 0, 0}, 0.6f, 0.0f, 1.1f)[1], 1.0f);
  // The likelihood floor bounds the ratio: the bin is far likelier there than road, but a forest
  // all but sure of road (1 − 1e-7) keeps road.
  EXPECT_GT(strict.Likelihood(1, 0.6f, 0.0f), 0.0f);
  const float ratio = strict.Likelihood(2, 0.6f, 0.0f) / strict.Likelihood(1, 0.6f, 0.0f);
  EXPECT_GT(ratio, 10.0f);
  EXPECT_LT(ratio, 1e5f);
  EXPECT_GT(Applied(strict, {0, 1 - 1e-7f, 1e-7f, 0}, 0.6f, 0.0f, 1.1f)[1], 0.5f);
  // With the default posterior floor, the same sure "road" on the side of a box that tops out at
  // 1.1 m is a bin; on the ground it stays road.
  GeometryPrior prior{GeometryPriorOptions{}};
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  EXPECT_GT(Applied(prior, {0, 1, 0, 0}, 0.6f, 0.0f, 1.1f)[2], 0.5f);
  const std::vector<float> p = Applied(prior, {0, 1, 0, 0}, 0.01f, 1.0f, 0.11f);
  EXPECT_GT(p[1], 0.99f);
  EXPECT_NEAR(p[0] + p[1] + p[2] + p[3], 1.0f, 1e-5f);
}

// A class with too few examples has no model of its own: it is where the average class is.
// With no model at all, nothing changes.
TEST(GeometryPriorTest, ClassesWithFewExamplesTakeTheMeanAndEmptyPriorsChangeNothing) {
  GeometryPriorOptions options;
  options.min_examples = 50;
  GeometryPrior prior(options);
  Examples e = Street(200);
  for (int i = 0; i < 10; ++i) e.Add(5.0f, 0.0f, 4, 5.0f);  // a class of 10 examples only
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 5);
  for (const auto& [h, f] : {std::pair{5.0f, 0.0f}, {0.0f, 1.0f}, {0.6f, 0.0f}}) {
    const float mean =
        (prior.Likelihood(1, h, f) + prior.Likelihood(2, h, f) + prior.Likelihood(3, h, f)) / 3;
    EXPECT_FLOAT_EQ(prior.Likelihood(4, h, f), mean);
  }
  // Road has no upright examples, so no top model either: both take the bin's and wall's mean.
  for (float top : {0.1f, 1.1f, 3.0f, 5.0f}) {
    const float mean = 0.5f * (prior.TopLikelihood(2, top) + prior.TopLikelihood(3, top));
    EXPECT_FLOAT_EQ(prior.TopLikelihood(4, top), mean);
    EXPECT_FLOAT_EQ(prior.TopLikelihood(1, top), mean);
  }
  std::vector<float> p = {0.2f, 0.2f, 0.2f, 0.2f, 0.2f};
  GeometryPrior().Apply(0.3f, 0.0f, 1.0f, p);
  for (float v : p) EXPECT_FLOAT_EQ(v, 0.2f);
  EXPECT_FLOAT_EQ(GeometryPrior().Likelihood(1, 0.3f, 0.0f), 1.0f);
}

// Height is fine on level surfaces and smoothed far more on upright ones: a facade painted at
// eye level is still likely a metre higher, a road 0.5 m up is not.
TEST(GeometryPriorTest, HeightCountsFinelyOnLevelSurfacesOnly) {
  GeometryPrior prior{GeometryPriorOptions{}};
  Examples e;
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < 300; ++i) {
    e.Add(0.02f * u(rng), 1.0f, 1, 0.1f);                  // road
    e.Add(1.0f + 0.8f * u(rng), 0.05f * u(rng), 2, 3.0f);  // facade, painted 1.0–1.8 m up
  }
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 3);
  const float road_peak = prior.Likelihood(1, 0.01f, 1.0f);
  const float facade_peak = prior.Likelihood(2, 1.4f, 0.0f);
  EXPECT_LT(prior.Likelihood(1, 0.5f, 1.0f), 0.1f * road_peak);
  EXPECT_GT(prior.Likelihood(2, 2.8f, 0.0f), 0.3f * facade_peak);
}

// A level surface whose normal came out facing down (the gradient's sign at the edge of the
// observed band) is binned as facing up, unless unsigned_facing is off.
TEST(GeometryPriorTest, UnsignedFacingTakesDownFacingGroundForGround) {
  const Examples e = Street(200);
  GeometryPrior prior{GeometryPriorOptions{}};
  prior.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  EXPECT_FLOAT_EQ(prior.Likelihood(1, 0.01f, -0.99f), prior.Likelihood(1, 0.01f, 0.99f));
  EXPECT_GT(Applied(prior, {0, 0.5f, 0.5f, 0}, 0.01f, -0.99f, 0.11f)[1], 0.95f);
  GeometryPriorOptions options;
  options.unsigned_facing = false;
  GeometryPrior signed_prior(options);
  signed_prior.Fit(e.heights, e.facings, e.tops, e.labels, 4);
  EXPECT_LT(signed_prior.Likelihood(1, 0.01f, -0.99f),
            0.01f * signed_prior.Likelihood(1, 0.01f, 0.99f));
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
  options = {};
  options.posterior_floor_share = 1.5f;
  EXPECT_NE(Validate(options).message().find("posterior_floor_share"), std::string::npos);
  options = {};
  options.max_top_m = -2;
  EXPECT_NE(Validate(options).message().find("max_top_m"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::semantics
