#include "client/laser/dot_tracker.h"

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <algorithm>
#include <climits>
#include <cmath>
#include <optional>
#include <string>

#include <opencv2/imgproc.hpp>

namespace paintbrush::client::laser {
namespace {

cv::Rect Clip(const cv::Rect& roi, const cv::Mat& image) {
  return roi & cv::Rect(0, 0, image.cols, image.rows);
}

cv::Rect Around(const Eigen::Vector2d& centre, int radius) {
  const int u = static_cast<int>(std::lround(centre.x()));
  const int v = static_cast<int>(std::lround(centre.y()));
  return {u - radius, v - radius, 2 * radius + 1, 2 * radius + 1};
}

// Median grey level of an 8-bit region, from its histogram (of every other row and column in
// large regions: the background level, not an exact statistic, is what is needed).
double Median(const cv::Mat& region) {
  int histogram[256] = {};
  const int step = region.rows * region.cols > 4096 ? 2 : 1;
  int n = 0;
  for (int v = 0; v < region.rows; v += step) {
    const uchar* row = region.ptr<uchar>(v);
    for (int u = 0; u < region.cols; u += step) {
      ++histogram[row[u]];
      ++n;
    }
  }
  const int half = (n + 1) / 2;
  int count = 0;
  for (int g = 0; g < 256; ++g) {
    count += histogram[g];
    if (count >= half) return g;
  }
  return 255;
}

// A dot is round-ish: its box is not a long streak.
bool RoundIsh(const cv::Rect& box) {
  return std::max(box.width, box.height) <= 3 * std::min(box.width, box.height) + 2;
}

// Sum of an 8-bit region's values.
double RegionSum(const cv::Mat& ir, const cv::Rect& r) {
  uint64_t sum = 0;
  for (int v = r.y; v < r.y + r.height; ++v) {
    const uchar* row = ir.ptr<uchar>(v);
    for (int u = r.x; u < r.x + r.width; ++u) sum += row[u];
  }
  return static_cast<double>(sum);
}

// Mean of the 3 px wide ring around `box` (image coordinates), or `fallback` if there is none.
// Plain loops: the boxes are a few pixels, where cv::sum's dispatch costs more than the sum.
double RingMean(const cv::Mat& ir, const cv::Rect& box, double fallback) {
  const cv::Rect outer = Clip(cv::Rect(box.x - 3, box.y - 3, box.width + 6, box.height + 6), ir);
  const cv::Rect inner = box & outer;
  const double outer_sum = RegionSum(ir, outer), inner_sum = RegionSum(ir, inner);
  const double ring_pixels = static_cast<double>(outer.area() - inner.area());
  return ring_pixels > 0 ? (outer_sum - inner_sum) / ring_pixels : fallback;
}

// An 8-connected component of the pixels of a region above a threshold.
struct Component {
  int area = 0;
  cv::Rect box;    // in region coordinates
  cv::Point peak;  // its brightest pixel, the first in raster order among equals
  int peak_value = -1;
  // The unlit pixels around it (8-neighbours of its pixels, once per lit neighbour).
  int64_t border_sum = 0;
  int border_count = 0;
};

// The 8-connected components of the pixels of `region` brighter than `threshold` (as
// cv::threshold's THRESH_BINARY on 8-bit images: value > floor(threshold)), in raster order of
// their first pixel; with `seed`, only the one containing it (none if it is not lit), grown no
// further once it has more than `max_area` pixels.
// Sequential flood fill: the lit pixels are few (the laser dot, a few glints), so visiting only
// them is cheaper than OpenCV's labelling of the whole region through its thread pool.
std::vector<Component> LitComponents(const cv::Mat& region, double threshold,
                                     const cv::Point* seed = nullptr, int max_area = INT_MAX) {
  std::vector<Component> components;
  const int t = static_cast<int>(std::floor(threshold));
  const int w = region.cols, h = region.rows;
  const auto lit = [&](int u, int v) { return region.ptr<uchar>(v)[u] > t; };
  std::vector<uint8_t> seen;
  std::vector<cv::Point> stack;
  const auto grow = [&](int u0, int v0) {
    if (seen.empty()) seen.assign(static_cast<size_t>(w) * h, 0);
    Component c;
    int x0 = u0, y0 = v0, x1 = u0, y1 = v0;
    seen[static_cast<size_t>(v0) * w + u0] = 1;
    stack.assign(1, cv::Point(u0, v0));
    while (!stack.empty() && c.area <= max_area) {
      const cv::Point p = stack.back();
      stack.pop_back();
      ++c.area;
      x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y),
      y1 = std::max(y1, p.y);
      const int value = region.ptr<uchar>(p.y)[p.x];
      if (value > c.peak_value ||
          (value == c.peak_value && (p.y < c.peak.y || (p.y == c.peak.y && p.x < c.peak.x)))) {
        c.peak_value = value;
        c.peak = p;
      }
      for (int v = std::max(0, p.y - 1); v <= std::min(h - 1, p.y + 1); ++v) {
        for (int u = std::max(0, p.x - 1); u <= std::min(w - 1, p.x + 1); ++u) {
          uint8_t& s = seen[static_cast<size_t>(v) * w + u];
          if (s) continue;
          if (lit(u, v)) {
            s = 1;
            stack.emplace_back(u, v);
          } else {
            c.border_sum += region.ptr<uchar>(v)[u];
            ++c.border_count;
          }
        }
      }
    }
    c.box = cv::Rect(x0, y0, x1 - x0 + 1, y1 - y0 + 1);
    components.push_back(c);
  };
  if (seed != nullptr) {
    if (seed->x >= 0 && seed->y >= 0 && seed->x < w && seed->y < h && lit(seed->x, seed->y)) {
      grow(seed->x, seed->y);
    }
    return components;
  }
  for (int v = 0; v < h; ++v) {
    const uchar* row = region.ptr<uchar>(v);
    uchar brightest = 0;  // most rows have no lit pixel: one vectorised pass rules them out
    for (int u = 0; u < w; ++u) brightest = std::max(brightest, row[u]);
    if (brightest <= t) continue;
    for (int u = 0; u < w; ++u) {
      if (row[u] > t && (seen.empty() || !seen[static_cast<size_t>(v) * w + u])) grow(u, v);
    }
  }
  return components;
}

// The edge test (DotTrackerOptions::min_edge_ratio) of a component lit above `threshold` on
// `background`.
bool SharpEdged(const Component& c, double threshold, double background,
                const DotTrackerOptions& options) {
  if (c.area < 12 || c.border_count == 0) return false;  // a few pixels say little
  // A saturated blob hides its contrast: the least edge excess is that of the brightest dot
  // (the sharpest Gaussian to light this area).
  const double contrast = (c.peak_value >= 255 ? options.max_dot_grey : c.peak_value) - background;
  const double above = std::floor(threshold) + 1 - background;  // the lit pixels' least excess
  if (!(above > 0 && contrast > above)) return false;
  // A Gaussian of this contrast lit over this area: r² = A / π = 2σ² ln(contrast / above).
  const double r2 = c.area / M_PI;
  const double two_sigma2 = r2 / std::log(contrast / above);
  const double r = std::sqrt(r2) + 0.7;  // the border pixels' typical distance from the centre
  const double expected = contrast * std::exp(-r * r / two_sigma2);
  if (expected < options.min_edge_excess_grey) return false;  // indistinguishable from noise
  const double observed = static_cast<double>(c.border_sum) / c.border_count - background;
  return observed < options.min_edge_ratio * expected;
}

// The whole of component `c` of the region `roi` of `ir` (lit above `threshold`), its box and
// peak in image coordinates: `c` itself, or, when it touches an edge of `roi` inside the image,
// where it may be a piece of a larger blob (a streak across a thin epipolar band or a window, a
// lit window pane), its extent up to kMargin px further, grown no further than `max_area`.
std::optional<Component> Whole(const cv::Mat& ir, const cv::Rect& roi, const Component& c,
                               double threshold, int max_area) {
  const cv::Rect& box = c.box;
  const bool cut = (roi.x > 0 && box.x == 0) || (roi.y > 0 && box.y == 0) ||
                   (roi.x + roi.width < ir.cols && box.x + box.width == roi.width) ||
                   (roi.y + roi.height < ir.rows && box.y + box.height == roi.height);
  Component whole = c;
  whole.box += roi.tl();
  whole.peak += roi.tl();
  if (!cut) return whole;
  constexpr int kMargin = 48;
  const cv::Rect around = Clip(cv::Rect(whole.box.x - kMargin, whole.box.y - kMargin,
                                        box.width + 2 * kMargin, box.height + 2 * kMargin),
                               ir);
  const cv::Point seed = whole.peak - around.tl();
  const std::vector<Component> grown = LitComponents(ir(around), threshold, &seed, max_area);
  if (grown.empty()) return std::nullopt;
  whole = grown[0];
  whole.box += around.tl();
  whole.peak += around.tl();
  return whole;
}

// The brightest pixel within 2 px of `start` (the first in raster order among equals).
cv::Point BrightestNear(const cv::Mat& ir, const Eigen::Vector2d& start) {
  int pu = static_cast<int>(std::lround(start.x())), pv = static_cast<int>(std::lround(start.y()));
  const cv::Rect near = Clip(Around(start, 2), ir);
  double best = -1;
  for (int v = near.y; v < near.y + near.height; ++v) {
    for (int u = near.x; u < near.x + near.width; ++u) {
      if (ir.at<uchar>(v, u) > best) {
        best = ir.at<uchar>(v, u);
        pu = u;
        pv = v;
      }
    }
  }
  return {pu, pv};
}

// A saturated core's middle, not its first pixel in raster order (a near dot's core is several
// pixels across); `p` itself when it is not saturated.
cv::Point MiddleOfSaturatedCore(const cv::Mat& ir, const cv::Point& p) {
  if (ir.at<uchar>(p.y, p.x) != 255) return p;
  const cv::Rect core = Clip(Around(Eigen::Vector2d(p.x, p.y), 8), ir);
  double n = 0, su = 0, sv = 0;
  for (int v = core.y; v < core.y + core.height; ++v) {
    for (int u = core.x; u < core.x + core.width; ++u) {
      if (ir.at<uchar>(v, u) < 255) continue;
      ++n;
      su += u;
      sv += v;
    }
  }
  return {static_cast<int>(std::lround(su / n)), static_cast<int>(std::lround(sv / n))};
}

// The excess of a window's pixels over the background `bg`: its sum, first moments and maximum.
struct ExcessMoments {
  double sw = 0, su = 0, sv = 0, peak = 0;
};
ExcessMoments Excess(const cv::Mat& ir, const cv::Rect& window, double bg) {
  ExcessMoments m;
  for (int v = window.y; v < window.y + window.height; ++v) {
    for (int u = window.x; u < window.x + window.width; ++u) {
      const double w = std::max(0.0, ir.at<uchar>(v, u) - bg);
      m.sw += w;
      m.su += w * u;
      m.sv += w * v;
      m.peak = std::max(m.peak, w);
    }
  }
  return m;
}

// A Gaussian spot: u, v, amplitude, σ, background.
using Gaussian = Eigen::Matrix<double, 5, 1>;

// Sum of squared residuals of the Gaussian `q` over the unsaturated pixels of `window` (their
// number in `used`); with H and g, also the Gauss-Newton system (JᵀJ and Jᵀr).
double GaussianCost(const cv::Mat& ir, const cv::Rect& window, const Gaussian& q,
                    Eigen::Matrix<double, 5, 5>* H, Gaussian* g, int* used) {
  double sum = 0;
  if (H != nullptr) {
    H->setZero();
    g->setZero();
  }
  *used = 0;
  const double s2 = q(3) * q(3);
  for (int v = window.y; v < window.y + window.height; ++v) {
    for (int u = window.x; u < window.x + window.width; ++u) {
      const double value = ir.at<uchar>(v, u);
      if (value >= 255) continue;
      const double du = u - q(0), dv = v - q(1);
      const double d2 = du * du + dv * dv;
      const double e = std::exp(-0.5 * d2 / s2);
      const double residual = q(4) + q(2) * e - value;
      sum += residual * residual;
      ++*used;
      if (H == nullptr) continue;
      Gaussian J;
      J << q(2) * e * du / s2, q(2) * e * dv / s2, e, q(2) * e * d2 / (s2 * q(3)), 1.0;
      *H += J * J.transpose();
      *g += J * residual;
    }
  }
  return sum;
}

// Least-squares (Levenberg-Marquardt) fit of the Gaussian `p` to the unsaturated pixels of
// `window`, from `p` as given; false, `p` untouched, when too few pixels are unsaturated.
bool FitGaussian(const cv::Mat& ir, const cv::Rect& window, Gaussian* p) {
  int used = 0;
  Eigen::Matrix<double, 5, 5> H;
  Gaussian g;
  double current = GaussianCost(ir, window, *p, &H, &g, &used);
  if (used < 8) return false;
  double lambda = 1e-3;
  for (int it = 0; it < 15; ++it) {
    Eigen::Matrix<double, 5, 5> A = H;
    A.diagonal() *= 1 + lambda;
    const Gaussian step = -A.ldlt().solve(g);
    if (!step.allFinite()) break;
    const Gaussian trial = *p + step;
    int trial_used = 0;
    if (trial(3) <= 0.2) {
      lambda *= 10;
      continue;
    }
    const double trial_cost = GaussianCost(ir, window, trial, nullptr, nullptr, &trial_used);
    if (trial_cost < current) {
      *p = trial;
      lambda = std::max(1e-6, lambda * 0.3);
      current = GaussianCost(ir, window, *p, &H, &g, &used);
      if (step.head<2>().norm() < 1e-4) break;
    } else {
      lambda *= 10;
      if (lambda > 1e6) break;
    }
  }
  return true;
}

}  // namespace

