#include "client/stereo/delaunay.h"

#include <opencv2/imgproc.hpp>

namespace paintbrush::client::stereo {

std::vector<std::array<int, 3>> DelaunayTriangles(const std::vector<cv::Point2f>& points,
                                                  cv::Size bounds) {
  std::vector<std::array<int, 3>> triangles;
  if (points.size() < 3) return triangles;
  // Subdiv2D's virtual outer vertices lie far outside the rectangle; a slightly larger
  // rectangle keeps points on the border valid.
  cv::Subdiv2D subdiv(cv::Rect(-1, -1, bounds.width + 2, bounds.height + 2));
  std::vector<int> index_of_vertex;  // Subdiv2D vertex id → index into points, −1 for others
  index_of_vertex.assign(4 + points.size(), -1);
  for (int i = 0; i < static_cast<int>(points.size()); ++i) {
    const cv::Point2f& p = points[i];
    if (!(p.x >= 0 && p.y >= 0 && p.x < bounds.width && p.y < bounds.height)) continue;
    const int vertex = subdiv.insert(p);
    if (vertex >= static_cast<int>(index_of_vertex.size())) index_of_vertex.resize(vertex + 1, -1);
    if (index_of_vertex[vertex] < 0) index_of_vertex[vertex] = i;
  }
  // getLeadingEdgeList gives one edge per face (its other two edges are marked as visited).
  std::vector<int> leading_edges;
  subdiv.getLeadingEdgeList(leading_edges);
  triangles.reserve(leading_edges.size());
  for (const int e0 : leading_edges) {
    const int e1 = subdiv.getEdge(e0, cv::Subdiv2D::NEXT_AROUND_LEFT);
    const int e2 = subdiv.getEdge(e1, cv::Subdiv2D::NEXT_AROUND_LEFT);
    if (subdiv.getEdge(e2, cv::Subdiv2D::NEXT_AROUND_LEFT) != e0) continue;  // not a triangle
    const int a = subdiv.edgeOrg(e0), b = subdiv.edgeOrg(e1), c = subdiv.edgeOrg(e2);
    if (a < 4 || b < 4 || c < 4) continue;  // touches a virtual outer vertex
    if (a >= static_cast<int>(index_of_vertex.size()) ||
        b >= static_cast<int>(index_of_vertex.size()) ||
        c >= static_cast<int>(index_of_vertex.size())) {
      continue;
    }
    const int ia = index_of_vertex[a], ib = index_of_vertex[b], ic = index_of_vertex[c];
    if (ia < 0 || ib < 0 || ic < 0) continue;
    triangles.push_back({ia, ib, ic});
  }
  return triangles;
}

}  // namespace paintbrush::client::stereo
