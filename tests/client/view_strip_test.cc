#include "client/view_strip.h"

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

namespace paintbrush::client {
namespace {

constexpr int kW = 40, kH = 30;

// View number `i` is a flat grey of level i (distinct for the first views).
cv::Mat View(int i) { return cv::Mat(kH, kW, CV_8UC3, cv::Scalar(i, i, i)); }

// The grey of the tile `k` (0-based) of the strip, below the label.
int TileGrey(const cv::Mat& strip, const std::vector<int>& bars, int k) {
  int x = 0;
  for (int j = 0; j < k; ++j) x += kW + bars[j];
  return strip.at<cv::Vec3b>(kH - 2, x + kW / 2)[0];
}

// Views before and after a correction, in order, with a wider bar where the correction was.
TEST(ViewStripTest, ShowsTheViewsAroundTheNewestCompleteCorrection) {
  ViewStrip strip;
  const std::string path = ::testing::TempDir() + "/view_strip.png";
  EXPECT_EQ(strip.Write(path).code(), StatusCode::kNotFound);
  int i = 0;
  for (; i < 15; ++i) strip.AddView(View(i));
  strip.MarkCorrection();  // after view 14
  for (; i < 50; ++i) {
    if (i == 20) strip.MarkCorrection();  // still collecting the first: passed over
    strip.AddView(View(i));
  }
  strip.MarkCorrection();  // after view 49, never completed: the first one stays shown
  strip.AddView(View(50));
  ASSERT_TRUE(strip.complete());
  ASSERT_TRUE(strip.Write(path).ok());
  const cv::Mat png = cv::imread(path, cv::IMREAD_COLOR);
  const std::vector<int> bars = {2, 8, 2, 2, 2};  // the wide bar between -1 and +1
  ASSERT_EQ(png.cols, 6 * kW + 16);
  ASSERT_EQ(png.rows, kH);
  // Offsets -10, -1, +1, +5, +10, +20 from the correction after view 14.
  const int expected[] = {5, 14, 15, 19, 24, 34};
  for (int k = 0; k < 6; ++k) EXPECT_EQ(TileGrey(png, bars, k), expected[k]) << "tile " << k;
}

}  // namespace
}  // namespace paintbrush::client
