#include "server/semantics/vop_features.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <Eigen/Geometry>

namespace paintbrush::semantics {
namespace {

constexpr int kMaxColumnSteps = 1024;

// The sRGB transfer curve sampled at 1024 segments over [0, 1], interpolated linearly: within
// 1e-6 of the exact curve and far cheaper than pow() (a VOP converts ~340 colours).
constexpr int kSrgbSegments = 1024;
float ExactSrgbToLinear(double c) {
  return static_cast<float>(c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4));
}
const std::array<float, kSrgbSegments + 2>& SrgbTable() {
  static const std::array<float, kSrgbSegments + 2> table = [] {
    std::array<float, kSrgbSegments + 2> t{};
    for (int i = 0; i <= kSrgbSegments; ++i) t[i] = ExactSrgbToLinear(double(i) / kSrgbSegments);
    t[kSrgbSegments + 1] = t[kSrgbSegments];  // so that c = 1 may read one past its segment
    return t;
  }();
  return table;
}
float SrgbToLinear(float c) {
  c = std::clamp(c, 0.0f, 1.0f);
  const float x = c * kSrgbSegments;
  const int i = static_cast<int>(x);
  const float f = x - static_cast<float>(i);
  const std::array<float, kSrgbSegments + 2>& t = SrgbTable();
  return t[i] + f * (t[i + 1] - t[i]);
}

// Cube root of t > 0: a bit-level first guess (within ~5 %) and two Halley steps (cubic
// convergence: ~1e-4, then float precision).
float CubeRoot(float t) {
  float y = std::bit_cast<float>(std::bit_cast<uint32_t>(t) / 3 + 709921077u);
  for (int step = 0; step < 2; ++step) {
    const float y3 = y * y * y;
    y *= (y3 + 2 * t) / (2 * y3 + t);
  }
  return y;
}

float LabF(float t) {
  constexpr float kDelta = 6.0f / 29.0f;
  return t > kDelta * kDelta * kDelta ? CubeRoot(t) : t / (3 * kDelta * kDelta) + 4.0f / 29.0f;
}

// A tangent basis of the plane with normal n, from the world axis least aligned with n.
void TangentBasis(const Eigen::Vector3f& n, Eigen::Vector3f* t1, Eigen::Vector3f* t2) {
  Eigen::Vector3f axis = Eigen::Vector3f::UnitX();
  if (std::abs(n.y()) < std::abs(n.x()) && std::abs(n.y()) <= std::abs(n.z())) {
    axis = Eigen::Vector3f::UnitY();
  } else if (std::abs(n.z()) < std::abs(n.x()) && std::abs(n.z()) < std::abs(n.y())) {
    axis = Eigen::Vector3f::UnitZ();
  }
  *t1 = (axis - axis.dot(n) * n).normalized();
  *t2 = n.cross(*t1);
}

// Lab colours of the patch in the frame (t1, t2) into `lab` (size² samples), looked up in one
// LabsAt call.
void SamplePatch(const SurfaceColourSource& source, const Eigen::Vector3f& centre,
                 const Eigen::Vector3f& t1, const Eigen::Vector3f& t2, const VopOptions& options,
                 Eigen::Vector3f* lab) {
  const int size = options.patch_size, half = size / 2;
  const size_t samples = static_cast<size_t>(size) * size;
  // Per-thread buffers: ComputeVops runs this on the TBB workers, thousands of times.
  thread_local std::vector<Eigen::Vector3f> points, rgb;
  thread_local std::unique_ptr<bool[]> found;
  thread_local size_t found_capacity = 0;
  points.resize(samples + 1);
  rgb.resize(samples + 1);
  if (found_capacity < samples + 1) {
    found = std::make_unique<bool[]>(samples + 1);
    found_capacity = samples + 1;
  }
  points[0] = centre;
  for (int v = 0; v < size; ++v) {
    for (int u = 0; u < size; ++u) {
      points[1 + static_cast<size_t>(v) * size + u] =
          centre + options.sample_spacing_m *
                       (static_cast<float>(u - half) * t1 + static_cast<float>(v - half) * t2);
    }
  }
  source.LabsAt(points, rgb.data(), found.get());
  const Eigen::Vector3f centre_lab = found[0] ? rgb[0] : Eigen::Vector3f::Zero();
  for (size_t i = 0; i < samples; ++i) lab[i] = found[1 + i] ? rgb[1 + i] : centre_lab;
}

// Gaussian weights of the gradient positions of a patch (row-major, size²), per patch size.
const std::vector<float>& GradientWeights(int size) {
  thread_local int cached_size = -1;
  thread_local std::vector<float> weights;
  if (cached_size != size) {
    const float sigma = 0.5f * static_cast<float>(size / 2);
    weights.resize(static_cast<size_t>(size) * size);
    for (int v = 0; v < size; ++v) {
      for (int u = 0; u < size; ++u) {
        const float du = static_cast<float>(u - size / 2), dv = static_cast<float>(v - size / 2);
        weights[static_cast<size_t>(v) * size + u] =
            std::exp(-(du * du + dv * dv) / (2 * sigma * sigma));
      }
    }
    cached_size = size;
  }
  return weights;
}

// Angle (radians, in the (t1, t2) frame) of the dominant gradient of L over the patch: the peak
// bin of a magnitude- and Gaussian-weighted histogram of gradient directions, refined to the
// weighted mean direction of the gradients in that bin and its two neighbours (a histogram alone
// is only as precise as its bins). 0 for a patch without gradient.
float DominantDirection(const Eigen::Vector3f* lab, const VopOptions& options) {
  const int size = options.patch_size, bins = options.orientation_bins;
  const std::vector<float>& weights = GradientWeights(size);
  constexpr float kTwoPi = 2 * std::numbers::pi_v<float>;
  struct Gradient {
    float gx, gy, weight;
    int bin;
  };
  thread_local std::vector<Gradient> gradients;
  thread_local std::vector<double> histogram;
  gradients.clear();
  histogram.assign(bins, 0.0);
  const auto L = [&](int u, int v) { return lab[static_cast<size_t>(v) * size + u].x(); };
  for (int v = 1; v + 1 < size; ++v) {
    for (int u = 1; u + 1 < size; ++u) {
      const float gx = L(u + 1, v) - L(u - 1, v), gy = L(u, v + 1) - L(u, v - 1);
      const float magnitude = std::hypot(gx, gy);
      if (magnitude < 1e-3f) continue;
      const float weight = weights[static_cast<size_t>(v) * size + u];
      float angle = std::atan2(gy, gx);
      if (angle < 0) angle += kTwoPi;
      const int bin =
          std::min(bins - 1, static_cast<int>(angle / kTwoPi * static_cast<float>(bins)));
      histogram[bin] += weight * magnitude;
      gradients.push_back({gx, gy, weight, bin});
    }
  }
  const int peak =
      static_cast<int>(std::max_element(histogram.begin(), histogram.end()) - histogram.begin());
  if (histogram[peak] <= 0) return 0;
  double sx = 0, sy = 0;
  for (const Gradient& g : gradients) {
    const int distance = std::abs(g.bin - peak);
    if (std::min(distance, bins - distance) > 1) continue;
    sx += g.weight * g.gx;
    sy += g.weight * g.gy;
  }
  return static_cast<float>(std::atan2(sy, sx));
}

}  // namespace

