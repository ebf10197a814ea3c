#include "client/vo/visual_odometry.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "common/parallel.h"

namespace paintbrush::client::vo {
namespace {

constexpr int kPatchRadius = 4;  // 9×9 descriptors and sub-pixel templates
constexpr int kPatchSize = 2 * kPatchRadius + 1;
constexpr int kDescriptorSize = kPatchSize * kPatchSize;
constexpr int kBorder = kPatchRadius + 2;  // room for the template gradient and sub-pixel moves
constexpr int kGridCell = 16;              // px per cell of the per-level feature lookup grid

using Descriptor = std::array<uint8_t, kDescriptorSize>;

int Sad(const Descriptor& a, const Descriptor& b) {
  int sum = 0;
  for (int i = 0; i < kDescriptorSize; ++i) sum += std::abs(int{a[i]} - int{b[i]});
  return sum;
}

float Bilinear(const cv::Mat& image, float x, float y) {
  const int x0 = static_cast<int>(std::floor(x));
  const int y0 = static_cast<int>(std::floor(y));
  const float ax = x - static_cast<float>(x0), ay = y - static_cast<float>(y0);
  if (image.type() == CV_8UC1) {
    const uchar* r0 = image.ptr<uchar>(y0) + x0;
    const uchar* r1 = image.ptr<uchar>(y0 + 1) + x0;
    return (1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]);
  }
  const float* r0 = image.ptr<float>(y0) + x0;
  const float* r1 = image.ptr<float>(y0 + 1) + x0;
  return (1 - ay) * ((1 - ax) * r0[0] + ax * r0[1]) + ay * ((1 - ax) * r1[0] + ax * r1[1]);
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// Rigid motion T with dst ≈ T · src for the three column points (Kabsch); false if degenerate.
bool FitRigid(const Eigen::Matrix3d& src, const Eigen::Matrix3d& dst, Eigen::Isometry3d* T) {
  Eigen::Vector3d cs(0, 0, 0), cd(0, 0, 0);
  for (int i = 0; i < 3; ++i) {
    cs += src.col(i);
    cd += dst.col(i);
  }
  cs /= 3;
  cd /= 3;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (int i = 0; i < 3; ++i) C += (dst.col(i) - cd) * (src.col(i) - cs).transpose();
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(C, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() < 0) D(2, 2) = -1;
  const Eigen::Matrix3d R = svd.matrixU() * D * svd.matrixV().transpose();
  if (!R.allFinite()) return false;
  T->setIdentity();
  T->linear() = R;
  T->translation() = cd - R * cs;
  return true;
}

Eigen::Matrix3d ExpSo3(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-12) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

struct Feature {
  int level = 0;
  int u = 0, v = 0;      // at its level
  float u0 = 0, v0 = 0;  // level-0 pixel
  float score = 0;
  bool has_depth = false;
  Eigen::Vector3d point_C = Eigen::Vector3d::Zero();
  Descriptor descriptor{};
};

// A mutually consistent match of a reference feature with a current one.
struct Match {
  int ref = 0, cur = 0, level = 0;
  Eigen::Vector2d x_C;  // level-0 px in the current image
};

}  // namespace

struct VoFrame {
  std::vector<cv::Mat> levels;  // smoothed CV_8UC1 pyramid
  cv::Mat depth;                // CV_32FC1, a copy of the input
  cv::Mat fine;                 // levels[0] as CV_32FC1, for the photometric refinement
  cv::Mat edges;                // DepthEdgeMask of the depth
  cv::Mat tiny;                 // CV_32FC1 zero-mean image for the initial rotation
  cv::Mat tiny_dx, tiny_dy;     // its gradients
  std::vector<Feature> features;
  // Per level: grid of feature indices (row-major cells of kGridCell px).
  std::vector<std::vector<std::vector<int>>> grid;
  std::vector<int> grid_cols, grid_rows;
  int with_depth = 0;
};

namespace {

// ---- Frame building ----

// The smoothed pyramid, and what the photometric refinement needs of the frame.
void BuildPyramid(const cv::Mat& grey, const cv::Mat& depth_m, const VoOptions& options,
                  VoFrame* frame) {
  const int levels = options.pyramid_levels;
  frame->levels.resize(levels);
  if (options.blur_sigma > 0) {
    cv::GaussianBlur(grey, frame->levels[0], cv::Size(0, 0), options.blur_sigma);
  } else {
    frame->levels[0] = grey.clone();
  }
  for (int l = 1; l < levels; ++l) cv::pyrDown(frame->levels[l - 1], frame->levels[l]);
  if (options.photometric_refinement) {
    frame->depth = depth_m.clone();
    frame->levels[0].convertTo(frame->fine, CV_32F);
    frame->edges = DepthEdgeMask(depth_m, options.photometric.edge_inverse_depth_curvature,
                                 options.photometric.edge_margin_px);
  }
}

// The zero-mean tiny image of the initial rotation and its gradients.
void BuildRotationImage(const VoOptions& options, VoFrame* frame) {
  cv::Mat tiny = frame->levels[options.pyramid_levels - 1];
  for (int l = options.pyramid_levels - 1; l < options.rotation_image_shift; ++l) {
    cv::Mat down;
    cv::pyrDown(tiny, down);
    tiny = down;
  }
  tiny.convertTo(frame->tiny, CV_32F);
  frame->tiny -= cv::mean(frame->tiny)[0];
  cv::Sobel(frame->tiny, frame->tiny_dx, CV_32F, 1, 0, 3, 1.0 / 8);
  cv::Sobel(frame->tiny, frame->tiny_dy, CV_32F, 0, 1, 3, 1.0 / 8);
}

// FAST corners of one level with its adaptive threshold: the threshold moves towards the wanted
// number of raw corners at this level; far too few (the first frame, a sudden change of view)
// and the level is detected again lower.
void DetectCorners(const cv::Mat& image, int level, const VoOptions& options, int* threshold,
                   std::vector<cv::KeyPoint>* keypoints) {
  const double target = std::max(1, options.target_raw_features >> (2 * level));
  for (int attempt = 0; attempt < 3; ++attempt) {
    keypoints->clear();
    cv::FAST(image, *keypoints, *threshold, true);
    if (keypoints->size() >= target / 3 || *threshold == options.fast_threshold_min) break;
    *threshold = std::max(options.fast_threshold_min, *threshold / 2);
  }
  const double ratio = static_cast<double>(keypoints->size()) / target;
  const int step = std::max(1, *threshold / 10);
  if (ratio > 1.25) *threshold = std::min(options.fast_threshold_max, *threshold + step);
  if (ratio < 0.8) *threshold = std::max(options.fast_threshold_min, *threshold - step);
}

// Brightness-normalised patch around (u, v): zero mean, one standard deviation = 32 levels.
Descriptor PatchDescriptor(const cv::Mat& image, int u, int v) {
  float patch[kDescriptorSize];
  double sum = 0, sum2 = 0;
  for (int j = 0; j < kPatchSize; ++j) {
    const uchar* row = image.ptr<uchar>(v - kPatchRadius + j) + u - kPatchRadius;
    for (int i = 0; i < kPatchSize; ++i) {
      patch[j * kPatchSize + i] = row[i];
      sum += row[i];
      sum2 += static_cast<double>(row[i]) * row[i];
    }
  }
  const double mean = sum / kDescriptorSize;
  const double sd = std::sqrt(std::max(0.0, sum2 / kDescriptorSize - mean * mean));
  const double gain = 32.0 / std::max(sd, 1.0);
  Descriptor descriptor;
  for (int i = 0; i < kDescriptorSize; ++i) {
    descriptor[i] = cv::saturate_cast<uint8_t>(128.0 + (patch[i] - mean) * gain);
  }
  return descriptor;
}

// Depth z at the level-0 pixel (u0, v0) of a corner; false when it is out of range or on a
// depth edge (the 3×3 neighbourhood at the level's stride spreads too much).
bool CornerDepth(const cv::Mat& depth_m, int u0, int v0, int scale, const VoOptions& options,
                 float* depth) {
  const float z = depth_m.at<float>(v0, u0);
  if (!(std::isfinite(z) && z >= options.min_depth_m && z <= options.max_depth_m)) return false;
  int valid = 0;
  bool edge = false;
  for (int dv = -1; dv <= 1 && !edge; ++dv) {
    for (int du = -1; du <= 1; ++du) {
      const int uu = std::clamp(u0 + du * scale, 0, depth_m.cols - 1);
      const int vv = std::clamp(v0 + dv * scale, 0, depth_m.rows - 1);
      const float zz = depth_m.at<float>(vv, uu);
      if (!(std::isfinite(zz) && zz > 0)) continue;
      ++valid;
      if (std::abs(zz - z) > options.max_depth_spread * z) {
        edge = true;
        break;
      }
    }
  }
  *depth = z;
  return !edge && valid >= 6;
}

// Bucketing: the strongest corners first, at most `per_bucket` per cell; each kept corner
// becomes a feature with its descriptor and, where usable, its depth.
void AddBucketedFeatures(std::vector<cv::KeyPoint>* keypoints, int level, const cv::Mat& depth_m,
                         const PinholeCamera& camera, const VoOptions& options, VoFrame* frame) {
  const cv::Mat& image = frame->levels[level];
  std::sort(keypoints->begin(), keypoints->end(),
            [](const cv::KeyPoint& a, const cv::KeyPoint& b) { return a.response > b.response; });
  const int per_bucket = std::max(2, options.max_features_per_bucket >> level);
  std::vector<int> bucket_count(options.bucket_cols * options.bucket_rows, 0);
  const int scale = 1 << level;
  for (const cv::KeyPoint& kp : *keypoints) {
    const int u = static_cast<int>(std::lround(kp.pt.x));
    const int v = static_cast<int>(std::lround(kp.pt.y));
    if (u < kBorder || v < kBorder || u >= image.cols - kBorder || v >= image.rows - kBorder) {
      continue;
    }
    const int bucket = std::min(options.bucket_rows - 1, v * options.bucket_rows / image.rows) *
                           options.bucket_cols +
                       std::min(options.bucket_cols - 1, u * options.bucket_cols / image.cols);
    if (bucket_count[bucket] >= per_bucket) continue;
    ++bucket_count[bucket];
    Feature f;
    f.level = level;
    f.u = u;
    f.v = v;
    f.u0 = static_cast<float>(u * scale);
    f.v0 = static_cast<float>(v * scale);
    f.score = kp.response;
    f.descriptor = PatchDescriptor(image, u, v);
    const int u0 = u * scale, v0 = v * scale;
    float z = 0;
    if (CornerDepth(depth_m, u0, v0, scale, options, &z)) {
      f.has_depth = true;
      f.point_C = camera.Unproject(u0, v0, z);
      ++frame->with_depth;
    }
    frame->features.push_back(f);
  }
}

// Per level, the grid of feature indices that the matching searches.
void BuildLookupGrids(VoFrame* frame) {
  const int levels = static_cast<int>(frame->levels.size());
  frame->grid.resize(levels);
  frame->grid_cols.resize(levels);
  frame->grid_rows.resize(levels);
  for (int l = 0; l < levels; ++l) {
    const int cols = (frame->levels[l].cols + kGridCell - 1) / kGridCell;
    const int rows = (frame->levels[l].rows + kGridCell - 1) / kGridCell;
    frame->grid_cols[l] = cols;
    frame->grid_rows[l] = rows;
    frame->grid[l].assign(static_cast<size_t>(cols) * rows, {});
  }
  for (int i = 0; i < static_cast<int>(frame->features.size()); ++i) {
    const Feature& f = frame->features[i];
    frame->grid[f.level][(f.v / kGridCell) * frame->grid_cols[f.level] + f.u / kGridCell].push_back(
        i);
  }
}

// ---- Registration ----

// Mutually consistent matches (best SAD both ways, within max_descriptor_mad) between the
// reference features with depth, projected by the prior, and the current features within the
// search window around each prediction.
std::vector<Match> MatchFeatures(const VoFrame& reference, const VoFrame& current,
                                 const Eigen::Isometry3d& prior_C_R, double radius_scale,
                                 const PinholeCamera& camera, const VoOptions& options) {
  const int n_ref = static_cast<int>(reference.features.size());
  const int n_cur = static_cast<int>(current.features.size());
  std::vector<int> best_cur(n_ref, -1), best_ref_of_cur(n_cur, -1);
  std::vector<int> best_ref_sad(n_ref, std::numeric_limits<int>::max());
  std::vector<int> best_cur_sad(n_cur, std::numeric_limits<int>::max());
  for (int r = 0; r < n_ref; ++r) {
    const Feature& f = reference.features[r];
    if (!f.has_depth) continue;
    const Eigen::Vector3d p = prior_C_R * f.point_C;
    if (p.z() < options.min_depth_m) continue;
    const Eigen::Vector2d x0 = camera.Project(p);
    const double scale = 1.0 / (1 << f.level);
    const double x = x0.x() * scale, y = x0.y() * scale;
    const double radius = std::max(options.search_radius_px * radius_scale * scale, 6.0);
    const int l = f.level;
    const int c0 = std::max(0, static_cast<int>((x - radius) / kGridCell));
    const int c1 = std::min(current.grid_cols[l] - 1, static_cast<int>((x + radius) / kGridCell));
    const int r0 = std::max(0, static_cast<int>((y - radius) / kGridCell));
    const int r1 = std::min(current.grid_rows[l] - 1, static_cast<int>((y + radius) / kGridCell));
    for (int gr = r0; gr <= r1; ++gr) {
      for (int gc = c0; gc <= c1; ++gc) {
        for (const int c : current.grid[l][gr * current.grid_cols[l] + gc]) {
          const Feature& k = current.features[c];
          const double du = k.u - x, dv = k.v - y;
          if (du * du + dv * dv > radius * radius) continue;
          const int sad = Sad(f.descriptor, k.descriptor);
          if (sad < best_ref_sad[r]) {
            best_ref_sad[r] = sad;
            best_cur[r] = c;
          }
          if (sad < best_cur_sad[c]) {
            best_cur_sad[c] = sad;
            best_ref_of_cur[c] = r;
          }
        }
      }
    }
  }
  std::vector<Match> matches;
  const int max_sad = static_cast<int>(options.max_descriptor_mad * kDescriptorSize);
  for (int r = 0; r < n_ref; ++r) {
    const int c = best_cur[r];
    if (c < 0 || best_ref_of_cur[c] != r || best_ref_sad[r] > max_sad) continue;
    matches.push_back({r, c, reference.features[r].level, Eigen::Vector2d::Zero()});
  }
  return matches;
}

// The zero-mean 9×9 template of a reference feature, its gradients and their 2×2 normal matrix.
struct PatchTemplate {
  float tmpl[kDescriptorSize], gx[kDescriptorSize], gy[kDescriptorSize];
  double tmean = 0;
  Eigen::Matrix2d H = Eigen::Matrix2d::Zero();
};

PatchTemplate MakeTemplate(const cv::Mat& image, int u_centre, int v_centre) {
  PatchTemplate t;
  for (int j = 0; j < kPatchSize; ++j) {
    const int v = v_centre - kPatchRadius + j;
    const uchar* row = image.ptr<uchar>(v);
    const uchar* up = image.ptr<uchar>(v - 1);
    const uchar* down = image.ptr<uchar>(v + 1);
    for (int i = 0; i < kPatchSize; ++i) {
      const int u = u_centre - kPatchRadius + i;
      const int idx = j * kPatchSize + i;
      t.tmpl[idx] = row[u];
      t.tmean += row[u];
      t.gx[idx] = 0.5f * (row[u + 1] - row[u - 1]);
      t.gy[idx] = 0.5f * (down[u] - up[u]);
      t.H(0, 0) += t.gx[idx] * t.gx[idx];
      t.H(0, 1) += t.gx[idx] * t.gy[idx];
      t.H(1, 1) += t.gy[idx] * t.gy[idx];
    }
  }
  t.H(1, 0) = t.H(0, 1);
  t.tmean /= kDescriptorSize;
  return t;
}

// Inverse-compositional translation alignment of the template in `image`, starting at (u, v):
// the offset (dx, dy), or false when the patch leaves the image, moves by more than 2 px or
// correlates (NCC) below `min_ncc` (aliased or occluded patches align badly).
bool AlignTemplate(const PatchTemplate& t, const cv::Mat& image, int u, int v, double min_ncc,
                   double* dx_out, double* dy_out) {
  if (t.H.determinant() < 1e-6) return false;
  const Eigen::Matrix2d H_inv = t.H.inverse();
  double dx = 0, dy = 0, ncc = 0;
  for (int it = 0; it < 8; ++it) {
    const float bx = static_cast<float>(u + dx), by = static_cast<float>(v + dy);
    if (bx < kBorder || by < kBorder || bx >= image.cols - kBorder || by >= image.rows - kBorder) {
      return false;
    }
    float sample[kDescriptorSize];
    double smean = 0;
    for (int j = 0; j < kPatchSize; ++j) {
      for (int i = 0; i < kPatchSize; ++i) {
        const float value = Bilinear(image, bx - kPatchRadius + i, by - kPatchRadius + j);
        sample[j * kPatchSize + i] = value;
        smean += value;
      }
    }
    smean /= kDescriptorSize;
    Eigen::Vector2d b = Eigen::Vector2d::Zero();
    double sst = 0, sss = 0, stt = 0;
    for (int i = 0; i < kDescriptorSize; ++i) {
      const double ds = sample[i] - smean, dt = t.tmpl[i] - t.tmean;
      const double e = ds - dt;
      b.x() += t.gx[i] * e;
      b.y() += t.gy[i] * e;
      sst += ds * dt;
      sss += ds * ds;
      stt += dt * dt;
    }
    ncc = sst / std::sqrt(std::max(1e-9, sss * stt));
    const Eigen::Vector2d step = H_inv * b;
    dx -= step.x();
    dy -= step.y();
    if (std::abs(dx) > 2 || std::abs(dy) > 2) return false;
    if (step.squaredNorm() < 1e-4) break;
  }
  if (ncc < min_ncc) return false;
  *dx_out = dx;
  *dy_out = dy;
  return true;
}

// Every match moved to the sub-pixel position of its reference patch in the current image;
// matches that do not align are dropped.
void RefineMatchesSubpixel(const VoFrame& reference, const VoFrame& current,
                           const VoOptions& options, std::vector<Match>* matches) {
  std::vector<char> keep(matches->size(), 0);
  ParallelFor(cv::Range(0, static_cast<int>(matches->size())), [&](const cv::Range& range) {
    for (int m = range.start; m < range.end; ++m) {
      Match& match = (*matches)[m];
      const Feature& f = reference.features[match.ref];
      const Feature& k = current.features[match.cur];
      const PatchTemplate t = MakeTemplate(reference.levels[f.level], f.u, f.v);
      double dx = 0, dy = 0;
      if (!AlignTemplate(t, current.levels[f.level], k.u, k.v, options.min_patch_ncc, &dx, &dy)) {
        continue;
      }
      const double scale = 1 << f.level;
      match.x_C = Eigen::Vector2d((k.u + dx) * scale, (k.v + dy) * scale);
      keep[m] = 1;
    }
  });
  size_t n = 0;
  for (size_t m = 0; m < matches->size(); ++m) {
    if (keep[m]) (*matches)[n++] = (*matches)[m];
  }
  matches->resize(n);
}

// The 3D–2D inlier test of the matches: reprojection error under a pose T_C_R against the
// threshold of each match's pyramid level.
class InlierTest {
 public:
  InlierTest(const PinholeCamera& camera, const VoOptions& options, const VoFrame& reference,
             const std::vector<Match>& matches)
      : camera_(camera), options_(options), reference_(reference), matches_(matches) {}

