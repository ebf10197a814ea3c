#include "client/stereo/support_stereo.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <numeric>

#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>

#include "client/stereo/delaunay.h"
#include "common/parallel.h"

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

namespace paintbrush::client::stereo {
namespace {

constexpr int kDescBytes = 16;
constexpr int kPriorSteps = 4;  // prior table resolution: quarter pixels

// Σ|a − b| over one 16-byte descriptor.
inline int Sad16(const uint8_t* a, const uint8_t* b) {
#if defined(__SSE2__)
  const __m128i x = _mm_sad_epu8(_mm_loadu_si128(reinterpret_cast<const __m128i*>(a)),
                                 _mm_loadu_si128(reinterpret_cast<const __m128i*>(b)));
  return _mm_cvtsi128_si32(x) + _mm_extract_epi16(x, 4);
#else
  int sum = 0;
  for (int i = 0; i < kDescBytes; ++i) sum += std::abs(int{a[i]} - int{b[i]});
  return sum;
#endif
}

// Sobel descriptors: 12 horizontal and 4 vertical 3×3-Sobel responses of a 5×5 neighbourhood
// (ELAS's layout), stored as uint8 around 128. Pixels within 2 of the border hold all 128 (no
// texture).
class Descriptors {
 public:
  // `storage` holds the descriptors (reused between calls: fresh pages cost more than the
  // matching on a virtual machine); `du16` … `dv` are scratch.
  Descriptors(const cv::Mat& grey, cv::Mat* storage, cv::Mat& du16, cv::Mat& dv16, cv::Mat& du,
              cv::Mat& dv)
      : width_(grey.cols), height_(grey.rows), data_(*storage) {
    cv::Sobel(grey, du16, CV_16S, 1, 0, 3, 1, 0, cv::BORDER_REPLICATE);
    cv::Sobel(grey, dv16, CV_16S, 0, 1, 3, 1, 0, cv::BORDER_REPLICATE);
    du16.convertTo(du, CV_8U, 0.25, 128);
    dv16.convertTo(dv, CV_8U, 0.25, 128);
    data_.create(height_, width_ * kDescBytes, CV_8U);
    for (int v : {0, 1, height_ - 2, height_ - 1}) data_.row(v).setTo(128);
    for (int v = 2; v < height_ - 2; ++v) {
      uint8_t* row = data_.ptr<uint8_t>(v);
      std::fill(row, row + 2 * kDescBytes, 128);
      std::fill(row + (width_ - 2) * kDescBytes, row + width_ * kDescBytes, 128);
    }
    const int w = width_;
    ParallelFor(cv::Range(2, height_ - 2), [&](const cv::Range& rows) {
      for (int v = rows.start; v < rows.end; ++v) {
        const uint8_t* u0 = du.ptr<uint8_t>(v - 2);
        const uint8_t* u1 = du.ptr<uint8_t>(v - 1);
        const uint8_t* u2 = du.ptr<uint8_t>(v);
        const uint8_t* u3 = du.ptr<uint8_t>(v + 1);
        const uint8_t* u4 = du.ptr<uint8_t>(v + 2);
        const uint8_t* v1 = dv.ptr<uint8_t>(v - 1);
        const uint8_t* v2 = dv.ptr<uint8_t>(v);
        const uint8_t* v3 = dv.ptr<uint8_t>(v + 1);
        uint8_t* out = data_.ptr<uint8_t>(v);
        for (int u = 2; u < w - 2; ++u) {
          uint8_t* d = out + kDescBytes * u;
          d[0] = u0[u];
          d[1] = u1[u - 2];
          d[2] = u1[u];
          d[3] = u1[u + 2];
          d[4] = u2[u - 1];
          d[5] = u2[u];
          d[6] = u2[u];
          d[7] = u2[u + 1];
          d[8] = u3[u - 2];
          d[9] = u3[u];
          d[10] = u3[u + 2];
          d[11] = u4[u];
          d[12] = v1[u];
          d[13] = v2[u - 1];
          d[14] = v2[u + 1];
          d[15] = v3[u];
        }
      }
    });
  }