Eigen::Vector3f RgbToLab(const Eigen::Vector3f& rgb) {
  const float r = SrgbToLinear(rgb.x()), g = SrgbToLinear(rgb.y()), b = SrgbToLinear(rgb.z());
  // sRGB (D65) to XYZ, normalised by the D65 white point.
  const float x = (0.4124564f * r + 0.3575761f * g + 0.1804375f * b) / 0.95047f;
  const float y = 0.2126729f * r + 0.7151522f * g + 0.0721750f * b;
  const float z = (0.0193339f * r + 0.1191920f * g + 0.9503041f * b) / 1.08883f;
  const float fx = LabF(x), fy = LabF(y), fz = LabF(z);
  return {116.0f * fy - 16.0f, 500.0f * (fx - fy), 200.0f * (fy - fz)};
}

void SurfaceColourSource::LabsAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* lab,
                                 bool* found) const {
  ColoursAt(points_W, lab, found);
  for (size_t i = 0; i < points_W.size(); ++i) {
    if (found[i]) lab[i] = RgbToLab(lab[i]);
  }
}

void SurfaceColourSource::ColoursAt(std::span<const Eigen::Vector3f> points_W, Eigen::Vector3f* rgb,
                                    bool* found) const {
  for (size_t i = 0; i < points_W.size(); ++i) found[i] = ColourAt(points_W[i], &rgb[i]);
}

