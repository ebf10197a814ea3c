// Delaunay triangulation of the support points (the piecewise-planar disparity prior of the
// support-point stereo matcher). Built on cv::Subdiv2D; returns vertex indices, not coordinates.
#pragma once

#include <array>
#include <vector>

#include <opencv2/core.hpp>

namespace paintbrush::client::stereo {

// Triangles of the Delaunay triangulation of `points` (indices into `points`, counter-clockwise
// in image coordinates is not guaranteed). Points must lie in [0, bounds.width) ×
// [0, bounds.height); points outside and exact duplicates are ignored (the first of equal points
// is used). Fewer than three distinct points give no triangles. Thread safe.
std::vector<std::array<int, 3>> DelaunayTriangles(const std::vector<cv::Point2f>& points,
                                                  cv::Size bounds);

}  // namespace paintbrush::client::stereo
