// The support-point matcher on synthetic pairs with exact ground truth: a fronto-parallel shift,
// a slanted plane, a textureless wall recovered by the laser prior, the laser hull's removal of
// support points, thread-count independence and the errors for bad inputs.
#include "client/stereo/support_stereo.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/core/utility.hpp>
#include <opencv2/imgproc.hpp>

#include "client/stereo/disparity_depth.h"
#include "client/stereo/laser_prior.h"

namespace paintbrush::client::stereo {
namespace {

// Seeded random texture, lightly blurred so that it is band-limited like a camera image.
cv::Mat Texture(int width, int height, uint64_t seed) {
  cv::Mat noise(height, width, CV_8U);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat out;
  cv::GaussianBlur(noise, out, cv::Size(0, 0), 1.0);
  cv::normalize(out, out, 0, 255, cv::NORM_MINMAX);
  return out;
}

SupportStereo MakeStereo(int disp_max = 31) {
  SupportStereoOptions options;
  options.disp_max = disp_max;
  Result<SupportStereo> stereo = SupportStereo::Create(options);
  EXPECT_TRUE(stereo.ok()) << stereo.status().ToString();
  return *stereo;
}

TEST(StereoSupport, FrontoParallelShiftIsExact) {
  constexpr int kShift = 7, kW = 320, kH = 240;
  const cv::Mat texture = Texture(kW + kShift, kH, 1);
  // left(u) = T(u), right(x) = T(x + k): left (u, v) shows what right shows at u − k.
  const cv::Mat left = texture(cv::Rect(0, 0, kW, kH)).clone();
  const cv::Mat right = texture(cv::Rect(kShift, 0, kW, kH)).clone();
  Result<StereoResult> result = MakeStereo().Compute(left, right);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  int checked = 0, wrong = 0;
  double max_error = 0;
  for (int v = 8; v < kH - 8; ++v) {
    for (int u = kShift + 8; u < kW - 8; ++u) {
      const float d = result->disparity.at<float>(v, u);
      ++checked;
      wrong += std::lround(d) != kShift;
      max_error = std::max(max_error, std::abs(static_cast<double>(d) - kShift));
    }
  }
  EXPECT_EQ(wrong, 0) << "of " << checked;
  EXPECT_LT(max_error, 0.25);
  EXPECT_FALSE(result->support.empty());
}

TEST(StereoSupport, SlantedPlaneWithinHalfPixel) {
  constexpr int kW = 320, kH = 240;
  // d(u, v) = 4 + 0.03·u + 0.01·v on the left image.
  const auto truth = [](double u, double v) { return 4 + 0.03 * u + 0.01 * v; };
  const cv::Mat left = Texture(kW, kH, 2);
  cv::Mat map_x(kH, kW, CV_32F), map_y(kH, kW, CV_32F);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      // The left pixel u with u − d(u) = x.
      map_x.at<float>(y, x) = static_cast<float>((x + 4 + 0.01 * y) / 0.97);
      map_y.at<float>(y, x) = static_cast<float>(y);
    }
  }
  cv::Mat right;
  cv::remap(left, right, map_x, map_y, cv::INTER_CUBIC, cv::BORDER_REFLECT);
  Result<StereoResult> result = MakeStereo().Compute(left, right);
  ASSERT_TRUE(result.ok()) << result.status().ToString();
  std::vector<double> errors;
  for (int v = 8; v < kH - 8; ++v) {
    for (int u = 24; u < kW - 24; ++u) {
      errors.push_back(std::abs(result->disparity.at<float>(v, u) - truth(u, v)));
    }
  }
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() * 95 / 100], 0.5) << "95th percentile";
  EXPECT_LT(errors[errors.size() / 2], 0.25) << "median";
}