Status DotTrackerOptions::Validate() const {
  const auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "DotTrackerOptions: " + what);
  };
  if (!(init_rect_fraction > 0 && init_rect_fraction <= 1)) {
    return bad("init_rect_fraction must be in (0, 1]");
  }
  if (window_radius_px < 2 || max_window_radius_px < window_radius_px) {
    return bad("need 2 ≤ window_radius_px ≤ max_window_radius_px");
  }
  if (redetect_radius_px < 2 || redetect_growth_px < 0 ||
      max_redetect_radius_px < redetect_radius_px) {
    return bad("need 2 ≤ redetect_radius_px ≤ max_redetect_radius_px, redetect_growth_px ≥ 0");
  }
  if (max_redetect_frames < 0) return bad("max_redetect_frames must be ≥ 0");
  if (!(min_contrast_grey > 0 && alpha > 0 && alpha < 1 && threshold_fraction > 0 &&
        threshold_fraction < 1)) {
    return bad("need min_contrast_grey > 0 and alpha, threshold_fraction in (0, 1)");
  }
  if (!(dot_sigma_1m_px > 0 && dot_sigma_min_px > 0 && max_blob_factor > 0)) {
    return bad("dot_sigma_1m_px, dot_sigma_min_px and max_blob_factor must be positive");
  }
  if (!(min_profile_ratio >= 0)) return bad("min_profile_ratio must be ≥ 0");
  if (!(min_edge_ratio >= 0 && min_edge_ratio <= 1)) return bad("min_edge_ratio must be in [0, 1]");
  if (!(min_edge_excess_grey > 0)) return bad("min_edge_excess_grey must be positive");
  if (!(max_dot_grey >= 255)) return bad("max_dot_grey must be at least 255");
  if (!(accel_noise_px_s2 > 0 && measurement_noise_px > 0)) {
    return bad("accel_noise_px_s2 and measurement_noise_px must be positive");
  }
  return Status::Ok();
}