  const uint8_t* At(int u, int v) const { return data_.ptr<uint8_t>(v) + kDescBytes * u; }
  // Σ|descriptor − 128|: how much texture the pixel has.
  int Texture(int u, int v) const {
    static const uint8_t kGrey[kDescBytes] = {128, 128, 128, 128, 128, 128, 128, 128,
                                              128, 128, 128, 128, 128, 128, 128, 128};
    return Sad16(At(u, v), kGrey);
  }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  int width_, height_;
  cv::Mat& data_;  // height × (16·width)
};

// Disparity of a support candidate at (u, v) of `self`, searching `other` at u − d (left image)
// or u + d (right image); −1 when it has too little texture, is ambiguous or has no match.
int SupportDisparity(const Descriptors& self, const Descriptors& other, int u, int v,
                     bool self_is_right, const SupportStereoOptions& o) {
  constexpr int kOff = 2;  // the four descriptors at (±2, ±2) and the centre
  const int w = self.width(), h = self.height();
  if (u < 2 + kOff || u >= w - 2 - kOff || v < 2 + kOff || v >= h - 2 - kOff) return -1;
  if (self.Texture(u, v) < o.support_texture) return -1;
  const uint8_t* c = self.At(u, v);
  const uint8_t* s1 = self.At(u - kOff, v - kOff);
  const uint8_t* s2 = self.At(u + kOff, v - kOff);
  const uint8_t* s3 = self.At(u - kOff, v + kOff);
  const uint8_t* s4 = self.At(u + kOff, v + kOff);
  int best = INT_MAX, second = INT_MAX, best_d = -1;
  for (int d = o.disp_min; d <= o.disp_max; ++d) {
    const int uo = self_is_right ? u + d : u - d;
    if (uo < 2 + kOff || uo >= w - 2 - kOff) continue;
    const int e = Sad16(c, other.At(uo, v)) + Sad16(s1, other.At(uo - kOff, v - kOff)) +
                  Sad16(s2, other.At(uo + kOff, v - kOff)) +
                  Sad16(s3, other.At(uo - kOff, v + kOff)) +
                  Sad16(s4, other.At(uo + kOff, v + kOff));
    if (e < best) {
      second = best;
      best = e;
      best_d = d;
    } else if (e < second) {
      second = e;
    }
  }
  if (best_d < 0 || second == INT_MAX) return -1;
  if (!(static_cast<float>(best) < o.support_ratio * static_cast<float>(second))) return -1;
  return best_d;
}

// Buffers reused by the calls of one thread (Compute allocates only its result).
struct Workspace {
  cv::Mat du16, dv16, du, dv, desc_left, desc_right;
  cv::Mat triangles_left, triangles_right;
  cv::Mat integer_left, integer_right, disparity_right, confidence_right;
};
Workspace& ThreadWorkspace() {
  thread_local Workspace workspace;
  return workspace;
}

// Left–right consistent disparities of the support candidates, on the grid of candidate_step
// pixels (−1 where there is none).
cv::Mat CandidateGrid(const Descriptors& left, const Descriptors& right,
                      const SupportStereoOptions& o) {
  const int step = o.candidate_step;
  const int gw = left.width() / step, gh = left.height() / step;
  cv::Mat grid(gh, gw, CV_32S, cv::Scalar(-1));
  ParallelFor(cv::Range(1, gh), [&](const cv::Range& rows) {
    for (int cv_ = rows.start; cv_ < rows.end; ++cv_) {
      int* row = grid.ptr<int>(cv_);
      const int v = cv_ * step;
      for (int cu = 1; cu < gw; ++cu) {
        const int u = cu * step;
        const int d = SupportDisparity(left, right, u, v, false, o);
        if (d < 0) continue;
        const int d_back = SupportDisparity(right, left, u - d, v, true, o);
        if (d_back < 0 || std::abs(d_back - d) > o.support_lr_threshold) continue;
        row[cu] = d;
      }
    }
  });
  return grid;
}

// The grid without its inconsistent points: those with too few neighbours of a similar
// disparity.
cv::Mat WithoutInconsistent(const cv::Mat& grid, const SupportStereoOptions& o) {
  const int gw = grid.cols, gh = grid.rows;
  cv::Mat consistent = grid.clone();
  const int W = o.incon_window;
  for (int y = 0; y < gh; ++y) {
    for (int x = 0; x < gw; ++x) {
      const int d = grid.at<int>(y, x);
      if (d < 0) continue;
      int support = 0;
      for (int yy = std::max(0, y - W); yy <= std::min(gh - 1, y + W); ++yy) {
        const int* row = grid.ptr<int>(yy);
        for (int xx = std::max(0, x - W); xx <= std::min(gw - 1, x + W); ++xx) {
          if (row[xx] >= 0 && std::abs(row[xx] - d) <= o.incon_threshold) ++support;
        }
      }
      if (support - 1 < o.incon_min_support) consistent.at<int>(y, x) = -1;
    }
  }
  return consistent;
}

// The grid's points as support points, without the redundant ones: those whose nearest point
// in each of the four directions has a similar disparity.
std::vector<SupportPoint> NonRedundantPoints(const cv::Mat& consistent,
                                             const SupportStereoOptions& o) {
  const int gw = consistent.cols, gh = consistent.rows;
  const int step = o.candidate_step;
  std::vector<SupportPoint> points;
  const int dx[4] = {-1, 1, 0, 0}, dy[4] = {0, 0, -1, 1};
  for (int y = 0; y < gh; ++y) {
    for (int x = 0; x < gw; ++x) {
      const int d = consistent.at<int>(y, x);
      if (d < 0) continue;
      bool redundant = o.redundant_dist > 0;
      for (int k = 0; k < 4 && redundant; ++k) {
        bool found = false;
        for (int s = 1; s <= o.redundant_dist && !found; ++s) {
          const int xx = x + s * dx[k], yy = y + s * dy[k];
          if (xx < 0 || yy < 0 || xx >= gw || yy >= gh) break;
          const int d2 = consistent.at<int>(yy, xx);
          if (d2 >= 0) {
            if (std::abs(d2 - d) <= o.redundant_threshold) found = true;
            break;  // only the nearest point in each direction counts
          }
        }
        redundant = found;
      }
      if (!redundant) {
        points.push_back({static_cast<float>(x * step), static_cast<float>(y * step),
                          static_cast<float>(d), false, false});
      }
    }
  }
  return points;
}

// Robust support points on the candidate grid (ELAS computeSupportMatches).
std::vector<SupportPoint> SupportMatches(const Descriptors& left, const Descriptors& right,
                                         const SupportStereoOptions& o) {
  const cv::Mat grid = CandidateGrid(left, right, o);
  return NonRedundantPoints(WithoutInconsistent(grid, o), o);
}

double Det3(double a, double b, double c, double d, double e, double f, double g, double h,
            double i) {
  return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
}

// Plane d = a·u + b·v + c through three points; false when degenerate.
bool TrianglePlane(const cv::Point3f& p0, const cv::Point3f& p1, const cv::Point3f& p2,
                   DisparityPlane* plane) {
  const double det = Det3(p0.x, p0.y, 1, p1.x, p1.y, 1, p2.x, p2.y, 1);
  if (std::abs(det) < 1e-9) return false;
  plane->a = Det3(p0.z, p0.y, 1, p1.z, p1.y, 1, p2.z, p2.y, 1) / det;
  plane->b = Det3(p0.x, p0.z, 1, p1.x, p1.z, 1, p2.x, p2.z, 1) / det;
  plane->c = Det3(p0.x, p0.y, p0.z, p1.x, p1.y, p1.z, p2.x, p2.y, p2.z) / det;
  return true;
}

// The prior of one image: triangles, their planes and laser levels, the per-pixel triangle and
// the support disparities per grid cell.
struct ImagePrior {
  std::vector<std::array<int, 3>> triangles;  // mixed_count mixed ones, then the laser ones
  int mixed_count = 0;
  std::vector<DisparityPlane> planes;
  std::vector<uint8_t> plane_valid;
  std::vector<uint8_t> laser_level;  // 0 none, 1 one or two laser vertices, 2 all three
  int laser_components = 0;
  explicit ImagePrior(cv::Mat& storage) : triangle_of_pixel(storage) {}
  cv::Mat& triangle_of_pixel;  // CV_32S, −1 outside every triangle (a workspace buffer)
  int cells_x = 0, cells_y = 0;
  std::vector<std::vector<int16_t>> cell_disparities;
};

struct Vertex {
  cv::Point3f p;         // (u, v, d) in this image
  int laser_index = -1;  // into the laser points, −1 for ordinary and corner points
};

void RasteriseTriangle(const cv::Point2f& a, const cv::Point2f& b, const cv::Point2f& c, int id,
                       cv::Mat* out) {
  const float ymin = std::min({a.y, b.y, c.y}), ymax = std::max({a.y, b.y, c.y});
  const int v0 = std::max(0, static_cast<int>(std::ceil(ymin)));
  const int v1 = std::min(out->rows - 1, static_cast<int>(std::floor(ymax)));
  const cv::Point2f e[3][2] = {{a, b}, {b, c}, {c, a}};
  for (int v = v0; v <= v1; ++v) {
    float xl = INFINITY, xr = -INFINITY;
    for (const auto& edge : e) {
      const cv::Point2f& p = edge[0];
      const cv::Point2f& q = edge[1];
      if ((v < std::min(p.y, q.y)) || (v > std::max(p.y, q.y))) continue;
      float x;
      if (p.y == q.y) {
        xl = std::min({xl, p.x, q.x});
        xr = std::max({xr, p.x, q.x});
        continue;
      }
      x = p.x + (q.x - p.x) * (static_cast<float>(v) - p.y) / (q.y - p.y);
      xl = std::min(xl, x);
      xr = std::max(xr, x);
    }
    const int u0 = std::max(0, static_cast<int>(std::ceil(xl - 1e-4f)));
    const int u1 = std::min(out->cols - 1, static_cast<int>(std::floor(xr + 1e-4f)));
    int* row = out->ptr<int>(v);
    for (int u = u0; u <= u1; ++u) row[u] = id;
  }
}

int Find(std::vector<int>* parent, int i) {
  while ((*parent)[i] != i) i = (*parent)[i] = (*parent)[(*parent)[i]];
  return i;
}

// The plane and laser level of every triangle; the all-laser triangles (from mixed_count on)
// are joined into connected groups in `parent` (union–find over the vertices).
void TrianglePlanes(const std::vector<Vertex>& vertices, ImagePrior* prior,
                    std::vector<int>* parent) {
  const size_t nt = prior->triangles.size();
  prior->planes.resize(nt);
  prior->plane_valid.assign(nt, 0);
  prior->laser_level.assign(nt, 0);
  parent->resize(vertices.size());
  std::iota(parent->begin(), parent->end(), 0);
  for (size_t t = 0; t < nt; ++t) {
    const auto& tri = prior->triangles[t];
    prior->plane_valid[t] = TrianglePlane(vertices[tri[0]].p, vertices[tri[1]].p,
                                          vertices[tri[2]].p, &prior->planes[t]);
    int lasers = 0;
    for (const int k : tri) lasers += vertices[k].laser_index >= 0;
    prior->laser_level[t] = lasers == 3 ? 2 : (lasers > 0 ? 1 : 0);
    if (static_cast<int>(t) >= prior->mixed_count) {
      (*parent)[Find(parent, tri[1])] = Find(parent, tri[0]);
      (*parent)[Find(parent, tri[2])] = Find(parent, tri[0]);
    }
  }
}

// One RANSAC plane of the laser points per connected group of all-laser triangles, which all
// the group's triangles then share (in the right image: the plane in right-image coordinates).
void LaserGroupPlanes(const std::vector<Vertex>& vertices, const std::vector<LaserPoint>& laser,
                      bool right_image, const SupportStereoOptions& o, std::vector<int>* parent,
                      ImagePrior* prior) {
  const size_t nt = prior->triangles.size();
  std::vector<std::vector<int>> members(vertices.size());    // root → laser indices
  std::vector<std::vector<int>> triangles(vertices.size());  // root → triangles
  std::vector<uint8_t> added(vertices.size(), 0);
  for (size_t t = prior->mixed_count; t < nt; ++t) {
    const int root = Find(parent, prior->triangles[t][0]);
    triangles[root].push_back(static_cast<int>(t));
    for (const int k : prior->triangles[t]) {
      if (!added[k]) {
        added[k] = 1;
        members[root].push_back(vertices[k].laser_index);
      }
    }
  }
  for (size_t root = 0; root < vertices.size(); ++root) {
    if (triangles[root].empty()) continue;
    DisparityPlane plane;
    if (!FitLaserPlane(laser, members[root], o.laser_plane, &plane)) continue;
    if (right_image) {
      // d = a·(u_r + d) + b·v + c  ⇒  d = (a·u_r + b·v + c) / (1 − a).
      const double k = 1.0 - plane.a;
      if (std::abs(k) < 1e-6) continue;
      plane = {plane.a / k, plane.b / k, plane.c / k};
    }
    ++prior->laser_components;
    for (const int t : triangles[root]) {
      prior->planes[t] = plane;
      prior->plane_valid[t] = 1;
    }
  }
}

// Support disparities (±1) per grid cell, from the points of the cell and its neighbours.
void CellDisparities(const std::vector<Vertex>& vertices, cv::Size size,
                     const SupportStereoOptions& o, ImagePrior* prior) {
  const int gs = o.grid_size;
  prior->cells_x = (size.width + gs - 1) / gs;
  prior->cells_y = (size.height + gs - 1) / gs;
  const int nd = o.disp_max - o.disp_min + 1;
  std::vector<uint8_t> marks(static_cast<size_t>(prior->cells_x) * prior->cells_y * nd, 0);
  for (const Vertex& vertex : vertices) {
    const int cx = std::clamp(static_cast<int>(vertex.p.x) / gs, 0, prior->cells_x - 1);
    const int cy = std::clamp(static_cast<int>(vertex.p.y) / gs, 0, prior->cells_y - 1);
    const int d = static_cast<int>(std::lround(vertex.p.z));
    const int r = o.grid_neighbourhood;
    for (int y = std::max(0, cy - r); y <= std::min(prior->cells_y - 1, cy + r); ++y) {
      for (int x = std::max(0, cx - r); x <= std::min(prior->cells_x - 1, cx + r); ++x) {
        uint8_t* cell = &marks[(static_cast<size_t>(y) * prior->cells_x + x) * nd];
        for (int dd = d - 1; dd <= d + 1; ++dd) {
          if (dd >= o.disp_min && dd <= o.disp_max) cell[dd - o.disp_min] = 1;
        }
      }
    }
  }
  prior->cell_disparities.resize(static_cast<size_t>(prior->cells_x) * prior->cells_y);
  for (size_t c = 0; c < prior->cell_disparities.size(); ++c) {
    for (int k = 0; k < nd; ++k) {
      if (marks[c * nd + k])
        prior->cell_disparities[c].push_back(static_cast<int16_t>(k + o.disp_min));
    }
  }
}

// Builds the prior of one image from its vertices. `mixed`: the Delaunay triangles of all
// vertices, or null to triangulate here (the right image passes the left image's, whose
// topology it shares). `laser_triangles`: the triangulation of the laser vertices alone; they
// are drawn last, so that inside the laser hull the prior comes from the laser planes even
// where the mixed triangulation links laser points to ordinary points just outside the hull.
ImagePrior BuildPrior(const std::vector<Vertex>& vertices, cv::Size size,
                      const std::vector<std::array<int, 3>>* mixed,
                      const std::vector<std::array<int, 3>>& laser_triangles,
                      const std::vector<LaserPoint>& laser, bool right_image,
                      const SupportStereoOptions& o, cv::Mat* triangle_of_pixel) {
  ImagePrior prior(*triangle_of_pixel);
  std::vector<cv::Point2f> xy(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) xy[i] = {vertices[i].p.x, vertices[i].p.y};
  prior.triangles = mixed != nullptr ? *mixed : DelaunayTriangles(xy, size);
  prior.mixed_count = static_cast<int>(prior.triangles.size());
  prior.triangles.insert(prior.triangles.end(), laser_triangles.begin(), laser_triangles.end());
  std::vector<int> parent;
  TrianglePlanes(vertices, &prior, &parent);
  if (!laser.empty()) LaserGroupPlanes(vertices, laser, right_image, o, &parent, &prior);
  // The triangle of every pixel: the laser triangles, drawn last, win inside the laser hull.
  prior.triangle_of_pixel.create(size, CV_32S);
  prior.triangle_of_pixel.setTo(-1);
  for (size_t t = 0; t < prior.triangles.size(); ++t) {
    if (!prior.plane_valid[t]) continue;
    const auto& tri = prior.triangles[t];
    RasteriseTriangle(xy[tri[0]], xy[tri[1]], xy[tri[2]], static_cast<int>(t),
                      &prior.triangle_of_pixel);
  }
  CellDisparities(vertices, size, o, &prior);
  return prior;
}

// −log(γ + exp(−δ² / 2σ²)) + log γ, divided by the matching weight, at quarter-pixel δ.
std::vector<int> PriorTable(float beta, const SupportStereoOptions& o) {
  std::vector<int> table(kPriorSteps * (o.prior_radius + 2) + 1);
  for (size_t i = 0; i < table.size(); ++i) {
    const double delta = static_cast<double>(i) / kPriorSteps;
    const double p = -std::log(o.gamma + std::exp(-delta * delta / (2.0 * o.sigma * o.sigma))) +
                     std::log(o.gamma);
    table[i] = static_cast<int>(std::lround(p / beta));
  }
  return table;
}

struct DenseMaps {
  cv::Mat disparity;   // CV_32F, −1 invalid
  cv::Mat integer;     // CV_16S, −1 invalid
  cv::Mat confidence;  // CV_32F
};

// The matching energy of one pixel of `self` (ELAS eq. 8): β·SAD (in units of β), plus the
// prior's term inside the band [band_lo, band_hi] around the triangle plane's μ.
struct PixelEnergy {
  const Descriptors& other;
  const uint8_t* desc;  // the pixel's descriptor
  int u, v, width;
  bool self_is_right;
  double mu = 0;
  int band_lo = 1, band_hi = 0;  // empty
  const std::vector<int>& table;
  const SupportStereoOptions& o;