  // Squared reprojection error of a match, in units of its level's threshold.
  double NormalisedError(const Eigen::Isometry3d& T_C_R, const Match& m) const {
    const Eigen::Vector3d p = T_C_R * reference_.features[m.ref].point_C;
    if (p.z() <= 1e-3) return std::numeric_limits<double>::infinity();
    const double threshold = options_.inlier_reprojection_px * (1 << m.level);
    return (camera_.Project(p) - m.x_C).squaredNorm() / (threshold * threshold);
  }

  // Number of inliers under T_C_R, and their indices when `inliers` is not null.
  int Count(const Eigen::Isometry3d& T_C_R, std::vector<int>* inliers) const {
    int count = 0;
    if (inliers != nullptr) inliers->clear();
    for (int m = 0; m < static_cast<int>(matches_.size()); ++m) {
      if (NormalisedError(T_C_R, matches_[m]) <= 1.0) {
        ++count;
        if (inliers != nullptr) inliers->push_back(m);
      }
    }
    return count;
  }

 private:
  const PinholeCamera& camera_;
  const VoOptions& options_;
  const VoFrame& reference_;
  const std::vector<Match>& matches_;
};

// RANSAC over 3-point rigid fits of the matches that have depth in both frames, starting from
// the prior: the pose T_C_R with the most inliers, or false when it has fewer than min_inliers.
bool RansacPose(const VoFrame& reference, const VoFrame& current, const std::vector<Match>& matches,
                const InlierTest& test, const Eigen::Isometry3d& prior_C_R,
                const VoOptions& options, Eigen::Isometry3d* T_C_R_out) {
  std::vector<int> both;
  for (int m = 0; m < static_cast<int>(matches.size()); ++m) {
    if (current.features[matches[m].cur].has_depth) both.push_back(m);
  }
  Eigen::Isometry3d best_C_R = prior_C_R;
  int best_count = test.Count(prior_C_R, nullptr);
  if (both.size() >= 3) {
    std::mt19937 random(12345);
    std::uniform_int_distribution<int> pick(0, static_cast<int>(both.size()) - 1);
    int iterations = options.ransac_iterations;
    for (int it = 0; it < iterations; ++it) {
      int idx[3];
      idx[0] = both[pick(random)];
      do idx[1] = both[pick(random)];
      while (idx[1] == idx[0]);
      do idx[2] = both[pick(random)];
      while (idx[2] == idx[0] || idx[2] == idx[1]);
      Eigen::Matrix3d src, dst;
      bool consistent = true;
      for (int a = 0; a < 3; ++a) {
        src.col(a) = reference.features[matches[idx[a]].ref].point_C;
        dst.col(a) = current.features[matches[idx[a]].cur].point_C;
      }
      // The three points must keep their distances (a rigid motion), within the depth noise.
      for (int a = 0; a < 3 && consistent; ++a) {
        const int b = (a + 1) % 3;
        const double ds = (src.col(a) - src.col(b)).norm(), dd = (dst.col(a) - dst.col(b)).norm();
        const double z = std::max({src(2, a), src(2, b), dst(2, a), dst(2, b)});
        if (std::abs(ds - dd) > 0.01 + 0.02 * z || ds < 0.02) consistent = false;
      }
      if (!consistent) continue;
      Eigen::Isometry3d T_C_R;
      if (!FitRigid(src, dst, &T_C_R)) continue;
      const int count = test.Count(T_C_R, nullptr);
      if (count > best_count) {
        best_count = count;
        best_C_R = T_C_R;
        const double w = static_cast<double>(count) / matches.size();
        const double needed = std::log(0.01) / std::log(std::max(1e-9, 1.0 - w * w * w));
        iterations = std::min(iterations, std::max(20, static_cast<int>(std::ceil(needed))));
      }
    }
  }
  if (best_count < options.min_inliers) return false;
  *T_C_R_out = best_C_R;
  return true;
}

// Gauss–Newton on the reprojection error of the inliers (Huber), inliers re-chosen as it goes.
// Returns the inliers of the refined pose.
std::vector<int> RefineReprojection(const VoFrame& reference, const std::vector<Match>& matches,
                                    const InlierTest& test, const PinholeCamera& camera,
                                    const VoOptions& options, Eigen::Isometry3d* T_C_R) {
  std::vector<int> inliers;
  test.Count(*T_C_R, &inliers);
  for (int it = 0; it < options.refine_iterations; ++it) {
    Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
    for (const int m : inliers) {
      const Match& match = matches[m];
      const Eigen::Vector3d p = *T_C_R * reference.features[match.ref].point_C;
      const double iz = 1.0 / p.z();
      const Eigen::Vector2d e = camera.Project(p) - match.x_C;
      const double sigma = options.inlier_reprojection_px * (1 << match.level) * 0.5;
      const double norm = e.norm() / sigma;
      const double weight = (norm <= 1.0 ? 1.0 : 1.0 / norm) / (sigma * sigma);
      Eigen::Matrix<double, 2, 3> dpi;
      dpi << camera.fx * iz, 0, -camera.fx * p.x() * iz * iz, 0, camera.fy * iz,
          -camera.fy * p.y() * iz * iz;
      Eigen::Matrix<double, 2, 6> J;
      J.leftCols<3>() = dpi;
      J.rightCols<3>() = dpi * (-Skew(p));
      H += weight * J.transpose() * J;
      g += weight * J.transpose() * e;
    }
    const Eigen::Matrix<double, 6, 1> delta = -H.ldlt().solve(g);
    if (!delta.allFinite()) break;
    const Eigen::Matrix3d dR = ExpSo3(delta.tail<3>());
    Eigen::Isometry3d updated = Eigen::Isometry3d::Identity();
    updated.linear() = dR * T_C_R->linear();
    updated.translation() = dR * T_C_R->translation() + delta.head<3>();
    *T_C_R = updated;
    if (it == 1 || it == options.refine_iterations - 2) test.Count(*T_C_R, &inliers);
    if (delta.squaredNorm() < 1e-16) break;
  }
  test.Count(*T_C_R, &inliers);
  return inliers;
}

// Direct alignment of full-resolution patches around (evenly chosen) inliers. A pose that loses
// many of the matched features is not trusted (occlusions, a wrong depth): the reprojection
// estimate stands. Otherwise the inliers become those of the refined pose.
void RefinePhotometrically(const VoFrame& reference, const VoFrame& current,
                           const std::vector<Match>& matches, const InlierTest& test,
                           const PinholeCamera& camera, const VoOptions& options,
                           std::vector<int>* inliers, Eigen::Isometry3d* T_C_R) {
  const Eigen::Isometry3d T_C_R_features = *T_C_R;
  std::vector<cv::Point> anchors;
  anchors.reserve(inliers->size());
  const size_t wanted = static_cast<size_t>(options.photometric.max_anchors);
  for (size_t k = 0; k < std::min(wanted, inliers->size()); ++k) {
    const size_t m = wanted >= inliers->size() ? k : k * inliers->size() / wanted;
    const Feature& f = reference.features[matches[(*inliers)[m]].ref];
    anchors.emplace_back(static_cast<int>(f.u0), static_cast<int>(f.v0));
  }
  const PhotometricRefinementSummary summary =
      RefinePosePhotometric(camera, reference.fine, reference.depth, reference.edges, current.fine,
                            current.depth, current.edges, anchors, options.photometric, T_C_R);
  if (!summary.applied) return;
  std::vector<int> refined;
  test.Count(*T_C_R, &refined);
  if (4 * refined.size() >= 3 * inliers->size()) {
    inliers->swap(refined);
  } else {
    *T_C_R = T_C_R_features;
  }
}

// The estimate's figures for the registered pose.
void DescribeRegistration(const VoFrame& reference, const std::vector<Match>& matches,
                          const std::vector<int>& inliers, const Eigen::Isometry3d& T_C_R,
                          const PinholeCamera& camera, const VoOptions& options,
                          VoEstimate* estimate) {
  double sum2 = 0;
  for (const int m : inliers) {
    const Eigen::Vector3d p = T_C_R * reference.features[matches[m].ref].point_C;
    sum2 += (camera.Project(p) - matches[m].x_C).squaredNorm();
  }
  estimate->inliers = static_cast<int>(inliers.size());
  estimate->reprojection_rms_px = std::sqrt(sum2 / inliers.size());
  const double fraction = static_cast<double>(inliers.size()) / matches.size();
  estimate->quality =
      fraction * std::min(1.0, static_cast<double>(inliers.size()) / options.keyframe_min_inliers);
}

}  // namespace

Status VoOptions::Validate() const {
  const auto bad = [](const std::string& what) {
    return Status(StatusCode::kInvalidArgument, "VoOptions: " + what);
  };
  if (!(blur_sigma >= 0 && std::isfinite(blur_sigma))) return bad("blur_sigma must be ≥ 0");
  if (pyramid_levels < 1 || pyramid_levels > 5) return bad("pyramid_levels must be in 1–5");
  if (bucket_cols < 1 || bucket_rows < 1 || max_features_per_bucket < 1) {
    return bad("bucket_cols, bucket_rows and max_features_per_bucket must be ≥ 1");
  }
  if (!(fast_threshold_min >= 1 && fast_threshold_min <= fast_threshold_initial &&
        fast_threshold_initial <= fast_threshold_max && fast_threshold_max <= 255)) {
    return bad("need 1 ≤ fast_threshold_min ≤ fast_threshold_initial ≤ fast_threshold_max ≤ 255");
  }
  if (target_raw_features < 1) return bad("target_raw_features must be ≥ 1");
  if (!(search_radius_px > 0) || !(max_descriptor_mad > 0)) {
    return bad("search_radius_px and max_descriptor_mad must be positive");
  }
  if (!(min_depth_m > 0 && max_depth_m > min_depth_m && max_depth_spread > 0)) {
    return bad("need 0 < min_depth_m < max_depth_m and max_depth_spread > 0");
  }
  if (!(min_patch_ncc > -1 && min_patch_ncc < 1)) return bad("min_patch_ncc must be in (-1, 1)");
  if (ransac_iterations < 1 || !(inlier_reprojection_px > 0) || refine_iterations < 0) {
    return bad("ransac_iterations ≥ 1, inlier_reprojection_px > 0, refine_iterations ≥ 0");
  }
  if (min_inliers < 3 || keyframe_min_inliers < min_inliers) {
    return bad("need 3 ≤ min_inliers ≤ keyframe_min_inliers");
  }
  if (rotation_image_shift < 1 || rotation_image_shift > 6) {
    return bad("rotation_image_shift must be in 1–6");
  }
  if (reinit_after_lost_frames < 1) return bad("reinit_after_lost_frames must be ≥ 1");
  if (photometric.patch_radius < 1 || photometric.patch_radius > 15) {
    return bad("photometric.patch_radius must be in 1–15");
  }
  if (photometric.max_anchors < 1) return bad("photometric.max_anchors must be ≥ 1");
  if (!(photometric.edge_inverse_depth_curvature > 0) || photometric.edge_margin_px < 0) {
    return bad("photometric: need edge_inverse_depth_curvature > 0 and edge_margin_px ≥ 0");
  }
  if (photometric.scale_rounds < 1 || !(photometric.min_depth_sigma_relative > 0)) {
    return bad("photometric: need scale_rounds ≥ 1 and min_depth_sigma_relative > 0");
  }
  if (photometric.max_iterations < 0 || photometric.min_pixels < 1 ||
      !(photometric.huber_grey > 0) || !(photometric.max_relative_depth_step > 0) ||
      !(photometric.converged_px >= 0)) {
    return bad(
        "photometric: need max_iterations ≥ 0, min_pixels ≥ 1, huber_grey > 0, "
        "max_relative_depth_step > 0, converged_px ≥ 0");
  }
  return Status::Ok();
}

Result<std::unique_ptr<VisualOdometry>> VisualOdometry::Create(const PinholeCamera& camera,
                                                               const VoOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = ValidateCamera(camera); !s.ok()) return s;
  const int shrink = 1 << std::max(options.pyramid_levels - 1, options.rotation_image_shift);
  if (camera.width < 8 * shrink || camera.height < 8 * shrink) {
    return Status(StatusCode::kInvalidArgument,
                  "VisualOdometry: image too small for the pyramid and the rotation image");
  }
  return std::unique_ptr<VisualOdometry>(new VisualOdometry(camera, options));
}