DotTracker::DotTracker(const DotTrackerOptions& options) : options_(options) {}

void DotTracker::Reset() {
  state_ = saved_state_ = DotState::kIdle;
  track_found_ = false;
  has_stamp_ = false;
  missed_ = 0;
  expected_depth_m_ = 3.0;
}

void DotTracker::ForceRedetect() {
  if (state_ == DotState::kTracking) state_ = DotState::kRedetecting;
}

double DotTracker::SigmaAt(double depth_m) const {
  return std::max(options_.dot_sigma_min_px, options_.dot_sigma_1m_px / std::max(depth_m, 1e-3));
}

double DotTracker::ExpectedSigma() const {
  // Before any triangulation assume a near dot (the largest): size tests stay permissive.
  return SigmaAt(std::max(expected_depth_m_, 0.3));
}

int DotTracker::MaxBlobArea() const { return MaxDotArea(std::max(expected_depth_m_, 0.3)); }

int DotTracker::MaxDotArea(double depth_m) const {
  const double sigma = SigmaAt(depth_m);
  return static_cast<int>(options_.max_blob_factor * 2 * M_PI * sigma * sigma) + 6;
}

bool DotTracker::DotProfile(const cv::Mat& ir, const cv::Point& peak, double background) const {
  // At the border the profile is incomplete: no evidence against a dot.
  if (peak.x < 1 || peak.y < 1 || peak.x >= ir.cols - 1 || peak.y >= ir.rows - 1) return true;
  const auto excess = [&](int u, int v) { return std::max(0.0, ir.at<uchar>(v, u) - background); };
  const double centre = excess(peak.x, peak.y);
  if (centre <= 0) return false;
  const double across = excess(peak.x - 1, peak.y) + excess(peak.x + 1, peak.y);
  const double down = excess(peak.x, peak.y - 1) + excess(peak.x, peak.y + 1);
  return std::min(across, down) >= options_.min_profile_ratio * centre;
}