  // Energy at disparity d; INT_MAX when the match falls outside the other image.
  int operator()(int d) const {
    const int uo = self_is_right ? u + d : u - d;
    if (d < o.disp_min || d > o.disp_max || uo < 2 || uo >= width - 2) return INT_MAX;
    int e = Sad16(desc, other.At(uo, v));
    if (d >= band_lo && d <= band_hi) {
      const int k = static_cast<int>(std::abs(d - mu) * kPriorSteps + 0.5);
      e += table[std::min<size_t>(k, table.size() - 1)];
    }
    return e;
  }
};

// The candidate disparities of a pixel and their energies: the prior band, then (outside
// all-laser triangles, and in the right image only with right_grid_candidates) the support
// disparities of its grid cell. Returns their number.
int Candidates(const PixelEnergy& energy, const ImagePrior& prior, int cell_row, bool full_laser,
               const SupportStereoOptions& o, int* cand_d, int* cand_e) {
  int n = 0;
  for (int d = energy.band_lo; d <= energy.band_hi; ++d) {
    const int e = energy(d);
    if (e == INT_MAX) continue;
    cand_d[n] = d;
    cand_e[n++] = e;
  }
  if (!full_laser && (!energy.self_is_right || o.right_grid_candidates)) {
    const int cell_col = std::min(energy.u / o.grid_size, prior.cells_x - 1);
    for (const int16_t d : prior.cell_disparities[cell_row * prior.cells_x + cell_col]) {
      if (d >= energy.band_lo && d <= energy.band_hi) continue;
      const int e = energy(d);
      if (e == INT_MAX) continue;
      cand_d[n] = d;
      cand_e[n++] = e;
    }
  }
  return n;
}

// The candidate of least energy (the smaller disparity on ties), refined by a parabola through
// its neighbours' energies; the confidence grows with the gap to the best candidate at least
// 2 px away.
void WinnerTakesAll(const PixelEnergy& energy, const int* cand_d, const int* cand_e, int n,
                    const SupportStereoOptions& o, float* disparity, int16_t* integer,
                    float* confidence) {
  int best = 0;
  for (int i = 1; i < n; ++i) {
    if (cand_e[i] < cand_e[best] || (cand_e[i] == cand_e[best] && cand_d[i] < cand_d[best])) {
      best = i;
    }
  }
  const int d1 = cand_d[best], e1 = cand_e[best];
  int e2 = INT_MAX;
  for (int i = 0; i < n; ++i) {
    if (std::abs(cand_d[i] - d1) >= 2) e2 = std::min(e2, cand_e[i]);
  }
  float d_out = static_cast<float>(d1);
  if (o.subpixel) {
    const int em = energy(d1 - 1), ep = energy(d1 + 1);
    if (em != INT_MAX && ep != INT_MAX) {
      const double denom = static_cast<double>(em) - 2.0 * e1 + ep;
      if (denom > 0) {
        const double offset = std::clamp((em - ep) / (2.0 * denom), -0.5, 0.5);
        d_out = static_cast<float>(d1 + offset);
      }
    }
  }
  *disparity = d_out;
  *integer = static_cast<int16_t>(d1);
  *confidence = e2 == INT_MAX ? 0.5f
                              : static_cast<float>(1.0 - std::exp(-(static_cast<double>(e2) - e1) /
                                                                  o.confidence_scale));
}

// Dense matching of every pixel of `self` (ELAS computeDisparity with the laser weights), into
// `maps` (allocated when empty or of another size).
void DenseMatch(const Descriptors& self, const Descriptors& other, const ImagePrior& prior,
                bool self_is_right, const SupportStereoOptions& o, DenseMaps& maps) {
  const int w = self.width(), h = self.height();
  maps.disparity.create(h, w, CV_32F);
  maps.integer.create(h, w, CV_16S);
  maps.confidence.create(h, w, CV_32F);
  const float beta_partial = o.beta - o.partial_decr_fraction * o.beta_decr;
  const std::vector<int> tables[3] = {PriorTable(o.beta, o), PriorTable(beta_partial, o),
                                      PriorTable(o.beta - o.beta_decr, o)};
  const int nd = o.disp_max - o.disp_min + 1;
  ParallelFor(cv::Range(0, h), [&](const cv::Range& rows) {
    std::vector<int> cand_d(nd + 2 * o.prior_radius + 3), cand_e(cand_d.size());
    for (int v = rows.start; v < rows.end; ++v) {
      const int* tri_row = prior.triangle_of_pixel.ptr<int>(v);
      float* out = maps.disparity.ptr<float>(v);
      int16_t* out_int = maps.integer.ptr<int16_t>(v);
      float* conf = maps.confidence.ptr<float>(v);
      const int cell_row = std::min(v / o.grid_size, prior.cells_y - 1);
      for (int u = 0; u < w; ++u) {
        out[u] = -1;
        out_int[u] = -1;
        conf[u] = 0;
        const int t = tri_row[u];
        const int level = t >= 0 ? prior.laser_level[t] : 0;
        const bool full_laser = level == 2;
        if (!full_laser && self.Texture(u, v) < o.match_texture) continue;
        PixelEnergy energy{other, self.At(u, v), u, v, w, self_is_right, 0, 1, 0, tables[level], o};
        if (t >= 0) {
          energy.mu = prior.planes[t].At(u, v);
          const int centre = static_cast<int>(std::floor(energy.mu + 0.5));
          energy.band_lo = std::max(o.disp_min, centre - o.prior_radius);
          energy.band_hi = std::min(o.disp_max, centre + o.prior_radius);
        }
        const int n =
            Candidates(energy, prior, cell_row, full_laser, o, cand_d.data(), cand_e.data());
        if (n == 0) continue;
        WinnerTakesAll(energy, cand_d.data(), cand_e.data(), n, o, &out[u], &out_int[u], &conf[u]);
      }
    }
  });
}

// Fills invalid runs of at most `max_width` pixels between two valid ones, along rows (columns
// when `vertical`): the mean when the ends agree within 3 px, else the smaller (background).
void InterpolateGaps(cv::Mat* disparity, cv::Mat* filled, int max_width, bool vertical) {
  const int lines = vertical ? disparity->cols : disparity->rows;
  const int length = vertical ? disparity->rows : disparity->cols;
  for (int l = 0; l < lines; ++l) {
    const auto at = [&](int i) -> float& {
      return vertical ? disparity->at<float>(i, l) : disparity->at<float>(l, i);
    };
    int last_valid = -1;
    for (int i = 0; i < length; ++i) {
      if (at(i) < 0) continue;
      if (last_valid >= 0 && i - last_valid > 1 && i - last_valid - 1 <= max_width) {
        const float a = at(last_valid), b = at(i);
        const float value = std::abs(a - b) < 3 ? 0.5f * (a + b) : std::min(a, b);
        for (int k = last_valid + 1; k < i; ++k) {
          at(k) = value;
          (vertical ? filled->at<uint8_t>(k, l) : filled->at<uint8_t>(l, k)) = 1;
        }
      }
      last_valid = i;
    }
  }
}

// Fills every invalid run along rows with the smaller of its two ends (or the one end it has),
// then whatever is left along columns.
void FillAllGaps(cv::Mat* disparity, cv::Mat* filled) {
  for (int pass = 0; pass < 2; ++pass) {
    const bool vertical = pass == 1;
    const int lines = vertical ? disparity->cols : disparity->rows;
    const int length = vertical ? disparity->rows : disparity->cols;
    for (int l = 0; l < lines; ++l) {
      const auto at = [&](int i) -> float& {
        return vertical ? disparity->at<float>(i, l) : disparity->at<float>(l, i);
      };
      int last_valid = -1;
      for (int i = 0; i <= length; ++i) {
        if (i < length && at(i) < 0) continue;
        if (i - last_valid > 1) {
          float value = -1;
          if (last_valid >= 0 && i < length) {
            value = std::min(at(last_valid), at(i));
          } else if (last_valid >= 0) {
            value = at(last_valid);
          } else if (i < length) {
            value = at(i);
          }
          if (value >= 0) {
            for (int k = last_valid + 1; k < i; ++k) {
              at(k) = value;
              (vertical ? filled->at<uint8_t>(k, l) : filled->at<uint8_t>(l, k)) = 1;
            }
          }
        }
        last_valid = i;
      }
    }
  }
}

// INVALID_ARGUMENT / INVALID_FRAME_SIZE for a pair that Compute() does not take.
Status CheckPair(const cv::Mat& left, const cv::Mat& right, const SupportStereoOptions& o) {
  if (left.empty() || right.empty()) {
    return Status(
        StatusCode::kInvalidArgument,
        std::string("stereo: the ") + (left.empty() ? "left" : "right") + " image is empty");
  }
  for (const cv::Mat* image : {&left, &right}) {
    if (image->type() != CV_8UC1 && image->type() != CV_8UC3) {
      return Status(StatusCode::kInvalidArgument,
                    "stereo: images must be 8-bit grey (CV_8UC1) or BGR (CV_8UC3), got type " +
                        std::to_string(image->type()));
    }
  }
  if (left.size() != right.size()) {
    return Status(StatusCode::kInvalidFrameSize,
                  "stereo: left image is " + std::to_string(left.cols) + "x" +
                      std::to_string(left.rows) + " but right image is " +
                      std::to_string(right.cols) + "x" + std::to_string(right.rows));
  }
  const int w = left.cols, h = left.rows;
  if (w < 16 || h < 16) {
    return Status(StatusCode::kInvalidArgument, "stereo: images must be at least 16x16, got " +
                                                    std::to_string(w) + "x" + std::to_string(h));
  }
  if (o.disp_max >= w) {
    return Status(StatusCode::kInvalidArgument,
                  "stereo: disparity range " + std::to_string(o.disp_min) + ".." +
                      std::to_string(o.disp_max) + " does not fit images " + std::to_string(w) +
                      " px wide (disp_max must be below the width)");
  }
  return Status::Ok();
}

// The laser points inside the image with a disparity in the range (and a match in the right
// image).
LaserPrior UsableLaserPoints(const LaserPrior* laser, cv::Size size,
                             const SupportStereoOptions& o) {
  LaserPrior usable;
  if (laser == nullptr) return usable;
  const int w = size.width, h = size.height;
  for (const LaserPoint& p : laser->points) {
    if (p.u >= 0 && p.v >= 0 && p.u <= w - 1 && p.v <= h - 1 && p.disparity >= o.disp_min &&
        p.disparity <= o.disp_max && p.u - p.disparity >= 0) {
      usable.points.push_back(p);
    }
  }
  return usable;
}

// The laser points join the support, and the ordinary points inside their hull leave it.
// `laser_index`: per support point, its index into the laser points (−1 for ordinary ones).
// Returns the number of ordinary points removed.
int AddLaserSupport(const LaserPrior& laser, std::vector<SupportPoint>* support,
                    std::vector<int>* laser_index) {
  laser_index->assign(support->size(), -1);
  if (laser.points.empty()) return 0;
  std::vector<cv::Point2f> pixels(support->size());
  for (size_t i = 0; i < support->size(); ++i) pixels[i] = {(*support)[i].u, (*support)[i].v};
  const std::vector<int> inside = PointsInsideLaserHull(laser, pixels);
  std::vector<uint8_t> drop(support->size(), 0);
  for (const int i : inside) drop[i] = 1;
  std::vector<SupportPoint> kept;
  for (size_t i = 0; i < support->size(); ++i) {
    if (!drop[i]) kept.push_back((*support)[i]);
  }
  *support = std::move(kept);
  laser_index->assign(support->size(), -1);
  for (size_t k = 0; k < laser.points.size(); ++k) {
    const LaserPoint& p = laser.points[k];
    support->push_back({p.u, p.v, p.disparity, true, false});
    laser_index->push_back(static_cast<int>(k));
  }
  return static_cast<int>(inside.size());
}

// The triangulation vertices of the left image: every support point, then (with add_corners)
// the four image corners, which carry the disparity of the nearest support point and are also
// appended to `support`.
std::vector<Vertex> LeftVertices(const std::vector<int>& laser_index, cv::Size size,
                                 const SupportStereoOptions& o,
                                 std::vector<SupportPoint>* support) {
  const auto nearest_disparity = [&](float u, float v) {
    float best = INFINITY, d = 0;
    for (const SupportPoint& p : *support) {
      if (p.corner) continue;
      const float dist = (p.u - u) * (p.u - u) + (p.v - v) * (p.v - v);
      if (dist < best) {
        best = dist;
        d = p.d;
      }
    }
    return d;
  };
  std::vector<Vertex> vertices;
  for (size_t i = 0; i < support->size(); ++i) {
    const SupportPoint& p = (*support)[i];
    vertices.push_back({{p.u, p.v, p.d}, laser_index[i]});
  }
  if (o.add_corners) {
    const int w = size.width, h = size.height;
    const float cu[4] = {0, static_cast<float>(w - 1), 0, static_cast<float>(w - 1)};
    const float cv_[4] = {0, 0, static_cast<float>(h - 1), static_cast<float>(h - 1)};
    std::vector<SupportPoint> corners;
    for (int k = 0; k < 4; ++k) {
      const float dl = nearest_disparity(cu[k], cv_[k]);
      vertices.push_back({{cu[k], cv_[k], dl}, -1});
      corners.push_back({cu[k], cv_[k], dl, false, true});
    }
    support->insert(support->end(), corners.begin(), corners.end());
  }
  return vertices;
}

// The laser points' own triangulation (indices into `vertices`), without triangles of
// over-long edges (which would join separate strokes into one plane).
std::vector<std::array<int, 3>> LaserTriangles(const std::vector<Vertex>& vertices, cv::Size size,
                                               const SupportStereoOptions& o) {
  std::vector<std::array<int, 3>> laser_triangles;
  std::vector<int> vertex_of;
  std::vector<cv::Point2f> dots;
  for (size_t k = 0; k < vertices.size(); ++k) {
    if (vertices[k].laser_index < 0) continue;
    vertex_of.push_back(static_cast<int>(k));
    dots.emplace_back(vertices[k].p.x, vertices[k].p.y);
  }
  const float max_edge2 = o.laser_max_edge_px * o.laser_max_edge_px;
  for (const auto& tri : DelaunayTriangles(dots, size)) {
    bool short_edges = true;
    for (int e = 0; e < 3; ++e) {
      const cv::Point2f d = dots[tri[e]] - dots[tri[(e + 1) % 3]];
      short_edges &= d.dot(d) <= max_edge2;
    }
    if (short_edges) {
      laser_triangles.push_back({vertex_of[tri[0]], vertex_of[tri[1]], vertex_of[tri[2]]});
    }
  }
  return laser_triangles;
}

// Left–right check: the right image is matched with its own prior (the left image's triangles
// with every vertex moved to u − d; ELAS triangulates the right points anew, sharing the
// topology saves a triangulation and differs only where triangles fold over at occlusions, which
// this check removes), and left pixels whose match disagrees by more than lr_threshold are
// invalidated.
void LeftRightCheck(const Descriptors& desc_left, const Descriptors& desc_right,
                    const std::vector<Vertex>& left_vertices, const ImagePrior& prior_left,
                    const std::vector<std::array<int, 3>>& laser_triangles, const LaserPrior& laser,
                    const SupportStereoOptions& o, Workspace& ws, DenseMaps& dense_left) {
  const int w = desc_left.width(), h = desc_left.height();
  std::vector<Vertex> right_vertices = left_vertices;
  for (Vertex& vertex : right_vertices) vertex.p.x -= vertex.p.z;
  const std::vector<std::array<int, 3>> mixed(
      prior_left.triangles.begin(), prior_left.triangles.begin() + prior_left.mixed_count);
  const ImagePrior prior_right = BuildPrior(right_vertices, cv::Size(w, h), &mixed, laser_triangles,
                                            laser.points, true, o, &ws.triangles_right);
  DenseMaps dense_right{ws.disparity_right, ws.integer_right, ws.confidence_right};
  DenseMatch(desc_right, desc_left, prior_right, true, o, dense_right);
  ws.disparity_right = dense_right.disparity;
  ws.integer_right = dense_right.integer;
  ws.confidence_right = dense_right.confidence;
  ParallelFor(cv::Range(0, h), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      const int16_t* dl = dense_left.integer.ptr<int16_t>(v);
      const int16_t* dr = dense_right.integer.ptr<int16_t>(v);
      float* out = dense_left.disparity.ptr<float>(v);
      float* conf = dense_left.confidence.ptr<float>(v);
      for (int u = 0; u < w; ++u) {
        if (dl[u] < 0) continue;
        const int ur = u - dl[u];
        if (ur < 0 || dr[ur] < 0 || std::abs(dr[ur] - dl[u]) > o.lr_threshold) {
          out[u] = -1;
          conf[u] = 0;
        }
      }
    }
  });
}