VisualOdometry::VisualOdometry(const PinholeCamera& camera, const VoOptions& options)
    : camera_(camera), options_(options) {
  for (int& t : fast_threshold_) t = options_.fast_threshold_initial;
}

VisualOdometry::~VisualOdometry() = default;

void VisualOdometry::Reset(const Eigen::Isometry3d& T_W_C) {
  keyframe_.reset();
  previous_.reset();
  start_pose_ = T_W_C;
  T_W_K_ = T_W_prev_ = T_W_C;
  T_K_prev_ = velocity_ = Eigen::Isometry3d::Identity();
  has_stamp_ = false;
  previous_registered_ = false;
  lost_in_row_ = 0;
}

std::shared_ptr<VoFrame> VisualOdometry::BuildFrame(const cv::Mat& grey, const cv::Mat& depth_m) {
  auto frame = std::make_shared<VoFrame>();
  BuildPyramid(grey, depth_m, options_, frame.get());
  BuildRotationImage(options_, frame.get());
  std::vector<cv::KeyPoint> keypoints;
  for (int l = 0; l < options_.pyramid_levels; ++l) {
    DetectCorners(frame->levels[l], l, options_, &fast_threshold_[l], &keypoints);
    AddBucketedFeatures(&keypoints, l, depth_m, camera_, options_, frame.get());
  }
  BuildLookupGrids(frame.get());
  return frame;
}