const VoxelColourSource::Slot* VoxelColourSource::Find(const VoxelKey& key) const {
  if (slots_.empty()) return nullptr;
  const size_t mask = slots_.size() - 1;
  for (size_t i = VoxelKeyHash{}(key)&mask;; i = (i + 1) & mask) {
    const Slot& slot = slots_[i];
    if (!slot.used) return nullptr;
    if (slot.key == key) return &slot;
  }
}

void VoxelColourSource::Grow() {
  std::vector<Slot> old = std::move(slots_);
  slots_.assign(std::max<size_t>(64, 2 * old.size()), Slot{});
  size_ = 0;
  for (const Slot& slot : old) {
    if (slot.used) Set(slot.key, slot.rgb);
  }
}

void VoxelColourSource::Set(const VoxelKey& key, const Eigen::Vector3f& rgb) {
  if (2 * (size_ + 1) > slots_.size()) Grow();
  const size_t mask = slots_.size() - 1;
  for (size_t i = VoxelKeyHash{}(key)&mask;; i = (i + 1) & mask) {
    Slot& slot = slots_[i];
    if (!slot.used) {
      slot = {key, rgb, true};
      ++size_;
      return;
    }
    if (slot.key == key) {
      slot.rgb = rgb;
      return;
    }
  }
}

bool VoxelColourSource::ColourAt(const Eigen::Vector3f& p_W, Eigen::Vector3f* rgb) const {
  const VoxelKey key = VoxelKeyAt(p_W, voxel_size_m_);
  if (const Slot* slot = Find(key)) {
    *rgb = slot->rgb;
    return true;
  }
  // Nearest voxel centre among the 26 neighbours (first in x, y, z order on ties).
  float best = std::numeric_limits<float>::infinity();
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const VoxelKey n{key.x + dx, key.y + dy, key.z + dz};
        const Slot* slot = Find(n);
        if (slot == nullptr) continue;
        const float d = (VoxelCentre(n, voxel_size_m_) - p_W).squaredNorm();
        if (d < best) {
          best = d;
          *rgb = slot->rgb;
        }
      }
    }
  }
  return std::isfinite(best);
}

Status Validate(const VopOptions& o) {
  if (o.patch_size < 3 || o.patch_size > 63 || o.patch_size % 2 == 0) {
    return {StatusCode::kInvalidArgument, "VopOptions.patch_size must be odd and in [3, 63]"};
  }
  if (!(o.sample_spacing_m > 0)) {
    return {StatusCode::kInvalidArgument, "VopOptions.sample_spacing_m must be > 0"};
  }
  if (!(o.up_W.norm() > 0.5f)) {
    return {StatusCode::kInvalidArgument, "VopOptions.up_W must be a unit vector"};
  }
  if (o.orientation_bins < 4 || o.orientation_bins > 360) {
    return {StatusCode::kInvalidArgument, "VopOptions.orientation_bins must be in [4, 360]"};
  }
  if (!(o.column_step_m > 0)) {
    return {StatusCode::kInvalidArgument, "VopOptions.column_step_m must be > 0"};
  }
  if (!(o.column_max_gap_m >= 0)) {
    return {StatusCode::kInvalidArgument, "VopOptions.column_max_gap_m must be >= 0"};
  }
  if (!(o.column_max_height_m >= 0 && o.column_max_height_m <= kMaxColumnSteps * o.column_step_m)) {
    return {StatusCode::kInvalidArgument,
            "VopOptions.column_max_height_m must be in [0, 1024 column_step_m]"};
  }
  return Status::Ok();
}