int DotTracker::MinDotArea(double depth_m, double contrast) const {
  const double sigma = SigmaAt(depth_m);
  if (contrast <= options_.min_contrast_grey) return 0;
  // A Gaussian of σ and this peak is above the threshold within r² = 2σ² ln(peak / threshold);
  // a third of that area, less 2 px for noise and sampling.
  const double area = 2 * M_PI * sigma * sigma * std::log(contrast / options_.min_contrast_grey);
  return std::max(0, static_cast<int>(area / 3) - 2);
}

void DotTracker::Initialise(const Eigen::Vector2d& z) {
  x_ << z.x(), z.y(), 0, 0;
  const double r2 = options_.measurement_noise_px * options_.measurement_noise_px;
  const double v0 = 600.0;  // px/s: the pointer may already be moving fast
  P_ = Eigen::Vector4d(r2, r2, v0 * v0, v0 * v0).asDiagonal();
}

void DotTracker::Predict(double dt) {
  Eigen::Matrix4d F = Eigen::Matrix4d::Identity();
  F(0, 2) = F(1, 3) = dt;
  const double q = options_.accel_noise_px_s2 * options_.accel_noise_px_s2;
  Eigen::Matrix4d Q = Eigen::Matrix4d::Zero();
  for (int a = 0; a < 2; ++a) {
    Q(a, a) = q * dt * dt * dt * dt / 4;
    Q(a, a + 2) = Q(a + 2, a) = q * dt * dt * dt / 2;
    Q(a + 2, a + 2) = q * dt * dt;
  }
  x_ = F * x_;
  P_ = F * P_ * F.transpose() + Q;
}

