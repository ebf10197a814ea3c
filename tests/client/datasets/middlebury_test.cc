// The Middlebury reader: on the two shared pairs (skipped when absent), where the ground truth
// must also explain the images, and on small pairs written by the tests (exact values, sizes that
// disagree, missing files).
#include "client/datasets/middlebury.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include "tests/temp_dir.h"

#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>

#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client {
namespace {

class TempDir : public paintbrush::testing::TempDir {
 public:
  TempDir() : paintbrush::testing::TempDir("middlebury_test") {}
};

struct Range {
  float min = INFINITY, max = -INFINITY;
  int known = 0, unknown = 0;
};
Range DisparityRange(const cv::Mat& disparity) {
  Range range;
  for (auto it = disparity.begin<float>(); it != disparity.end<float>(); ++it) {
    if (!std::isfinite(*it)) {
      ++range.unknown;
      continue;
    }
    ++range.known;
    range.min = std::min(range.min, *it);
    range.max = std::max(range.max, *it);
  }
  return range;
}

// Mean absolute grey difference between left(x, y) and right(x − d(x, y), y) over the pixels
// with known disparity (d = `constant` instead of the ground truth when constant ≥ 0).
double PhotometricError(const StereoPair& pair, float constant = -1) {
  cv::Mat left, right;
  cv::cvtColor(pair.left, left, cv::COLOR_BGR2GRAY);
  cv::cvtColor(pair.right, right, cv::COLOR_BGR2GRAY);
  double sum = 0;
  int count = 0;
  for (int y = 0; y < left.rows; ++y) {
    for (int x = 0; x < left.cols; ++x) {
      const float d_gt = pair.disparity_gt.at<float>(y, x);
      if (!std::isfinite(d_gt)) continue;
      const int xr = static_cast<int>(std::lround(x - (constant >= 0 ? constant : d_gt)));
      if (xr < 0) continue;
      sum += std::abs(left.at<uint8_t>(y, x) - right.at<uint8_t>(y, xr));
      ++count;
    }
  }
  return sum / std::max(count, 1);
}

TEST(Middlebury, ReadsTheSharedPairsWithPlausibleGroundTruth) {
  SKIP_WITHOUT_MIDDLEBURY(dir);
  struct Expected {
    std::string name;
    cv::Size size;
    float max_low, max_high;
  };
  for (const Expected& e : {Expected{"tsukuba", {384, 288}, 13.5f, 15.5f},
                            Expected{"venus", {434, 383}, 19.0f, 20.5f}}) {
    SCOPED_TRACE(e.name);
    Result<StereoPair> pair = ReadMiddlebury(e.name);
    ASSERT_TRUE(pair.ok()) << pair.status().ToString();
    EXPECT_EQ(pair->name, e.name);
    EXPECT_EQ(pair->left.size(), e.size);
    EXPECT_EQ(pair->right.size(), e.size);
    EXPECT_EQ(pair->disparity_gt.size(), e.size);
    EXPECT_EQ(pair->left.type(), CV_8UC3);
    EXPECT_EQ(pair->right.type(), CV_8UC3);
    EXPECT_EQ(pair->disparity_gt.type(), CV_32FC1);
    const Range range = DisparityRange(pair->disparity_gt);
    EXPECT_GE(range.min, 1.0f) << "0 is unknown in the files, never a disparity";
    EXPECT_GE(range.max, e.max_low);
    EXPECT_LE(range.max, e.max_high);
    EXPECT_EQ(range.known + range.unknown, e.size.area());
    EXPECT_EQ(CountKnownDisparities(pair->disparity_gt), range.known);
    // The ground truth explains the images: the right image shifted by it matches the left one
    // much better than unshifted or shifted by the mean disparity.
    const double with_gt = PhotometricError(*pair);
    const double with_zero = PhotometricError(*pair, 0);
    const double with_mean = PhotometricError(*pair, 0.5f * (range.min + range.max));
    EXPECT_LT(with_gt, 0.4 * with_zero);
    EXPECT_LT(with_gt, 0.6 * with_mean);
    std::printf(
        "%s: %dx%d, disparity %.3f..%.3f px, %d unknown of %d; |left - right(x - d)| "
        "%.2f grey levels with the ground truth, %.2f with d = 0, %.2f with d = %.1f\n",
        e.name.c_str(), e.size.width, e.size.height, range.min, range.max, range.unknown,
        e.size.area(), with_gt, with_zero, with_mean, 0.5f * (range.min + range.max));
  }
  // Tsukuba marks its border and occlusions as unknown; this Venus copy is dense.
  EXPECT_EQ(CountKnownDisparities(ReadMiddlebury("tsukuba")->disparity_gt), 384 * 288 - 22896);
  EXPECT_EQ(CountKnownDisparities(ReadMiddlebury("venus")->disparity_gt), 434 * 383);
}

TEST(Middlebury, ScalesIntegerGroundTruthAndMarksZeroUnknown) {
  TempDir dir;
  const cv::Mat image(4, 5, CV_8UC3, cv::Scalar(10, 20, 30));
  ASSERT_TRUE(cv::imwrite(dir.File("l.png"), image));
  ASSERT_TRUE(cv::imwrite(dir.File("r.png"), image));
  cv::Mat gt8(4, 5, CV_8UC1);
  cv::Mat gt16(4, 5, CV_16UC1);
  for (int i = 0; i < 20; ++i) {
    gt8.at<uint8_t>(i / 5, i % 5) = static_cast<uint8_t>(i * 12);
    gt16.at<uint16_t>(i / 5, i % 5) = static_cast<uint16_t>(i * 1000);
  }
  ASSERT_TRUE(cv::imwrite(dir.File("gt8.pgm"), gt8));
  ASSERT_TRUE(cv::imwrite(dir.File("gt16.png"), gt16));
  Result<StereoPair> p8 =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r.png"), dir.File("gt8.pgm"), 8);
  Result<StereoPair> p16 =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r.png"), dir.File("gt16.png"), 256);
  ASSERT_TRUE(p8.ok()) << p8.status().ToString();
  ASSERT_TRUE(p16.ok()) << p16.status().ToString();
  EXPECT_TRUE(std::isnan(p8->disparity_gt.at<float>(0, 0)));
  EXPECT_TRUE(std::isnan(p16->disparity_gt.at<float>(0, 0)));
  for (int i = 1; i < 20; ++i) {
    EXPECT_FLOAT_EQ(p8->disparity_gt.at<float>(i / 5, i % 5), i * 12 / 8.0f);
    EXPECT_FLOAT_EQ(p16->disparity_gt.at<float>(i / 5, i % 5), i * 1000 / 256.0f);
  }
  EXPECT_EQ(CountKnownDisparities(p8->disparity_gt), 19);
  EXPECT_EQ(p8->left.at<cv::Vec3b>(2, 3), cv::Vec3b(10, 20, 30)) << "BGR";

  for (double scale : {0.0, -16.0, std::nan(""), HUGE_VAL}) {
    Result<StereoPair> bad =
        ReadMiddleburyPair(dir.File("l.png"), dir.File("r.png"), dir.File("gt8.pgm"), scale);
    EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument) << scale;
  }
}