// Small segments: OpenCV's speckle filter on 1/16-pixel fixed point; removed pixels become
// invalid.
void RemoveSpeckles(const SupportStereoOptions& o, cv::Mat* disparity, cv::Mat* confidence) {
  const int w = disparity->cols, h = disparity->rows;
  cv::Mat fixed(h, w, CV_16S);
  for (int v = 0; v < h; ++v) {
    const float* d = disparity->ptr<float>(v);
    int16_t* f = fixed.ptr<int16_t>(v);
    for (int u = 0; u < w; ++u)
      f[u] = d[u] < 0 ? -16 : static_cast<int16_t>(std::lround(d[u] * 16));
  }
  cv::filterSpeckles(fixed, -16, o.speckle_size, std::max(1.0, 16.0 * o.speckle_similarity));
  for (int v = 0; v < h; ++v) {
    const int16_t* f = fixed.ptr<int16_t>(v);
    float* d = disparity->ptr<float>(v);
    float* c = confidence->ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      if (f[u] == -16 && d[u] >= 0) {
        d[u] = -1;
        c[u] = 0;
      }
    }
  }
}

// Gap interpolation, the 3×3 median (of valid pixels with a valid median) and the filling of
// all remaining gaps; filled pixels get filled_confidence, invalid ones 0.
void FillAndSmooth(const SupportStereoOptions& o, cv::Mat* disparity, cv::Mat* confidence) {
  const int w = disparity->cols, h = disparity->rows;
  cv::Mat filled(h, w, CV_8U, cv::Scalar(0));
  if (o.ipol_gap_width > 0) {
    InterpolateGaps(disparity, &filled, o.ipol_gap_width, false);
    InterpolateGaps(disparity, &filled, o.ipol_gap_width, true);
  }
  if (o.median) {
    cv::Mat smoothed;
    cv::medianBlur(*disparity, smoothed, 3);
    for (int v = 0; v < h; ++v) {
      const float* s = smoothed.ptr<float>(v);
      float* d = disparity->ptr<float>(v);
      for (int u = 0; u < w; ++u) {
        if (d[u] >= 0 && s[u] >= 0) d[u] = s[u];
      }
    }
  }
  if (o.fill_all_gaps) FillAllGaps(disparity, &filled);
  for (int v = 0; v < h; ++v) {
    const uint8_t* f = filled.ptr<uint8_t>(v);
    const float* d = disparity->ptr<float>(v);
    float* c = confidence->ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      if (d[u] < 0) {
        c[u] = 0;
      } else if (f[u]) {
        c[u] = o.filled_confidence;
      }
    }
  }
}

}  // namespace