void DotTracker::Correct(const Eigen::Vector2d& z) {
  Eigen::Matrix<double, 2, 4> H = Eigen::Matrix<double, 2, 4>::Zero();
  H(0, 0) = H(1, 1) = 1;
  const Eigen::Matrix2d S = H * P_ * H.transpose() + options_.measurement_noise_px *
                                                         options_.measurement_noise_px *
                                                         Eigen::Matrix2d::Identity();
  const Eigen::Matrix<double, 4, 2> K = P_ * H.transpose() * S.inverse();
  x_ += K * (z - H * x_);
  P_ = (Eigen::Matrix4d::Identity() - K * H) * P_;
}

std::vector<DotTracker::Blob> DotTracker::FindDots(const cv::Mat& ir, cv::Rect roi, bool precise,
                                                   int max_area) const {
  std::vector<Blob> dots;
  roi = Clip(roi, ir);
  if (roi.width < 3 || roi.height < 3) return dots;
  const cv::Mat region = ir(roi);
  const double background = Median(region);
  const double threshold = background + options_.min_contrast_grey;
  for (const Component& component : LitComponents(region, threshold)) {
    const int area = component.area;
    if (area > max_area) continue;
    const cv::Rect& box = component.box;  // in `region` coordinates
    if (!RoundIsh(box)) continue;
    const double peak = component.peak_value;
    const cv::Point peak_at = component.peak;
    const std::optional<Component> whole = Whole(ir, roi, component, threshold, max_area);
    if (!whole || whole->area > max_area || !RoundIsh(whole->box)) continue;
    // Local background: the mean of a ring around the blob; a dot stands out of it (alpha test).
    const double ring_mean = RingMean(ir, whole->box, background);
    if (ring_mean > options_.alpha * peak) continue;
    if (peak - ring_mean < options_.min_contrast_grey) continue;
    // (Against the darker of the region's and the ring's level: lit panes of a window lift the
    // ring around each other.)
    if (SharpEdged(*whole, threshold, std::min(background, ring_mean), options_)) continue;
    if (!DotProfile(ir, cv::Point(peak_at.x + roi.x, peak_at.y + roi.y), ring_mean)) continue;
    Blob blob;
    blob.pixel = Eigen::Vector2d(peak_at.x + roi.x, peak_at.y + roi.y);
    blob.peak = peak;
    blob.contrast = peak - ring_mean;
    blob.area = area;
    dots.push_back(blob);
  }
  std::sort(dots.begin(), dots.end(),
            [](const Blob& a, const Blob& b) { return a.contrast > b.contrast; });
  for (Blob& blob : dots) {
    if (precise) {
      blob.pixel = RefineCentre(ir, blob.pixel, blob.peak - blob.contrast);
      continue;
    }
    const int pu = static_cast<int>(blob.pixel.x()), pv = static_cast<int>(blob.pixel.y());
    const double bg = blob.peak - blob.contrast;
    double sw = 0, su = 0, sv = 0;
    for (int v = std::max(0, pv - 1); v <= std::min(ir.rows - 1, pv + 1); ++v) {
      for (int u = std::max(0, pu - 1); u <= std::min(ir.cols - 1, pu + 1); ++u) {
        const double w = std::max(0.0, ir.at<uchar>(v, u) - bg);
        sw += w;
        su += w * u;
        sv += w * v;
      }
    }
    if (sw > 0) blob.pixel = Eigen::Vector2d(su / sw, sv / sw);
  }
  return dots;
}

