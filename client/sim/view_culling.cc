#include "client/sim/view_culling.h"

#include <algorithm>
#include <cmath>

namespace paintbrush::client::sim {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Primary rays have t_min = 1e-9: only the part of a box at least that deep can be hit.
constexpr double kNearZ = 1e-9;

// Whether a projection with this hull may reach tile (tx, ty): no hull edge separates the tile's
// pixels, with a pixel of margin (degenerate hulls: the rectangle alone decides). Edges shorter
// than a pixel never separate: their direction is lost to rounding when the hull also has points
// far off the image (boxes reaching behind the camera), and the hull is then not quite convex.
bool HullReachesTile(const std::vector<Eigen::Vector2d>& hull, int tx, int ty,
                     const PinholeCamera& camera) {
  if (hull.size() < 3) return true;
  const double x0 = tx * kCullTile, x1 = std::min(tx * kCullTile + kCullTile - 1, camera.width - 1);
  const double y0 = ty * kCullTile,
               y1 = std::min(ty * kCullTile + kCullTile - 1, camera.height - 1);
  for (size_t e = 0; e < hull.size(); ++e) {
    const Eigen::Vector2d& a = hull[e];
    const Eigen::Vector2d& b = hull[(e + 1) % hull.size()];
    const Eigen::Vector2d edge = b - a;
    const double one_pixel = edge.norm();  // the cross product is distance × |edge|
    if (one_pixel < 1.0) continue;
    const auto outside = [&](double x, double y) {
      return edge.x() * (y - a.y()) - edge.y() * (x - a.x()) < -one_pixel;
    };
    if (outside(x0, y0) && outside(x1, y0) && outside(x0, y1) && outside(x1, y1)) return false;
  }
  return true;
}

}  // namespace

BoxProjection ProjectBox(const Eigen::Vector3d& lo_W, const Eigen::Vector3d& hi_W,
                         const Eigen::Matrix3d& R_C_W, const Eigen::Vector3d& o_W,
                         const PinholeCamera& camera) {
  Eigen::Vector3d c[8];
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d p_W((k & 1) ? hi_W.x() : lo_W.x(), (k & 2) ? hi_W.y() : lo_W.y(),
                              (k & 4) ? hi_W.z() : lo_W.z());
    c[k] = R_C_W * (p_W - o_W);
  }
  // Pixel u looks along x = (u − cx) / fx, i.e. u = cx + fx·x.
  BoxProjection out;
  const auto add = [&](const Eigen::Vector3d& p) {
    out.points[out.count++] = Eigen::Vector2d(camera.cx + camera.fx * (p.x() / p.z()),
                                              camera.cy + camera.fy * (p.y() / p.z()));
    out.z_lo = std::min(out.z_lo, p.z());
  };
  for (int k = 0; k < 8; ++k) {
    if (c[k].z() >= kNearZ) add(c[k]);
    for (const int bit : {1, 2, 4}) {
      if (k & bit) continue;
      const Eigen::Vector3d& a = c[k];
      const Eigen::Vector3d& b = c[k | bit];
      if ((a.z() >= kNearZ) == (b.z() >= kNearZ)) continue;
      Eigen::Vector3d p = a + (kNearZ - a.z()) / (b.z() - a.z()) * (b - a);
      p.z() = kNearZ;
      add(p);
    }
  }
  return out;
}

bool CoveredPixels(const BoxProjection& projection, const PinholeCamera& camera,
                   CullCandidate* candidate) {
  double u_lo = kInf, u_hi = -kInf, v_lo = kInf, v_hi = -kInf;
  for (int k = 0; k < projection.count; ++k) {
    u_lo = std::min(u_lo, projection.points[k].x());
    u_hi = std::max(u_hi, projection.points[k].x());
    v_lo = std::min(v_lo, projection.points[k].y());
    v_hi = std::max(v_hi, projection.points[k].y());
  }
  const double u0 = std::floor(u_lo) - 1, u1 = std::ceil(u_hi) + 1;
  const double v0 = std::floor(v_lo) - 1, v1 = std::ceil(v_hi) + 1;
  if (u1 < 0 || v1 < 0 || u0 > camera.width - 1 || v0 > camera.height - 1) return false;
  candidate->u0 = static_cast<int16_t>(std::max(u0, 0.0));
  candidate->u1 = static_cast<int16_t>(std::min(u1, camera.width - 1.0));
  candidate->v0 = static_cast<int16_t>(std::max(v0, 0.0));
  candidate->v1 = static_cast<int16_t>(std::min(v1, camera.height - 1.0));
  return true;
}

std::vector<Eigen::Vector2d> ConvexHull(BoxProjection projection) {
  auto& points = projection.points;
  const int count = projection.count;
  std::sort(points.begin(), points.begin() + count, [](const auto& a, const auto& b) {
    return a.x() < b.x() || (a.x() == b.x() && a.y() < b.y());
  });
  const auto turn = [](const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                       const Eigen::Vector2d& p) {
    return (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x());
  };
  std::array<Eigen::Vector2d, 41> hull;
  int h = 0;
  for (int k = 0; k < count; ++k) {
    while (h >= 2 && turn(hull[h - 2], hull[h - 1], points[k]) <= 0) --h;
    hull[h++] = points[k];
  }
  for (int k = count - 2, lower = h + 1; k >= 0; --k) {
    while (h >= lower && turn(hull[h - 2], hull[h - 1], points[k]) <= 0) --h;
    hull[h++] = points[k];
  }
  --h;  // the last point is the first
  return {hull.begin(), hull.begin() + std::max(h, 0)};
}

void BinIntoTiles(const std::vector<CullCandidate>& visible,
                  const std::vector<std::vector<Eigen::Vector2d>>& hulls,
                  const PinholeCamera& camera, int tiles_x, int tiles_y,
                  std::vector<uint32_t>* tile_begin, std::vector<CullCandidate>* items) {
  tile_begin->assign(static_cast<size_t>(tiles_x) * tiles_y + 1, 0);
  const auto for_tiles = [&](size_t k, const auto& f) {
    const CullCandidate& c = visible[k];
    for (int ty = c.v0 / kCullTile; ty <= c.v1 / kCullTile; ++ty) {
      for (int tx = c.u0 / kCullTile; tx <= c.u1 / kCullTile; ++tx) {
        if (HullReachesTile(hulls[k], tx, ty, camera)) f(ty * tiles_x + tx);
      }
    }
  };
  std::vector<uint32_t>& begin = *tile_begin;
  for (size_t k = 0; k < visible.size(); ++k) {
    for_tiles(k, [&](int t) { ++begin[t + 1]; });
  }
  for (size_t t = 1; t < begin.size(); ++t) begin[t] += begin[t - 1];
  items->resize(begin.back());
  std::vector<uint32_t> fill(begin.begin(), begin.end() - 1);
  for (size_t k = 0; k < visible.size(); ++k) {
    for_tiles(k, [&](int t) { (*items)[fill[t]++] = visible[k]; });
  }
  for (size_t t = 0; t + 1 < begin.size(); ++t) {
    std::sort(items->begin() + begin[t], items->begin() + begin[t + 1],
              [](const CullCandidate& a, const CullCandidate& b) {
                return a.z_near < b.z_near || (a.z_near == b.z_near && a.index < b.index);
              });
  }
}

}  // namespace paintbrush::client::sim