std::string SupportStereoOptions::Check() const {
  if (disp_min < 0) return "disp_min must be ≥ 0";
  if (disp_max <= disp_min) return "disp_max must be above disp_min";
  if (disp_max > 30000) return "disp_max must be ≤ 30000";
  if (candidate_step < 1) return "candidate_step must be ≥ 1";
  if (!(support_ratio > 0 && support_ratio <= 1)) return "support_ratio must be in (0, 1]";
  if (support_lr_threshold < 0) return "support_lr_threshold must be ≥ 0";
  if (incon_window < 0 || incon_threshold < 0 || incon_min_support < 0) {
    return "incon_window, incon_threshold and incon_min_support must be ≥ 0";
  }
  if (redundant_dist < 0 || redundant_threshold < 0) {
    return "redundant_dist and redundant_threshold must be ≥ 0";
  }
  if (!(beta > 0)) return "beta must be positive";
  if (!(beta_decr >= 0 && beta_decr < beta)) return "beta_decr must be in [0, beta)";
  if (!(partial_decr_fraction >= 0 && partial_decr_fraction <= 1)) {
    return "partial_decr_fraction must be in [0, 1]";
  }
  if (!(gamma > 0) || !(sigma > 0)) return "gamma and sigma must be positive";
  if (prior_radius < 0 || prior_radius > 64) return "prior_radius must be in 0..64";
  if (grid_size < 1) return "grid_size must be ≥ 1";
  if (grid_neighbourhood < 0) return "grid_neighbourhood must be ≥ 0";
  if (speckle_size < 0 || !(speckle_similarity >= 0)) {
    return "speckle_size and speckle_similarity must be ≥ 0";
  }
  if (ipol_gap_width < 0) return "ipol_gap_width must be ≥ 0";
  if (!(filled_confidence >= 0 && filled_confidence <= 1)) {
    return "filled_confidence must be in [0, 1]";
  }
  if (!(confidence_scale > 0)) return "confidence_scale must be positive";
  if (!(laser_max_edge_px > 0)) return "laser_max_edge_px must be positive";
  if (laser_plane.ransac_iterations < 1 || !(laser_plane.inlier_threshold_px > 0)) {
    return "laser_plane needs ransac_iterations ≥ 1 and a positive inlier_threshold_px";
  }
  return "";
}