Eigen::Matrix3d VisualOdometry::InitialRotation(const VoFrame& previous,
                                                const VoFrame& current) const {
  const double s = 1.0 / (1 << options_.rotation_image_shift);
  const double fx = camera_.fx * s, fy = camera_.fy * s, cx = camera_.cx * s, cy = camera_.cy * s;
  const cv::Mat& prev = previous.tiny;
  const cv::Mat& cur = current.tiny;
  const int w = cur.cols, h = cur.rows;
  // Mean squared photometric residual of R_prev_cur, and the normal equations when asked.
  const auto evaluate = [&](const Eigen::Matrix3d& R, Eigen::Matrix3d* H, Eigen::Vector3d* g) {
    double cost = 0;
    int count = 0;
    if (H != nullptr) {
      H->setZero();
      g->setZero();
    }
    for (int v = 1; v < h - 1; ++v) {
      const float* row = cur.ptr<float>(v);
      for (int u = 1; u < w - 1; ++u) {
        const Eigen::Vector3d q = R * Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0);
        if (q.z() <= 0.1) continue;
        const double pu = fx * q.x() / q.z() + cx, pv = fy * q.y() / q.z() + cy;
        if (pu < 1 || pv < 1 || pu >= w - 2 || pv >= h - 2) continue;
        const float fu = static_cast<float>(pu), fv = static_cast<float>(pv);
        const double r = Bilinear(prev, fu, fv) - row[u];
        const double huber = 20.0;
        const double weight = std::abs(r) <= huber ? 1.0 : huber / std::abs(r);
        cost += weight * r * r;
        ++count;
        if (H == nullptr) continue;
        const double gx = Bilinear(previous.tiny_dx, fu, fv);
        const double gy = Bilinear(previous.tiny_dy, fu, fv);
        const double iz = 1.0 / q.z();
        Eigen::Matrix<double, 2, 3> dpi;
        dpi << fx * iz, 0, -fx * q.x() * iz * iz, 0, fy * iz, -fy * q.y() * iz * iz;
        const Eigen::RowVector3d J = Eigen::RowVector2d(gx, gy) * dpi * (-Skew(q));
        *H += weight * J.transpose() * J;
        *g += weight * J.transpose() * r;
      }
    }
    return count > w * h / 4 ? cost / count : std::numeric_limits<double>::infinity();
  };
  const Eigen::Matrix3d start = velocity_.rotation();
  Eigen::Matrix3d R = start;
  Eigen::Matrix3d H;
  Eigen::Vector3d g;
  for (int it = 0; it < 10; ++it) {
    if (!std::isfinite(evaluate(R, &H, &g))) break;
    const Eigen::Vector3d w_step = -(H + 1e-6 * Eigen::Matrix3d::Identity()).ldlt().solve(g);
    if (!w_step.allFinite() || w_step.norm() > 0.3) break;
    R = ExpSo3(w_step) * R;
    if (w_step.norm() < 1e-5) break;
  }
  const double best = std::min(evaluate(Eigen::Matrix3d::Identity(), nullptr, nullptr),
                               evaluate(start, nullptr, nullptr));
  if (evaluate(R, nullptr, nullptr) < best) return R;
  return evaluate(start, nullptr, nullptr) <=
                 evaluate(Eigen::Matrix3d::Identity(), nullptr, nullptr)
             ? start
             : Eigen::Matrix3d::Identity();
}