TEST(Middlebury, RefusesSizesThatDisagree) {
  TempDir dir;
  ASSERT_TRUE(cv::imwrite(dir.File("l.png"), cv::Mat(4, 5, CV_8UC3, cv::Scalar::all(1))));
  ASSERT_TRUE(cv::imwrite(dir.File("r.png"), cv::Mat(4, 6, CV_8UC3, cv::Scalar::all(1))));
  ASSERT_TRUE(cv::imwrite(dir.File("r_ok.png"), cv::Mat(4, 5, CV_8UC3, cv::Scalar::all(1))));
  ASSERT_TRUE(cv::imwrite(dir.File("gt.pgm"), cv::Mat(5, 5, CV_8UC1, cv::Scalar::all(16))));
  ASSERT_TRUE(cv::imwrite(dir.File("gt_ok.pgm"), cv::Mat(4, 5, CV_8UC1, cv::Scalar::all(16))));
  ASSERT_TRUE(cv::imwrite(dir.File("gt_rgb.png"), cv::Mat(4, 5, CV_8UC3, cv::Scalar::all(16))));

  Result<StereoPair> right =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r.png"), dir.File("gt_ok.pgm"), 16);
  EXPECT_EQ(right.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(right.status().message().find("r.png is 6x4"), std::string::npos)
      << right.status().message();
  Result<StereoPair> gt =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r_ok.png"), dir.File("gt.pgm"), 16);
  EXPECT_EQ(gt.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(gt.status().message().find("gt.pgm is 5x5"), std::string::npos)
      << gt.status().message();
  Result<StereoPair> rgb =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r_ok.png"), dir.File("gt_rgb.png"), 16);
  EXPECT_EQ(rgb.status().code(), StatusCode::kInvalidArgument);
  Result<StereoPair> ok =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("r_ok.png"), dir.File("gt_ok.pgm"), 16);
  ASSERT_TRUE(ok.ok()) << ok.status().ToString();
  EXPECT_FLOAT_EQ(ok->disparity_gt.at<float>(3, 4), 1.0f);
}

TEST(Middlebury, MissingOrUndecodableFilesAreNamed) {
  TempDir dir;
  ASSERT_TRUE(cv::imwrite(dir.File("l.png"), cv::Mat(4, 5, CV_8UC3, cv::Scalar::all(1))));
  ASSERT_TRUE(cv::imwrite(dir.File("gt.pgm"), cv::Mat(4, 5, CV_8UC1, cv::Scalar::all(16))));
  {
    std::FILE* f = std::fopen(dir.File("junk.png").c_str(), "wb");
    std::fputs("not a png", f);
    std::fclose(f);
  }
  for (const auto& [left, right, gt, named] :
       {std::tuple{"l.png", "missing_r.png", "gt.pgm", "missing_r.png"},
        std::tuple{"missing_l.png", "l.png", "gt.pgm", "missing_l.png"},
        std::tuple{"l.png", "l.png", "missing_gt.pgm", "missing_gt.pgm"}}) {
    Result<StereoPair> pair = ReadMiddleburyPair(dir.File(left), dir.File(right), dir.File(gt), 16);
    EXPECT_EQ(pair.status().code(), StatusCode::kNotFound) << named;
    EXPECT_NE(pair.status().message().find(dir.File(named)), std::string::npos)
        << pair.status().message();
  }
  Result<StereoPair> junk =
      ReadMiddleburyPair(dir.File("l.png"), dir.File("junk.png"), dir.File("gt.pgm"), 16);
  EXPECT_EQ(junk.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(junk.status().message().find("junk.png"), std::string::npos);

  Result<StereoPair> missing_root = ReadMiddlebury("tsukuba", dir.File("nowhere"));
  EXPECT_EQ(missing_root.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing_root.status().message().find(dir.File("nowhere") + "/tsukuba/im3.png"),
            std::string::npos)
      << missing_root.status().message();
  Result<StereoPair> unknown = ReadMiddlebury("cones");
  EXPECT_EQ(unknown.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(unknown.status().message().find("tsukuba, venus"), std::string::npos)
      << unknown.status().message();
}

}  // namespace
}  // namespace paintbrush::client
