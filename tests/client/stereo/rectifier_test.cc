// The rectifier on OpenCV's chessboard calibration set (skipped when absent): after
// rectification with the calibrated maps, the board's corners lie on the same rows in both
// views, and the rectifier agrees with the calibration module's own Rectify().
#include "client/stereo/rectifier.h"

#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgcodecs.hpp>

#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client::stereo {
namespace {

const cv::Size kBoard(9, 6);

TEST(StereoRectifier, RectifiedChessboardRowsAgree) {
  SKIP_WITHOUT_CHESSBOARDS(list);
  Result<std::vector<std::pair<std::string, std::string>>> pairs = ReadStereoImageList(list);
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  Result<StereoRig> rig = CalibrateStereo(*pairs, kBoard, 1.0);
  ASSERT_TRUE(rig.ok()) << rig.status().ToString();
  Result<Rectifier> rectifier = Rectifier::Create(*rig);
  ASSERT_TRUE(rectifier.ok()) << rectifier.status().ToString();

  double sum_dy = 0, raw_sum_dy = 0;
  int corners = 0;
  for (const auto& [left_file, right_file] : *pairs) {
    const cv::Mat left = cv::imread(left_file, cv::IMREAD_GRAYSCALE);
    const cv::Mat right = cv::imread(right_file, cv::IMREAD_GRAYSCALE);
    Result<RectifiedImages> rectified = rectifier->Apply(left, right);
    ASSERT_TRUE(rectified.ok()) << rectified.status().ToString();
    // Same pixels as the calibration module's reference remap, to within interpolation.
    Result<RectifiedImages> reference = Rectify(*rig, left, right);
    ASSERT_TRUE(reference.ok());
    cv::Mat diff;
    cv::absdiff(rectified->left, reference->left, diff);
    EXPECT_LE(cv::norm(diff, cv::NORM_INF), 8) << left_file;

    const std::vector<cv::Point2f> l = FindChessboardCorners(rectified->left, kBoard);
    const std::vector<cv::Point2f> r = FindChessboardCorners(rectified->right, kBoard);
    const std::vector<cv::Point2f> raw_l = FindChessboardCorners(left, kBoard);
    const std::vector<cv::Point2f> raw_r = FindChessboardCorners(right, kBoard);
    if (l.size() != r.size() || l.empty() || raw_l.size() != raw_r.size() || raw_l.empty()) {
      continue;
    }
    for (size_t i = 0; i < l.size(); ++i) {
      sum_dy += std::abs(l[i].y - r[i].y);
      raw_sum_dy += std::abs(raw_l[i].y - raw_r[i].y);
      EXPECT_GT(l[i].x - r[i].x, 0) << "positive disparity";
    }
    corners += static_cast<int>(l.size());
    // Points: the rectified raw corners land on the corners found in the rectified image.
    const std::vector<cv::Point2f> mapped = rectifier->Points(StereoSide::kLeft, raw_l);
    for (size_t i = 0; i < l.size(); ++i) {
      EXPECT_LT(cv::norm(mapped[i] - l[i]), 1.0) << left_file << " corner " << i;
    }
  }
  ASSERT_GT(corners, 500);
  EXPECT_LT(sum_dy / corners, 0.7) << "mean row difference after rectification";
  EXPECT_GT(raw_sum_dy / corners, 2 * sum_dy / corners) << "rectification must help";

  cv::Mat small(10, 10, CV_8U);
  EXPECT_EQ(rectifier->Apply(small, small).status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_EQ(rectifier->Apply(cv::Mat(), small).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(Rectifier::Create(StereoRig{}).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::client::stereo