bool VisualOdometry::Register(const VoFrame& reference, const VoFrame& current,
                              const Eigen::Isometry3d& prior_R_C, double radius_scale,
                              Eigen::Isometry3d* T_R_C, VoEstimate* estimate) const {
  estimate->matches = 0;
  estimate->inliers = 0;
  const Eigen::Isometry3d prior_C_R = prior_R_C.inverse();
  std::vector<Match> matches =
      MatchFeatures(reference, current, prior_C_R, radius_scale, camera_, options_);
  RefineMatchesSubpixel(reference, current, options_, &matches);
  estimate->matches = static_cast<int>(matches.size());
  if (static_cast<int>(matches.size()) < options_.min_inliers) return false;

  const InlierTest test(camera_, options_, reference, matches);
  Eigen::Isometry3d T_C_R;
  if (!RansacPose(reference, current, matches, test, prior_C_R, options_, &T_C_R)) return false;
  std::vector<int> inliers =
      RefineReprojection(reference, matches, test, camera_, options_, &T_C_R);
  if (static_cast<int>(inliers.size()) < options_.min_inliers) return false;
  if (options_.photometric_refinement) {
    RefinePhotometrically(reference, current, matches, test, camera_, options_, &inliers, &T_C_R);
  }
  DescribeRegistration(reference, matches, inliers, T_C_R, camera_, options_, estimate);
  // Orthonormalise against accumulated rounding.
  Eigen::Quaterniond q(T_C_R.linear());
  T_C_R.linear() = q.normalized().toRotationMatrix();
  *T_R_C = T_C_R.inverse();
  return true;
}