// A textured background at disparity 5 and a uniform (textureless) wall at disparity 12.
struct WallScene {
  static constexpr int kW = 320, kH = 240, kBackground = 5, kWall = 12;
  static constexpr int kX0 = 100, kX1 = 220, kY0 = 60, kY1 = 180;  // wall on the left image
  cv::Mat left, right;
  WallScene() {
    const cv::Mat texture = Texture(kW + kBackground, kH, 3);
    left = texture(cv::Rect(0, 0, kW, kH)).clone();
    right = texture(cv::Rect(kBackground, 0, kW, kH)).clone();
    left(cv::Rect(kX0, kY0, kX1 - kX0, kY1 - kY0)).setTo(128);
    right(cv::Rect(kX0 - kWall, kY0, kX1 - kX0, kY1 - kY0)).setTo(128);
  }
  // Laser dots on the wall, 2 px inside its edges, with a little deterministic noise.
  LaserPrior Laser() const {
    LaserPrior laser;
    cv::RNG rng(9);
    for (int y = kY0 + 2; y <= kY1 - 3; y += 29) {
      for (int x = kX0 + 2; x <= kX1 - 3; x += 23) {
        laser.points.push_back({static_cast<float>(x), static_cast<float>(y),
                                static_cast<float>(kWall + rng.uniform(-0.15, 0.15))});
      }
    }
    // The far corners exactly, so that the hull covers the wall to 2 px of its edges.
    laser.points.push_back({kX1 - 3.0f, kY1 - 3.0f, kWall});
    laser.points.push_back({kX1 - 3.0f, kY0 + 2.0f, kWall});
    laser.points.push_back({kX0 + 2.0f, kY1 - 3.0f, kWall});
    return laser;
  }
};

TEST(StereoSupport, LaserPlaneRecoversTexturelessWallDepth) {
  const WallScene scene;
  const SupportStereo stereo = MakeStereo();
  constexpr double kFx = 500, kBaseline = 0.2;
  const double z_true = kFx * kBaseline / WallScene::kWall;
  const auto fraction_within_2_percent = [&](const LaserPrior* laser) {
    Result<StereoResult> result = stereo.Compute(scene.left, scene.right, laser);
    EXPECT_TRUE(result.ok()) << result.status().ToString();
    Result<DepthImage> depth =
        DepthFromDisparity(result->disparity, result->confidence, kFx, kBaseline);
    EXPECT_TRUE(depth.ok()) << depth.status().ToString();
    int good = 0, total = 0;
    for (int v = WallScene::kY0 + 6; v < WallScene::kY1 - 6; ++v) {
      for (int u = WallScene::kX0 + 6; u < WallScene::kX1 - 6; ++u) {
        ++total;
        good += std::abs(depth->depth_m.at<float>(v, u) - z_true) <= 0.02 * z_true;
      }
    }
    return static_cast<double>(good) / total;
  };
  const LaserPrior laser = scene.Laser();
  EXPECT_EQ(fraction_within_2_percent(&laser), 1.0);
  EXPECT_LT(fraction_within_2_percent(nullptr), 0.5) << "the wall should need the laser";
}

TEST(StereoSupport, SupportPointsInsideLaserHullAreRemoved) {
  const WallScene scene;
  // Laser dots over the textured background left of the wall, where ordinary support exists.
  LaserPrior laser;
  for (int y = 40; y <= 200; y += 40) {
    for (int x = 20; x <= 80; x += 30) {
      laser.points.push_back({static_cast<float>(x), static_cast<float>(y),
                              static_cast<float>(WallScene::kBackground)});
    }
  }
  SupportStereoOptions options;
  options.redundant_dist = 0;  // keep every support point of the constant-disparity background
  Result<SupportStereo> made = SupportStereo::Create(options);
  ASSERT_TRUE(made.ok());
  const SupportStereo& stereo = *made;
  Result<StereoResult> without = stereo.Compute(scene.left, scene.right);
  Result<StereoResult> with = stereo.Compute(scene.left, scene.right, &laser);
  ASSERT_TRUE(without.ok() && with.ok());
  std::vector<cv::Point2f> ordinary_without, ordinary_with;
  int lasers = 0;
  for (const SupportPoint& p : without->support) {
    if (!p.corner) ordinary_without.emplace_back(p.u, p.v);
  }
  for (const SupportPoint& p : with->support) {
    if (p.laser) {
      ++lasers;
    } else if (!p.corner) {
      ordinary_with.emplace_back(p.u, p.v);
    }
  }
  const size_t inside_before = PointsInsideLaserHull(laser, ordinary_without).size();
  EXPECT_GT(inside_before, 20u) << "the test needs support points under the hull";
  EXPECT_TRUE(PointsInsideLaserHull(laser, ordinary_with).empty());
  EXPECT_EQ(with->removed_by_laser_hull, static_cast<int>(inside_before));
  EXPECT_EQ(lasers, static_cast<int>(laser.points.size()));
  EXPECT_EQ(ordinary_with.size() + inside_before, ordinary_without.size());
  int all_laser = 0, some_laser = 0;
  for (const int n : with->triangle_laser_vertices) {
    all_laser += n == 3;
    some_laser += n == 1 || n == 2;
  }
  EXPECT_GT(all_laser, 0);
  EXPECT_GT(some_laser, 0);
  EXPECT_EQ(with->laser_components, 1);
}