Result<SupportStereo> SupportStereo::Create(const SupportStereoOptions& options) {
  if (std::string error = options.Check(); !error.empty()) {
    return Status(StatusCode::kInvalidArgument, "support stereo options: " + error);
  }
  return SupportStereo(options);
}

Result<StereoResult> SupportStereo::Compute(const cv::Mat& left_in, const cv::Mat& right_in,
                                            const LaserPrior* laser_in) const {
  const SupportStereoOptions& o = options_;
  if (Status s = CheckPair(left_in, right_in, o); !s.ok()) return s;
  cv::Mat left = left_in, right = right_in;
  if (left.channels() == 3) cv::cvtColor(left_in, left, cv::COLOR_BGR2GRAY);
  if (right.channels() == 3) cv::cvtColor(right_in, right, cv::COLOR_BGR2GRAY);

  // Descriptors and support points, with the laser points.
  Workspace& ws = ThreadWorkspace();
  const Descriptors desc_left(left, &ws.desc_left, ws.du16, ws.dv16, ws.du, ws.dv);
  const Descriptors desc_right(right, &ws.desc_right, ws.du16, ws.dv16, ws.du, ws.dv);
  StereoResult result;
  std::vector<SupportPoint> support = SupportMatches(desc_left, desc_right, o);
  const LaserPrior laser = UsableLaserPoints(laser_in, left.size(), o);
  std::vector<int> laser_index;
  result.removed_by_laser_hull = AddLaserSupport(laser, &support, &laser_index);
  if (support.empty()) {
    return Status(StatusCode::kInvalidArgument,
                  "stereo: no support point could be matched (images without texture, or a "
                  "disparity range that misses the scene)");
  }

  // The prior of the left image, and dense matching under it.
  const std::vector<Vertex> left_vertices = LeftVertices(laser_index, left.size(), o, &support);
  const std::vector<std::array<int, 3>> laser_triangles =
      LaserTriangles(left_vertices, left.size(), o);
  const ImagePrior prior_left = BuildPrior(left_vertices, left.size(), nullptr, laser_triangles,
                                           laser.points, false, o, &ws.triangles_left);
  DenseMaps dense_left;  // disparity and confidence become the result
  dense_left.integer = ws.integer_left;
  DenseMatch(desc_left, desc_right, prior_left, false, o, dense_left);
  ws.integer_left = dense_left.integer;
  if (o.lr_threshold >= 0) {
    LeftRightCheck(desc_left, desc_right, left_vertices, prior_left, laser_triangles, laser, o, ws,
                   dense_left);
  }

  // Post-processing.
  cv::Mat disparity = dense_left.disparity;
  cv::Mat confidence = dense_left.confidence;
  if (o.speckle_size > 0) RemoveSpeckles(o, &disparity, &confidence);
  FillAndSmooth(o, &disparity, &confidence);

  result.disparity = disparity;
  result.confidence = confidence;
  result.support = std::move(support);
  result.triangles = prior_left.triangles;
  result.triangle_laser_vertices.resize(prior_left.triangles.size());
  for (size_t t = 0; t < prior_left.triangles.size(); ++t) {
    int n = 0;
    for (const int k : prior_left.triangles[t]) n += left_vertices[k].laser_index >= 0;
    result.triangle_laser_vertices[t] = n;
  }
  result.laser_components = prior_left.laser_components;
  return result;
}

}  // namespace paintbrush::client::stereo