Status VisualOdometry::CheckInput(const cv::Mat& grey, const cv::Mat& depth_m,
                                  int64_t stamp_ns) const {
  if (grey.type() != CV_8UC1 || depth_m.type() != CV_32FC1) {
    return Status(StatusCode::kInvalidArgument,
                  "VisualOdometry::Track: need a CV_8UC1 grey image and CV_32FC1 depth");
  }
  if (grey.cols != camera_.width || grey.rows != camera_.height || depth_m.size() != grey.size()) {
    return Status(StatusCode::kInvalidFrameSize,
                  "VisualOdometry::Track: images are " + std::to_string(grey.cols) + "×" +
                      std::to_string(grey.rows) + " (depth " + std::to_string(depth_m.cols) + "×" +
                      std::to_string(depth_m.rows) + "), the camera is " +
                      std::to_string(camera_.width) + "×" + std::to_string(camera_.height));
  }
  if (has_stamp_ && stamp_ns <= last_stamp_ns_) {
    return Status(StatusCode::kInvalidArgument,
                  "VisualOdometry::Track: stamp " + std::to_string(stamp_ns) +
                      " is not after the previous one " + std::to_string(last_stamp_ns_));
  }
  return Status::Ok();
}

Result<VoEstimate> VisualOdometry::Track(const cv::Mat& grey, const cv::Mat& depth_m,
                                         int64_t stamp_ns) {
  if (Status s = CheckInput(grey, depth_m, stamp_ns); !s.ok()) return s;
  has_stamp_ = true;
  last_stamp_ns_ = stamp_ns;

  std::shared_ptr<VoFrame> frame = BuildFrame(grey, depth_m);
  VoEstimate estimate;
  estimate.stamp_ns = stamp_ns;
  estimate.features = static_cast<int>(frame->features.size());
  if (keyframe_ == nullptr) {
    StartTracking(frame, &estimate);
    return estimate;
  }
  Eigen::Isometry3d T_K_C;
  if (RegisterFrame(frame, &T_K_C, &estimate)) {
    AcceptPose(frame, T_K_C, &estimate);
  } else {
    HoldLostPose(frame, &estimate);
  }
  return estimate;
}

