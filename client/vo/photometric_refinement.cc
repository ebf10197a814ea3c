#include "client/vo/photometric_refinement.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <opencv2/imgproc.hpp>

#include "common/parallel.h"

namespace paintbrush::client::vo {
namespace {

// Patches are summed in this many fixed chunks (in parallel), then the chunks in order: the sums,
// and so the result, do not depend on the number of threads.
constexpr int kChunks = 16;
// Patches with fewer usable pixels than this are left out (their mean is not worth estimating).
constexpr int kMinPatchPixels = 8;

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// One reference pixel: its 3D point, grey level and the Jacobian of the reference image at the
// point moved by a small motion (translation, rotation) of the reference camera's points.
struct PatchPixel {
  Eigen::Vector3d point_R;
  Vector6d J;
  float grey = 0;
};

struct Accumulator {
  Matrix6d H = Matrix6d::Zero();
  Vector6d g = Vector6d::Zero();
  double cost = 0;     // Huber cost
  double squared = 0;  // sum of squared centred residuals
  int pixels = 0;
  double geometric = 0;
  int geometric_pixels = 0;
  std::vector<float> distances;  // |point-to-plane distance| / depth
};

bool ValidDepth(float z) { return std::isfinite(z) && z > 0; }

// Depth of the four neighbours (the bilinear footprint at (x, y), or the central-difference
// stencil) agrees with z within `tolerance` · z.
bool DepthAgrees(const cv::Mat& depth, int u0, int v0, bool footprint, double z, double tolerance) {
  const double limit = tolerance * z;
  if (footprint) {
    for (int dv = 0; dv <= 1; ++dv) {
      const float* row = depth.ptr<float>(v0 + dv) + u0;
      for (int du = 0; du <= 1; ++du) {
        if (!ValidDepth(row[du]) || std::abs(row[du] - z) > limit) return false;
      }
    }
    return true;
  }
  const float n[4] = {depth.at<float>(v0, u0 - 1), depth.at<float>(v0, u0 + 1),
                      depth.at<float>(v0 - 1, u0), depth.at<float>(v0 + 1, u0)};
  for (const float zz : n) {
    if (!ValidDepth(zz) || std::abs(zz - z) > limit) return false;
  }
  return true;
}

float Bilinear(const cv::Mat& image, double x, double y) {
  const int u0 = static_cast<int>(x), v0 = static_cast<int>(y);
  const float ax = static_cast<float>(x - u0), ay = static_cast<float>(y - v0);
  const float* r0 = image.ptr<float>(v0) + u0;
  const float* r1 = image.ptr<float>(v0 + 1) + u0;
  return (1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]);
}

// Catmull–Rom weights of the four taps around a sample at fraction t.
void CubicWeights(float t, float w[4]) {
  const float t2 = t * t, t3 = t2 * t;
  w[0] = 0.5f * (-t3 + 2 * t2 - t);
  w[1] = 0.5f * (3 * t3 - 5 * t2 + 2);
  w[2] = 0.5f * (-3 * t3 + 4 * t2 + t);
  w[3] = 0.5f * (t3 - t2);
}

// Needs 1 ≤ x < cols − 2, 1 ≤ y < rows − 2.
float Bicubic(const cv::Mat& image, double x, double y) {
  const int u0 = static_cast<int>(x), v0 = static_cast<int>(y);
  float wx[4], wy[4];
  CubicWeights(static_cast<float>(x - u0), wx);
  CubicWeights(static_cast<float>(y - v0), wy);
  float sum = 0;
  for (int j = 0; j < 4; ++j) {
    const float* row = image.ptr<float>(v0 - 1 + j) + u0 - 1;
    sum += wy[j] * (wx[0] * row[0] + wx[1] * row[1] + wx[2] * row[2] + wx[3] * row[3]);
  }
  return sum;
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// The reference pixels, patch by patch (inverse compositional: their Jacobians are fixed).
struct ReferencePatches {
  std::vector<PatchPixel> pixels;
  std::vector<int> patch_begin;  // first pixel of every patch, then the end of the last one
  std::vector<double> depths;    // of every pixel
  int patches() const { return static_cast<int>(patch_begin.size()) - 1; }
};

// The usable pixels (every other one, valid depth, away from depth edges) of the patch around
// every anchor; patches with fewer than kMinPatchPixels are left out.
ReferencePatches CollectReferencePatches(const PinholeCamera& camera, const cv::Mat& grey_R,
                                         const cv::Mat& depth_R, const cv::Mat& edges_R,
                                         const std::vector<cv::Point>& anchors_R,
                                         const PhotometricRefinementOptions& options) {
  const int width = grey_R.cols, height = grey_R.rows;
  const int radius = options.patch_radius;
  ReferencePatches out;
  std::vector<PatchPixel>& pixels = out.pixels;
  pixels.reserve(anchors_R.size() * (2 * radius + 1) * (2 * radius + 1));
  for (const cv::Point& anchor : anchors_R) {
    const size_t begin = pixels.size();
    const int v_end = std::min(height - 2, anchor.y + radius);
    for (int v = std::max(1, anchor.y - radius); v <= v_end; ++v) {
      const float* row = grey_R.ptr<float>(v);
      const float* up = grey_R.ptr<float>(v - 1);
      const float* down = grey_R.ptr<float>(v + 1);
      const float* depth_row = depth_R.ptr<float>(v);
      const uchar* edge_row = edges_R.ptr<uchar>(v);
      for (int u = std::max(1, anchor.x - radius); u <= std::min(width - 2, anchor.x + radius);
           ++u) {
        // Every other pixel (a checkerboard): neighbours add little beyond what the blur shares.
        if (((u + v) & 1) != 0) continue;
        const float z = depth_row[u];
        if (!ValidDepth(z) || edge_row[u] != 0) continue;
        // On a depth edge the image gradient mixes two surfaces.
        if (!DepthAgrees(depth_R, u, v, false, z, options.max_relative_depth_step)) continue;
        PatchPixel p;
        p.point_R = camera.Unproject(u, v, z);
        p.grey = row[u];
        const double gx = 0.5 * (row[u + 1] - row[u - 1]);
        const double gy = 0.5 * (down[u] - up[u]);
        const double iz = 1.0 / z;
        const Eigen::RowVector3d J_t(
            gx * camera.fx * iz, gy * camera.fy * iz,
            -(gx * camera.fx * p.point_R.x() + gy * camera.fy * p.point_R.y()) * iz * iz);
        p.J.head<3>() = J_t.transpose();
        p.J.tail<3>() = (J_t * -Skew(p.point_R)).transpose();
        pixels.push_back(p);
        out.depths.push_back(z);
      }
    }
    if (static_cast<int>(pixels.size() - begin) < kMinPatchPixels) {
      pixels.resize(begin);
      out.depths.resize(begin);
      continue;
    }
    out.patch_begin.push_back(static_cast<int>(begin));
  }
  out.patch_begin.push_back(static_cast<int>(pixels.size()));
  return out;
}

// Huber cost of a pose, and the normal equations of the inverse-compositional step. Each patch
// has its own brightness offset (eliminated: residuals and Jacobians are centred on the patch's
// weighted means), so slow exposure changes do not bias the motion.
class PoseCost {
 public:
  PoseCost(const PinholeCamera& camera, const cv::Mat& grey_C, const cv::Mat& depth_C,
           const cv::Mat& edges_C, const ReferencePatches& reference,
           const PhotometricRefinementOptions& options)
      : camera_(camera),
        grey_C_(grey_C),
        depth_C_(depth_C),
        edges_C_(edges_C),
        reference_(reference),
        options_(options) {}

  // `geometric_scale`: grey levels per unit of relative point-to-plane distance (0: no depth
  // term). The patches are summed in kChunks fixed chunks, then the chunks in order.
  Accumulator Evaluate(const Eigen::Isometry3d& T, double geometric_scale) const {
    std::vector<Accumulator> chunks(kChunks);
    const Eigen::Matrix3d R = T.linear();
    const Eigen::Vector3d t = T.translation();
    const int patches = reference_.patches();
    ParallelFor(cv::Range(0, kChunks), [&](const cv::Range& range) {
      for (int c = range.start; c < range.end; ++c) {
        for (int k = patches * c / kChunks; k < patches * (c + 1) / kChunks; ++k) {
          AddPatch(k, R, t, geometric_scale, &chunks[c]);
        }
      }
    });
    Accumulator total;
    for (const Accumulator& c : chunks) {
      total.H += c.H;
      total.geometric += c.geometric;
      total.geometric_pixels += c.geometric_pixels;
      total.distances.insert(total.distances.end(), c.distances.begin(), c.distances.end());
      total.g += c.g;
      total.cost += c.cost;
      total.squared += c.squared;
      total.pixels += c.pixels;
    }
    return total;
  }

 private:
  // Warps the pixels of patch k: the depth term of each usable one, then the photometric terms
  // of the patch.
  void AddPatch(int k, const Eigen::Matrix3d& R, const Eigen::Vector3d& t, double geometric_scale,
                Accumulator* acc) const {
    const int width = grey_C_.cols, height = grey_C_.rows;
    const cv::Mat& depth = depth_C_;
    float residual[1024];
    int index[1024];
    int n = 0;
    for (int i = reference_.patch_begin[k]; i < reference_.patch_begin[k + 1] && n < 1024; ++i) {
      const PatchPixel& pixel = reference_.pixels[i];
      const Eigen::Vector3d q = R * pixel.point_R + t;
      if (q.z() <= 1e-3) continue;
      const double x = camera_.fx * q.x() / q.z() + camera_.cx;
      const double y = camera_.fy * q.y() / q.z() + camera_.cy;
      if (!(x >= 1 && y >= 1 && x < width - 2 && y < height - 2)) continue;
      const int u0 = static_cast<int>(x), v0 = static_cast<int>(y);
      if (edges_C_.at<uchar>(static_cast<int>(y + 0.5), static_cast<int>(x + 0.5)) != 0) continue;
      if (!DepthAgrees(depth, u0, v0, true, q.z(), options_.max_relative_depth_step)) continue;
      if (geometric_scale > 0) {
        // Point-to-plane distance to the current surface at the nearest pixel (the normal from
        // the neighbours, which the edge margin keeps valid and on one surface). Written out
        // here rather than in a function of its own: that changes which multiply-adds the
        // compiler fuses, and so the last bits of the result.
        const int ur = static_cast<int>(x + 0.5), vr = static_cast<int>(y + 0.5);
        const Eigen::Vector3d Q = camera_.Unproject(ur, vr, depth.at<float>(vr, ur));
        const Eigen::Vector3d dx = camera_.Unproject(ur + 1, vr, depth.at<float>(vr, ur + 1)) -
                                   camera_.Unproject(ur - 1, vr, depth.at<float>(vr, ur - 1));
        const Eigen::Vector3d dy = camera_.Unproject(ur, vr + 1, depth.at<float>(vr + 1, ur)) -
                                   camera_.Unproject(ur, vr - 1, depth.at<float>(vr - 1, ur));
        Eigen::Vector3d normal = dx.cross(dy);
        const double norm = normal.norm();
        if (norm > 0) {
          normal /= norm;
          const double scale = geometric_scale / Q.z();
          const double distance = normal.dot(q - Q);
          acc->distances.push_back(static_cast<float>(std::abs(distance) / Q.z()));
          const double e = scale * distance;
          const double ae = std::abs(e);
          const double w = ae <= options_.huber_grey ? 1.0 : options_.huber_grey / ae;
          acc->cost += ae <= options_.huber_grey
                           ? 0.5 * e * e
                           : options_.huber_grey * (ae - 0.5 * options_.huber_grey);
          acc->geometric += e * e;
          ++acc->geometric_pixels;
          // d(T·ΔT⁻¹·P) = −R (ξ_t + ω × P): the same sign convention as the photometric J.
          Vector6d G;
          const Eigen::RowVector3d nR = scale * normal.transpose() * R;
          G.head<3>() = nR.transpose();
          G.tail<3>() = (nR * -Skew(pixel.point_R)).transpose();
          acc->H.noalias() += (w * G) * G.transpose();
          acc->g += (w * e) * G;
        }
      }
      const float value = options_.bicubic ? Bicubic(grey_C_, x, y) : Bilinear(grey_C_, x, y);
      residual[n] = value - pixel.grey;
      index[n] = i;
      ++n;
    }
    if (n < kMinPatchPixels) return;
    AddPhotometric(residual, index, n, acc);
  }

  // The photometric terms of one patch's n residuals (of the pixels `index`): a robust offset
  // first (median), then Huber weights around it, then sums centred on the patch's weighted
  // means: Σ w (J − J̄)ᵀ(J − J̄), Σ w (J − J̄)ᵀ(r − r̄).
  void AddPhotometric(const float* residual, const int* index, int n, Accumulator* acc) const {
    float sorted[1024];
    std::copy(residual, residual + n, sorted);
    std::nth_element(sorted, sorted + n / 2, sorted + n);
    const double offset = sorted[n / 2];
    double sum_w = 0, sum_wr = 0;
    Vector6d sum_wJ = Vector6d::Zero();
    Matrix6d sum_wJJ = Matrix6d::Zero();
    Vector6d sum_wJr = Vector6d::Zero();
    float weight[1024];
    for (int j = 0; j < n; ++j) {
      const double e = std::abs(residual[j] - offset);
      weight[j] = static_cast<float>(e <= options_.huber_grey ? 1.0 : options_.huber_grey / e);
      sum_w += weight[j];
      sum_wr += weight[j] * residual[j];
    }
    const double mean_r = sum_wr / sum_w;
    for (int j = 0; j < n; ++j) {
      const double r = residual[j] - mean_r;
      const double e = std::abs(r);
      acc->cost += e <= options_.huber_grey ? 0.5 * r * r
                                            : options_.huber_grey * (e - 0.5 * options_.huber_grey);
      acc->squared += r * r;
      const Vector6d& J = reference_.pixels[index[j]].J;
      sum_wJ += weight[j] * J;
      sum_wJJ.noalias() += (weight[j] * J) * J.transpose();
      sum_wJr += (weight[j] * residual[j]) * J;
    }
    acc->pixels += n;
    const Vector6d mean_J = sum_wJ / sum_w;
    acc->H += sum_wJJ;
    acc->H.noalias() -= (sum_w * mean_J) * mean_J.transpose();
    acc->g += sum_wJr - sum_w * mean_J * mean_r;
  }

  const PinholeCamera& camera_;
  const cv::Mat& grey_C_;
  const cv::Mat& depth_C_;
  const cv::Mat& edges_C_;
  const ReferencePatches& reference_;
  const PhotometricRefinementOptions& options_;
};

// Scale of the depth term, measured on this frame pair: the photometric rms (grey levels) over
// the robust spread of the relative point-to-plane distances. The depth term weighs
// (σ_grey / σ_depth)² against the photometric one, so exact depth (a synthetic scene) pins the
// motion wherever the surfaces constrain it, and noisy depth (a Kinect) counts for less.
// Reorders sums->distances.
double GeometricScale(const PhotometricRefinementOptions& options, Accumulator* sums) {
  if (!options.use_depth || sums->distances.empty()) return 0.0;
  const double grey =
      sums->pixels > 0 ? std::max(0.5, std::sqrt(sums->squared / sums->pixels)) : 1.0;
  auto middle = sums->distances.begin() + sums->distances.size() / 2;
  std::nth_element(sums->distances.begin(), middle, sums->distances.end());
  const double depth = std::max(options.min_depth_sigma_relative, 1.4826 * *middle);
  return grey / depth;
}

// Gauss–Newton steps at one geometric scale from `best` (whose sums are `current`); a step that
// raises the cost (pixels entering or leaving, the Huber kink) is halved once. Stops when no step
// is accepted or the motion is below converged_px (level-0 px at `median_depth`). True when a
// step was accepted; counts the evaluated steps in `iterations`.
bool GaussNewtonSteps(const PoseCost& cost, double geometric_scale, double focal,
                      double median_depth, const PhotometricRefinementOptions& options,
                      Eigen::Isometry3d* best, Accumulator* current, int* iterations) {
  bool any_step = false;
  double best_cost = current->cost / (current->pixels + current->geometric_pixels);
  for (int it = 0; it < options.max_iterations; ++it) {
    const Eigen::LDLT<Matrix6d> ldlt(current->H);
    if (ldlt.info() != Eigen::Success) break;
    Vector6d xi = ldlt.solve(current->g);
    if (!xi.allFinite()) break;
    bool accepted = false;
    double moved_px = 0;
    for (int trial = 0; trial < 2 && !accepted; ++trial, xi *= 0.5) {
      // The reference point ΔT·P matches the current pixel of T·P: T ← T · ΔT⁻¹.
      Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
      const double angle = xi.tail<3>().norm();
      if (angle > 1e-15) {
        delta.linear() = Eigen::AngleAxisd(angle, xi.tail<3>() / angle).toRotationMatrix();
      }
      delta.translation() = xi.head<3>();
      const Eigen::Isometry3d T = *best * delta.inverse();
      ++*iterations;
      Accumulator trial_sums = cost.Evaluate(T, geometric_scale);
      const int trial_used = trial_sums.pixels + trial_sums.geometric_pixels;
      if (trial_used < options.min_pixels) continue;
      const double trial_cost = trial_sums.cost / trial_used;
      if (trial_cost >= best_cost) continue;
      accepted = true;
      any_step = true;
      *current = std::move(trial_sums);
      *best = T;
      best_cost = trial_cost;
      moved_px = focal * (xi.head<3>().norm() / median_depth + angle);
    }
    if (!accepted || moved_px < options.converged_px) break;
  }
  return any_step;
}

// The summary's figures of the final sums.
void DescribeResult(const Accumulator& current, PhotometricRefinementSummary* summary) {
  const int best_pixels = std::max(1, current.pixels);
  const double best_squared = current.squared;
  const Matrix6d best_H = current.H;
  summary->geometric_pixels = current.geometric_pixels;
  summary->pixels = best_pixels;
  summary->final_rms = std::sqrt(best_squared / best_pixels);
  const Matrix6d covariance = best_H.inverse() * (best_squared / best_pixels);
  for (int k = 0; k < 3; ++k) {
    summary->translation_sigma_m[k] = std::sqrt(std::max(0.0, covariance(k, k)));
    summary->rotation_sigma_rad[k] = std::sqrt(std::max(0.0, covariance(k + 3, k + 3)));
  }
}

}  // namespace

cv::Mat DepthEdgeMask(const cv::Mat& depth_m, double max_inverse_depth_curvature, int radius_px) {
  CV_Assert(depth_m.type() == CV_32FC1);
  const int width = depth_m.cols, height = depth_m.rows;
  cv::Mat inverse(height, width, CV_32FC1);
  cv::Mat edges(height, width, CV_8UC1, cv::Scalar(0));
  for (int v = 0; v < height; ++v) {
    const float* z = depth_m.ptr<float>(v);
    float* w = inverse.ptr<float>(v);
    uchar* e = edges.ptr<uchar>(v);
    for (int u = 0; u < width; ++u) {
      if (ValidDepth(z[u])) {
        w[u] = 1.0f / z[u];
      } else {
        w[u] = 0;
        e[u] = 255;
      }
    }
  }
  const float limit = static_cast<float>(max_inverse_depth_curvature);
  for (int v = 0; v < height; ++v) {
    const float* w = inverse.ptr<float>(v);
    const float* up = inverse.ptr<float>(std::max(0, v - 1));
    const float* down = inverse.ptr<float>(std::min(height - 1, v + 1));
    uchar* e = edges.ptr<uchar>(v);
    for (int u = 0; u < width; ++u) {
      const float left = w[std::max(0, u - 1)], right = w[std::min(width - 1, u + 1)];
      if (std::abs(left - 2 * w[u] + right) > limit ||
          std::abs(up[u] - 2 * w[u] + down[u]) > limit) {
        e[u] = 255;
      }
    }
  }
  if (radius_px > 0) {
    const int size = 2 * radius_px + 1;
    cv::dilate(edges, edges, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(size, size)));
  }
  return edges;
}