VopLayout VopLayoutOf(const VopOptions& options) {
  const int normal = options.patch_size * options.patch_size * 3;
  return {normal, normal + 3, normal + 4};
}

int VopFeatureSize(const VopOptions& options) { return VopLayoutOf(options).top + 1; }

float ColumnTop(const SurfaceColourSource& source, const Eigen::Vector3f& p_W, float height,
                const VopOptions& options) {
  if (!(height < options.column_max_height_m)) return height;
  const int steps = std::min(
      kMaxColumnSteps,
      static_cast<int>(std::ceil((options.column_max_height_m - height) / options.column_step_m)));
  const Eigen::Vector3f step = options.column_step_m * options.up_W.normalized();
  // Probed a few steps at a time: most surfaces (the ground) have nothing above them, and their
  // walk ends within the first few steps.
  constexpr int kChunk = 8;
  std::array<Eigen::Vector3f, kChunk> points, rgb;
  bool found[kChunk];
  float top = height, gap = 0;
  for (int k0 = 0; k0 < steps; k0 += kChunk) {
    const int n = std::min(kChunk, steps - k0);
    for (int k = 0; k < n; ++k) points[k] = p_W + static_cast<float>(k0 + k + 1) * step;
    source.ColoursAt(std::span(points.data(), n), rgb.data(), found);
    for (int k = 0; k < n; ++k) {
      if (found[k]) {
        top = height + static_cast<float>(k0 + k + 1) * options.column_step_m;
        gap = 0;
      } else if ((gap += options.column_step_m) > options.column_max_gap_m + 1e-6f) {
        return std::min(top, options.column_max_height_m);
      }
    }
  }
  return std::min(top, options.column_max_height_m);
}

void ComputeVop(const SurfaceColourSource& source, const SurfacePoint& point,
                const VopOptions& options, float* out) {
  const int samples = options.patch_size * options.patch_size;
  Eigen::Vector3f n = point.normal_W;
  n = n.squaredNorm() > 0 ? n.normalized() : Eigen::Vector3f(options.up_W.normalized());
  Eigen::Vector3f t1, t2;
  TangentBasis(n, &t1, &t2);
  thread_local std::vector<Eigen::Vector3f> lab;
  lab.resize(samples);
  SamplePatch(source, point.position_W, t1, t2, options, lab.data());
  // Rotate the frame to the dominant direction and sample again (rather than resampling the first
  // patch, which would blur it).
  const float angle = DominantDirection(lab.data(), options);
  if (angle != 0) {
    const float c = std::cos(angle), s = std::sin(angle);
    const Eigen::Vector3f r1 = (c * t1 + s * t2).normalized();
    const Eigen::Vector3f r2 = n.cross(r1);
    SamplePatch(source, point.position_W, r1, r2, options, lab.data());
  }
  for (int i = 0; i < samples; ++i) {
    out[3 * i + 0] = lab[i].x();
    out[3 * i + 1] = lab[i].y();
    out[3 * i + 2] = lab[i].z();
  }
  const VopLayout layout = VopLayoutOf(options);
  out[layout.normal + 0] = n.x();
  out[layout.normal + 1] = n.y();
  out[layout.normal + 2] = n.z();
  const float height = point.position_W.dot(options.up_W.normalized()) - options.ground_height_m;
  out[layout.height] = height;
  out[layout.top] = ColumnTop(source, point.position_W, height, options);
}

void ComputeVops(const SurfaceColourSource& source, std::span<const SurfacePoint> points,
                 const VopOptions& options, float* out) {
  const size_t dim = static_cast<size_t>(VopFeatureSize(options));
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points.size(), 16), [&](const auto& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) {
      ComputeVop(source, points[i], options, out + i * dim);
    }
  });
}

}  // namespace paintbrush::semantics