void VisualOdometry::StartTracking(const std::shared_ptr<VoFrame>& frame, VoEstimate* estimate) {
  estimate->T_W_C = T_W_prev_;
  if (frame->with_depth < options_.min_inliers) {
    estimate->lost = true;
    return;
  }
  keyframe_ = previous_ = frame;
  T_W_K_ = T_W_prev_;
  T_K_prev_ = velocity_ = Eigen::Isometry3d::Identity();
  previous_registered_ = true;
  estimate->keyframe = true;
  estimate->quality = 1.0;
}

bool VisualOdometry::RegisterFrame(const std::shared_ptr<VoFrame>& frame, Eigen::Isometry3d* T_K_C,
                                   VoEstimate* estimate) {
  // Prior: rotation from the tiny images, translation from the last step.
  Eigen::Isometry3d step = velocity_;
  if (options_.estimate_initial_rotation) step.linear() = InitialRotation(*previous_, *frame);
  const double radius_scale = lost_in_row_ > 0 ? 2.0 : 1.0;
  if (Register(*keyframe_, *frame, T_K_prev_ * step, radius_scale, T_K_C, estimate)) return true;
  if (previous_ == keyframe_ || !previous_registered_) return false;
  // The keyframe is too far away: try the previous frame, which then becomes the keyframe.
  Eigen::Isometry3d T_P_C;
  if (!Register(*previous_, *frame, step, radius_scale, &T_P_C, estimate)) return false;
  keyframe_ = previous_;
  T_W_K_ = T_W_prev_;
  *T_K_C = T_P_C;
  return true;
}