Eigen::Vector2d DotTracker::RefineCentre(const cv::Mat& ir, const Eigen::Vector2d& start,
                                         double bg) const {
  const cv::Point brightest = MiddleOfSaturatedCore(ir, BrightestNear(ir, start));
  const double sigma0 = ExpectedSigma();
  const int r = std::clamp(static_cast<int>(std::ceil(2.5 * sigma0)), 2, 12);
  const cv::Rect window = Clip(Around(Eigen::Vector2d(brightest.x, brightest.y), r), ir);
  // Centroid of the excess over the background: the fallback and the fit's start.
  const ExcessMoments excess = Excess(ir, window, bg);
  if (excess.sw <= 0) return Eigen::Vector2d(brightest.x, brightest.y);
  const Eigen::Vector2d centroid(excess.su / excess.sw, excess.sv / excess.sw);
  Gaussian p;
  p << centroid.x(), centroid.y(), excess.peak, sigma0, bg;
  if (!FitGaussian(ir, window, &p)) return centroid;
  const Eigen::Vector2d fitted(p(0), p(1));
  if (!fitted.allFinite() || (fitted - centroid).norm() > 1.5 || p(2) <= 0 ||
      p(3) > 3 * sigma0 + 2) {
    return centroid;
  }
  return fitted;
}

cv::Rect DotTracker::SearchRegion(const cv::Mat& ir) const {
  if (state_ == DotState::kIdle) return CentralRect(ir);
  const int radius = std::min(options_.max_redetect_radius_px,
                              options_.redetect_radius_px + options_.redetect_growth_px * missed_);
  return Around(last_pixel_, radius) | Around(x_.head<2>(), options_.redetect_radius_px);
}

cv::Rect DotTracker::CentralRect(const cv::Mat& ir) const {
  const double f = options_.init_rect_fraction;
  return {static_cast<int>(ir.cols * (1 - f) / 2), static_cast<int>(ir.rows * (1 - f) / 2),
          static_cast<int>(ir.cols * f), static_cast<int>(ir.rows * f)};
}

cv::Rect DotTracker::WatchRegion(const cv::Mat& ir, int margin_px) const {
  const cv::Rect r = SearchRegion(ir);
  return Clip(
      cv::Rect(r.x - margin_px, r.y - margin_px, r.width + 2 * margin_px, r.height + 2 * margin_px),
      ir);
}

std::vector<DotTracker::Candidate> DotTracker::Candidates(const cv::Mat& ir) const {
  return FindDots(ir, SearchRegion(ir), /*precise=*/true, MaxBlobArea());
}

std::vector<DotTracker::Candidate> DotTracker::CandidatesIn(const cv::Mat& ir, const cv::Rect& roi,
                                                            bool precise,
                                                            double nearest_depth_m) const {
  return FindDots(ir, roi, precise,
                  nearest_depth_m > 0 ? MaxDotArea(nearest_depth_m) : MaxBlobArea());
}