PhotometricRefinementSummary RefinePosePhotometric(const PinholeCamera& camera,
                                                   const cv::Mat& grey_R, const cv::Mat& depth_R,
                                                   const cv::Mat& edges_R, const cv::Mat& grey_C,
                                                   const cv::Mat& depth_C, const cv::Mat& edges_C,
                                                   const std::vector<cv::Point>& anchors_R,
                                                   const PhotometricRefinementOptions& options,
                                                   Eigen::Isometry3d* T_C_R) {
  PhotometricRefinementSummary summary;
  CV_Assert(grey_R.type() == CV_32FC1 && grey_C.type() == CV_32FC1 && depth_R.type() == CV_32FC1 &&
            depth_C.type() == CV_32FC1);
  ReferencePatches reference =
      CollectReferencePatches(camera, grey_R, depth_R, edges_R, anchors_R, options);
  if (static_cast<int>(reference.pixels.size()) < options.min_pixels) return summary;
  std::vector<double>& depths = reference.depths;
  std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
  const double median_depth = depths[depths.size() / 2];
  const double focal = 0.5 * (camera.fx + camera.fy);
  const PoseCost cost(camera, grey_C, depth_C, edges_C, reference, options);

  Eigen::Isometry3d best = *T_C_R;
  // Any positive scale for the first pass: it measures the distances that set the real one.
  double geometric_scale = options.use_depth ? 1.0 : 0.0;
  Accumulator current = cost.Evaluate(best, geometric_scale);
  if (current.pixels + current.geometric_pixels < options.min_pixels) return summary;
  summary.initial_rms = current.pixels > 0 ? std::sqrt(current.squared / current.pixels) : 0;
  bool any_step = false;
  for (int round = 0; round < options.scale_rounds; ++round) {
    const double new_scale = GeometricScale(options, &current);
    if (round > 0 && std::abs(new_scale - geometric_scale) <= 0.2 * geometric_scale) break;
    geometric_scale = new_scale;
    current = cost.Evaluate(best, geometric_scale);
    if (current.pixels + current.geometric_pixels < options.min_pixels) break;
    if (GaussNewtonSteps(cost, geometric_scale, focal, median_depth, options, &best, &current,
                         &summary.iterations)) {
      any_step = true;
    }
  }
  DescribeResult(current, &summary);
  if (any_step) {
    // Orthonormalise against accumulated rounding.
    best.linear() = Eigen::Quaterniond(best.linear()).normalized().toRotationMatrix();
    *T_C_R = best;
    summary.applied = true;
  }
  return summary;
}

}  // namespace paintbrush::client::vo