void VisualOdometry::AcceptPose(const std::shared_ptr<VoFrame>& frame,
                                const Eigen::Isometry3d& T_K_C, VoEstimate* estimate) {
  estimate->T_W_C = T_W_K_ * T_K_C;
  estimate->T_prev_C = T_W_prev_.inverse() * estimate->T_W_C;
  velocity_ = lost_in_row_ == 0 ? estimate->T_prev_C : Eigen::Isometry3d::Identity();
  T_W_prev_ = estimate->T_W_C;
  T_K_prev_ = T_K_C;
  lost_in_row_ = 0;
  if (estimate->inliers < options_.keyframe_min_inliers) {
    keyframe_ = frame;
    T_W_K_ = estimate->T_W_C;
    T_K_prev_ = Eigen::Isometry3d::Identity();
    estimate->keyframe = true;
  }
  previous_ = frame;
  previous_registered_ = true;
}

void VisualOdometry::HoldLostPose(const std::shared_ptr<VoFrame>& frame, VoEstimate* estimate) {
  // Keep the last registered frame as `previous_` so that the next rotation prior spans the
  // whole gap.
  estimate->lost = true;
  estimate->quality = 0;
  estimate->inliers = 0;
  estimate->T_W_C = T_W_prev_;
  velocity_ = Eigen::Isometry3d::Identity();
  ++lost_in_row_;
  if (lost_in_row_ >= options_.reinit_after_lost_frames &&
      frame->with_depth >= 2 * options_.min_inliers) {
    keyframe_ = previous_ = frame;
    T_W_K_ = T_W_prev_;
    T_K_prev_ = Eigen::Isometry3d::Identity();
    estimate->reinitialised = true;
    estimate->keyframe = true;
    lost_in_row_ = 0;
  }
}

}  // namespace paintbrush::client::vo