void DotTracker::Accept(const Eigen::Vector2d& pixel) {
  if (track_found_ && (pixel - track_pixel_).norm() < 0.5) return;  // Track() already has it
  if (saved_state_ == DotState::kIdle || saved_missed_ > 2 ||
      (pixel - saved_x_.head<2>()).norm() > options_.max_window_radius_px) {
    Initialise(pixel);
  } else {
    x_ = saved_x_;
    P_ = saved_P_;
    Correct(pixel);
  }
  state_ = DotState::kTracking;
  missed_ = 0;
  last_pixel_ = track_pixel_ = pixel;
  track_found_ = true;
}

void DotTracker::Reject() {
  track_found_ = false;
  state_ = saved_state_;
  missed_ = saved_missed_;
  last_pixel_ = saved_last_pixel_;
  if (state_ == DotState::kIdle) return;
  x_ = saved_x_;
  P_ = saved_P_;
  x_.tail<2>() *= 0.5;  // as for a miss in Track()
  state_ = DotState::kRedetecting;
  ++missed_;
  if (missed_ > options_.max_redetect_frames) state_ = DotState::kIdle;
}

DotObservation DotTracker::Track(const cv::Mat& ir, int64_t stamp_ns,
                                 const std::vector<Candidate>* idle_candidates) {
  DotObservation obs = TrackImpl(ir, stamp_ns, idle_candidates);
  track_found_ = obs.found;
  track_pixel_ = obs.pixel;
  return obs;
}

DotObservation DotTracker::TrackImpl(const cv::Mat& ir, int64_t stamp_ns,
                                     const std::vector<Candidate>* idle_candidates) {
  const double dt = has_stamp_ ? std::max(1e-4, (stamp_ns - last_stamp_ns_) * 1e-9) : 1.0 / 15;
  has_stamp_ = true;
  last_stamp_ns_ = stamp_ns;
  saved_state_ = state_;
  saved_missed_ = missed_;
  saved_last_pixel_ = last_pixel_;
  if (state_ == DotState::kIdle) return DetectInCentre(ir, idle_candidates);

  Predict(dt);
  saved_x_ = x_;
  saved_P_ = P_;
  const Eigen::Vector2d predicted = x_.head<2>();
  if (state_ == DotState::kTracking) {
    if (std::optional<DotObservation> obs = TrackInWindow(ir, predicted)) return *obs;
    state_ = DotState::kRedetecting;
  }
  // Re-detection near the last position (and the prediction), in the same frame.
  return Redetect(ir, predicted);
}

DotObservation DotTracker::DetectInCentre(const cv::Mat& ir,
                                          const std::vector<Candidate>* idle_candidates) {
  const std::optional<Blob> dot = DotInCentre(ir, idle_candidates);
  if (!dot) {
    DotObservation obs;
    obs.state = state_;
    return obs;
  }
  Initialise(dot->pixel);
  DotObservation obs = FoundByDetection(*dot);
  obs.predicted = obs.pixel;
  return obs;
}

std::optional<DotTracker::Blob> DotTracker::DotInCentre(
    const cv::Mat& ir, const std::vector<Candidate>* idle_candidates) const {
  const cv::Rect centre = CentralRect(ir);
  if (idle_candidates == nullptr) {
    const std::vector<Blob> dots = FindDots(ir, centre, /*precise=*/true, MaxBlobArea());
    if (dots.empty()) return std::nullopt;
    return dots.front();
  }
  // The strongest given blob in the rectangle that passes this tracker's size test.
  for (const Blob& blob : *idle_candidates) {
    if (blob.area <= MaxBlobArea() &&
        centre.contains(
            cv::Point(static_cast<int>(blob.pixel.x()), static_cast<int>(blob.pixel.y())))) {
      Blob dot = blob;
      dot.pixel = RefinedCentre(ir, blob);
      return dot;
    }
  }
  return std::nullopt;
}