TEST(StereoSupport, LaserPlaneFitRejectsOutliers) {
  std::vector<LaserPoint> points;
  std::vector<int> indices;
  for (int i = 0; i < 20; ++i) {
    const float u = 10.0f * (i % 5), v = 7.0f * (i / 5);
    points.push_back({u, v, 3 + 0.1f * u - 0.05f * v});
    indices.push_back(i);
  }
  points[3].disparity += 9;  // two gross outliers
  points[11].disparity -= 6;
  DisparityPlane plane;
  ASSERT_TRUE(FitLaserPlane(points, indices, LaserPlaneFitOptions{}, &plane));
  EXPECT_NEAR(plane.a, 0.1, 1e-6);
  EXPECT_NEAR(plane.b, -0.05, 1e-6);
  EXPECT_NEAR(plane.c, 3, 1e-5);
  EXPECT_FALSE(FitLaserPlane(points, {0, 1}, LaserPlaneFitOptions{}, &plane));
}

TEST(StereoSupport, ResultDoesNotDependOnThreadCount) {
  const WallScene scene;
  const SupportStereo stereo = MakeStereo();
  const LaserPrior laser = scene.Laser();
  const int before = cv::getNumThreads();
  cv::setNumThreads(1);
  Result<StereoResult> one = stereo.Compute(scene.left, scene.right, &laser);
  cv::setNumThreads(4);
  Result<StereoResult> four = stereo.Compute(scene.left, scene.right, &laser);
  cv::setNumThreads(before);
  ASSERT_TRUE(one.ok() && four.ok());
  EXPECT_EQ(cv::norm(one->disparity, four->disparity, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(one->confidence, four->confidence, cv::NORM_INF), 0);
}

TEST(StereoSupport, BadInputsGiveClearErrors) {
  const SupportStereo stereo = MakeStereo();
  const cv::Mat image = Texture(64, 48, 4);
  Result<StereoResult> sizes = stereo.Compute(image, Texture(60, 48, 5));
  ASSERT_FALSE(sizes.ok());
  EXPECT_EQ(sizes.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(sizes.status().message().find("64x48"), std::string::npos);
  EXPECT_NE(sizes.status().message().find("60x48"), std::string::npos);

  Result<StereoResult> empty = stereo.Compute(cv::Mat(), image);
  ASSERT_FALSE(empty.ok());
  EXPECT_EQ(empty.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(empty.status().message().find("left image is empty"), std::string::npos);

  SupportStereoOptions wide;
  wide.disp_max = 64;
  Result<SupportStereo> wide_stereo = SupportStereo::Create(wide);
  ASSERT_TRUE(wide_stereo.ok());
  Result<StereoResult> range = wide_stereo->Compute(image, image);
  ASSERT_FALSE(range.ok());
  EXPECT_EQ(range.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(range.status().message().find("64 px wide"), std::string::npos);

  Result<StereoResult> type = stereo.Compute(cv::Mat(48, 64, CV_32F, 0.0f), image);
  ASSERT_FALSE(type.ok());
  EXPECT_EQ(type.status().code(), StatusCode::kInvalidArgument);

  SupportStereoOptions bad;
  bad.beta_decr = bad.beta;
  Result<SupportStereo> bad_stereo = SupportStereo::Create(bad);
  ASSERT_FALSE(bad_stereo.ok());
  EXPECT_NE(bad_stereo.status().message().find("beta_decr"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::client::stereo
