// Delaunay triangulation of support points: the triangles tile the convex hull exactly once.
#include "client/stereo/delaunay.h"

#include <gtest/gtest.h>

#include <cmath>

#include <opencv2/imgproc.hpp>

namespace paintbrush::client::stereo {
namespace {

double TotalArea(const std::vector<cv::Point2f>& points,
                 const std::vector<std::array<int, 3>>& triangles) {
  double area = 0;
  for (const auto& t : triangles) {
    const cv::Point2f a = points[t[0]], b = points[t[1]], c = points[t[2]];
    area += 0.5 * std::abs((b - a).cross(c - a));
  }
  return area;
}

double HullArea(const std::vector<cv::Point2f>& points) {
  std::vector<cv::Point2f> hull;
  cv::convexHull(points, hull);
  return cv::contourArea(hull);
}

TEST(StereoDelaunay, RegularGridIsTiledOnce) {
  std::vector<cv::Point2f> points;
  for (int y = 0; y < 5; ++y) {
    for (int x = 0; x < 3; ++x) points.emplace_back(20 + 30 * x, 40 + 40 * y);
  }
  const auto triangles = DelaunayTriangles(points, cv::Size(200, 300));
  EXPECT_EQ(triangles.size(), 16u);  // 2 per grid cell
  EXPECT_NEAR(TotalArea(points, triangles), HullArea(points), 1e-3);
}

TEST(StereoDelaunay, RandomPointsAreTiledOnce) {
  cv::RNG rng(3);
  std::vector<cv::Point2f> points;
  for (int i = 0; i < 2000; ++i) {
    points.emplace_back(static_cast<float>(rng.uniform(0, 640)),
                        static_cast<float>(rng.uniform(0, 480)));
  }
  points.push_back(points[10]);  // a duplicate is ignored
  const auto triangles = DelaunayTriangles(points, cv::Size(640, 480));
  // cv::Subdiv2D's outer vertices are finite, so a sliver along the hull can stay untriangulated.
  EXPECT_NEAR(TotalArea(points, triangles), HullArea(points), 1e-2 * HullArea(points));
  for (const auto& t : triangles) {
    for (const int k : t) EXPECT_NE(k, 2000);
  }
  EXPECT_TRUE(DelaunayTriangles({{1, 1}, {2, 2}}, cv::Size(10, 10)).empty());
}

}  // namespace
}  // namespace paintbrush::client::stereo