std::optional<DotObservation> DotTracker::TrackInWindow(const cv::Mat& ir,
                                                        const Eigen::Vector2d& predicted) {
  const double spread = std::sqrt(std::max(P_(0, 0), P_(1, 1)));
  const int radius = std::clamp(static_cast<int>(options_.window_radius_px + 2.5 * spread),
                                options_.window_radius_px, options_.max_window_radius_px);
  const std::optional<WindowDot> dot = DotInWindow(ir, Clip(Around(predicted, radius), ir));
  if (!dot) return std::nullopt;
  const Eigen::Vector2d pixel =
      RefineCentre(ir, Eigen::Vector2d(dot->peak.x, dot->peak.y), dot->mean);
  Correct(pixel);
  missed_ = 0;
  last_pixel_ = pixel;
  DotObservation obs;
  obs.found = true;
  obs.state = state_;
  obs.pixel = pixel;
  obs.peak_grey = dot->max_value;
  obs.area_px = dot->area;
  obs.predicted = predicted;
  return obs;
}

std::optional<DotTracker::WindowDot> DotTracker::DotInWindow(const cv::Mat& ir,
                                                             const cv::Rect& window) const {
  if (window.width < 3 || window.height < 3) return std::nullopt;
  const cv::Mat patch = ir(window);
  cv::Point peak_at;
  double max_value = 0;
  cv::minMaxLoc(patch, nullptr, &max_value, nullptr, &peak_at);
  const double mean = cv::mean(patch)[0];
  if (!(max_value - mean >= options_.min_contrast_grey && mean <= options_.alpha * max_value)) {
    return std::nullopt;  // no dot, or a bright area
  }
  const double threshold = std::min(mean + options_.threshold_fraction * (max_value - mean),
                                    mean + options_.min_contrast_grey);
  const std::vector<Component> blobs = LitComponents(patch, threshold);
  if (blobs.size() != 1) return std::nullopt;
  // The whole blob where the window cuts it (a streak along a pole, a lit window pane).
  const std::optional<Component> whole = Whole(ir, window, blobs[0], threshold, MaxBlobArea());
  if (!whole.has_value()) return std::nullopt;
  const int area = blobs[0].area;
  if (!(area <= MaxBlobArea() && whole->area <= MaxBlobArea())) return std::nullopt;
  const double ring_mean = RingMean(ir, whole->box, mean);
  const cv::Point peak(peak_at.x + window.x, peak_at.y + window.y);
  if (!(RoundIsh(blobs[0].box) && RoundIsh(whole->box) && DotProfile(ir, peak, ring_mean) &&
        !SharpEdged(*whole, threshold, std::min(mean, ring_mean), options_))) {
    return std::nullopt;
  }
  return WindowDot{peak, max_value, mean, area};
}

DotObservation DotTracker::Redetect(const cv::Mat& ir, const Eigen::Vector2d& predicted) {
  const int radius = std::min(options_.max_redetect_radius_px,
                              options_.redetect_radius_px + options_.redetect_growth_px * missed_);
  const cv::Rect around_last = Around(last_pixel_, radius);
  const cv::Rect around_prediction = Around(predicted, options_.redetect_radius_px);
  const std::vector<Blob> dots =
      FindDots(ir, around_last | around_prediction, /*precise=*/true, MaxBlobArea());
  const Blob* best = nullptr;
  double best_distance = 1e300;
  for (const Blob& blob : dots) {
    const double d = (blob.pixel - predicted).norm();
    if (d < best_distance) {
      best_distance = d;
      best = &blob;
    }
  }
  if (best != nullptr) {
    if (best_distance < options_.max_window_radius_px && missed_ <= 2) {
      Correct(best->pixel);
    } else {
      Initialise(best->pixel);
    }
    DotObservation obs = FoundByDetection(*best);
    obs.predicted = predicted;
    return obs;
  }
  ++missed_;
  x_.tail<2>() *= 0.5;  // a lost dot is not assumed to keep flying off
  if (missed_ > options_.max_redetect_frames) state_ = DotState::kIdle;
  DotObservation obs;
  obs.state = state_;
  obs.predicted = predicted;
  return obs;
}

DotObservation DotTracker::FoundByDetection(const Blob& dot) {
  state_ = DotState::kTracking;
  missed_ = 0;
  last_pixel_ = dot.pixel;
  DotObservation obs;
  obs.found = obs.redetected = true;
  obs.state = state_;
  obs.pixel = dot.pixel;
  obs.peak_grey = dot.peak;
  obs.area_px = dot.area;
  return obs;
}

}  // namespace paintbrush::client::laser
