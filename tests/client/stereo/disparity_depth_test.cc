// Depth from disparity (z = b·f / d) and the frame the client sends.
#include "client/stereo/disparity_depth.h"

#include <gtest/gtest.h>

#include <cmath>

namespace paintbrush::client::stereo {
namespace {

TEST(StereoDisparityDepth, DepthIsBaselineTimesFocalOverDisparity) {
  cv::Mat disparity(2, 3, CV_32F);
  disparity.at<float>(0, 0) = 10;    // 500 · 0.2 / 10 = 10 m
  disparity.at<float>(0, 1) = 25;    // 4 m
  disparity.at<float>(0, 2) = -1;    // invalid
  disparity.at<float>(1, 0) = NAN;   // invalid
  disparity.at<float>(1, 1) = 0.2f;  // below min_disparity_px
  disparity.at<float>(1, 2) = 2;     // 50 m: beyond max_depth_m
  cv::Mat confidence(2, 3, CV_32F, cv::Scalar(0.8));
  Result<DepthImage> depth = DepthFromDisparity(disparity, confidence, 500, 0.2);
  ASSERT_TRUE(depth.ok()) << depth.status().ToString();
  EXPECT_FLOAT_EQ(depth->depth_m.at<float>(0, 0), 10);
  EXPECT_FLOAT_EQ(depth->depth_m.at<float>(0, 1), 4);
  for (const auto& [v, u] : {std::pair{0, 2}, {1, 0}, {1, 1}, {1, 2}}) {
    EXPECT_EQ(depth->depth_m.at<float>(v, u), 0) << v << "," << u;
    EXPECT_EQ(depth->confidence.at<float>(v, u), 0) << v << "," << u;
  }
  EXPECT_FLOAT_EQ(depth->confidence.at<float>(0, 0), 0.8f);

  PinholeCamera camera{3, 2, 500, 500, 1, 0.5};
  Result<RgbdFrame> frame =
      StereoDepthFrame(*depth, cv::Mat(), camera, Eigen::Isometry3d::Identity(), 4, 1000);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(frame->frame_index, 4u);
  EXPECT_FLOAT_EQ(frame->depth_m.at<float>(0, 1), 4);
}

TEST(StereoDisparityDepth, BadInputsGiveErrors) {
  const cv::Mat disparity(2, 3, CV_32F, cv::Scalar(5));
  EXPECT_EQ(DepthFromDisparity(disparity, {}, 0, 0.2).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DepthFromDisparity(cv::Mat(2, 3, CV_16S), {}, 500, 0.2).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(DepthFromDisparity(disparity, cv::Mat(3, 3, CV_32F), 500, 0.2).status().code(),
            StatusCode::kInvalidFrameSize);
}

}  // namespace
}  // namespace paintbrush::client::stereo
