#include "client/sim/room_scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numbers>
#include <opencv2/core/utility.hpp>
#include <utility>

#include "client/sim/seeded_random.h"

namespace paintbrush::client {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kPi = std::numbers::pi;
constexpr int kMaxObjects = 255 - kFirstObjectSurface + 1;

const Eigen::Vector3d kRoomMin(-RoomScene::kHalfX, -RoomScene::kHalfY, 0.0);
const Eigen::Vector3d kRoomMax(RoomScene::kHalfX, RoomScene::kHalfY, RoomScene::kHeight);
// One point light below the ceiling, off centre so that the walls are lit differently.
const Eigen::Vector3d kLight_W(0.5, -0.4, 2.6);
constexpr double kAmbient = 0.4;
constexpr double kDiffuse = 0.6;
// Fine grain on every surface (so that every surface has texture for stereo and odometry).
constexpr double kGrainScaleM = 0.03;
constexpr double kGrainAmplitude = 0.16;

using Pattern = SurfaceAppearance::Pattern;

// Room faces, indexed by surface id − 1 (floor, ceiling, −x, +x, −y, +y). Face coordinates (s, t):
// floor and ceiling (x, y); walls ±x (y, z); walls ±y (z, x), so stripes on ±x are vertical and on
// ±y horizontal.
const std::array<SurfaceAppearance, 6> kRoomAppearance = {{
    {{70, 100, 150}, {115, 155, 205}, Pattern::kChecker, 0.5},   // floor: brown tiles
    {{225, 228, 230}, {195, 200, 205}, Pattern::kNoise, 0.4},    // ceiling: off-white
    {{190, 150, 110}, {225, 200, 170}, Pattern::kStripes, 0.2},  // −x: blue, vertical stripes
    {{120, 170, 120}, {170, 215, 170}, Pattern::kNoise, 0.3},    // +x: green, blotches
    {{130, 150, 220}, {175, 195, 245}, Pattern::kStripes, 0.3},  // −y: salmon, horizontal stripes
    {{120, 200, 215}, {185, 235, 245}, Pattern::kChecker, 0.4},  // +y: yellow tiles
}};

// Distinct saturated object colours (BGR).
const std::array<cv::Vec3b, 10> kPalette = {{
    {45, 45, 205},   // red
    {30, 135, 245},  // orange
    {40, 215, 235},  // yellow
    {60, 200, 120},  // lime
    {50, 120, 30},   // dark green
    {170, 160, 20},  // teal
    {210, 100, 30},  // blue
    {170, 50, 110},  // purple
    {190, 70, 220},  // magenta
    {30, 70, 120},   // brown
}};

// --- Procedural textures ---------------------------------------------------------------------

// Hash of a lattice point to [0, 1).
double LatticeValue(int64_t x, int64_t y, int64_t z, uint32_t salt) {
  uint64_t h = static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull ^
               static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4Full ^
               static_cast<uint64_t>(z) * 0x165667B19E3779F9ull ^
               static_cast<uint64_t>(salt) * 0xD6E8FEB86659FD93ull;
  h = (h ^ (h >> 30)) * 0xBF58476D1CE4E5B9ull;
  h = (h ^ (h >> 27)) * 0x94D049BB133111EBull;
  h ^= h >> 31;
  return static_cast<double>(h >> 11) * 0x1.0p-53;
}

double Smooth(double f) { return f * f * (3.0 - 2.0 * f); }
double Lerp(double a, double b, double f) { return a + (b - a) * f; }

// Value noise in [0, 1] with unit lattice spacing.
double ValueNoise2(double x, double y, uint32_t salt) {
  const double fx = std::floor(x), fy = std::floor(y);
  const auto ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy);
  const double sx = Smooth(x - fx), sy = Smooth(y - fy);
  return Lerp(Lerp(LatticeValue(ix, iy, 0, salt), LatticeValue(ix + 1, iy, 0, salt), sx),
              Lerp(LatticeValue(ix, iy + 1, 0, salt), LatticeValue(ix + 1, iy + 1, 0, salt), sx),
              sy);
}

double ValueNoise3(const Eigen::Vector3d& p, uint32_t salt) {
  const Eigen::Vector3d f = p.array().floor();
  const auto ix = static_cast<int64_t>(f.x()), iy = static_cast<int64_t>(f.y()),
             iz = static_cast<int64_t>(f.z());
  const double sx = Smooth(p.x() - f.x()), sy = Smooth(p.y() - f.y()), sz = Smooth(p.z() - f.z());
  double layer[2];
  for (int dz = 0; dz < 2; ++dz) {
    layer[dz] =
        Lerp(Lerp(LatticeValue(ix, iy, iz + dz, salt), LatticeValue(ix + 1, iy, iz + dz, salt), sx),
             Lerp(LatticeValue(ix, iy + 1, iz + dz, salt),
                  LatticeValue(ix + 1, iy + 1, iz + dz, salt), sx),
             sy);
  }
  return Lerp(layer[0], layer[1], sz);
}

// Soft threshold of two octaves of noise: blotches with smooth edges.
double Blotches(double n1, double n2) {
  const double n = 0.65 * n1 + 0.35 * n2;
  return std::clamp((n - 0.35) / 0.3, 0.0, 1.0);
}

bool Odd(double x) { return (static_cast<int64_t>(std::floor(x)) & 1) != 0; }

// Mix of base and accent (0 = base, 1 = accent) on a flat face with face coordinates (s, t).
double FlatPattern(const SurfaceAppearance& a, double s, double t, uint32_t salt) {
  const double u = s / a.scale_m, v = t / a.scale_m;
  switch (a.pattern) {
    case Pattern::kChecker:
      return Odd(std::floor(u) + std::floor(v)) ? 1.0 : 0.0;
    case Pattern::kStripes:
      return Odd(u) ? 1.0 : 0.0;
    case Pattern::kNoise:
      return Blotches(ValueNoise2(u, v, salt), ValueNoise2(2 * u, 2 * v, salt + 1));
  }
  return 0.0;
}

// The same on a sphere; q_S is the unit normal in the sphere's texture frame.
double SpherePattern(const SurfaceAppearance& a, const Eigen::Vector3d& q_S, double radius,
                     uint32_t salt) {
  switch (a.pattern) {
    case Pattern::kChecker: {  // eight segments and two caps, like a beach ball
      if (std::abs(q_S.z()) > 0.93) return 0.5;
      return Odd((std::atan2(q_S.y(), q_S.x()) + kPi) / (kPi / 4)) ? 1.0 : 0.0;
    }
    case Pattern::kStripes:
      return Odd(q_S.z() * radius / a.scale_m) ? 1.0 : 0.0;
    case Pattern::kNoise: {
      const Eigen::Vector3d p = q_S * (radius / a.scale_m);
      return Blotches(ValueNoise3(p, salt), ValueNoise3(2 * p, salt + 1));
    }
  }
  return 0.0;
}

// Final BGR of a surface point: albedo from the pattern and grain, times the lighting.
cv::Vec3b Shade(const SurfaceAppearance& a, double pattern, double grain,
                const Eigen::Vector3d& p_W, const Eigen::Vector3d& normal_W) {
  const Eigen::Vector3d to_light = (kLight_W - p_W).normalized();
  const double light = kAmbient + kDiffuse * std::max(0.0, normal_W.dot(to_light));
  const double factor = light * (1.0 - 0.5 * kGrainAmplitude + kGrainAmplitude * grain);
  cv::Vec3b out;
  for (int c = 0; c < 3; ++c) {
    out[c] = cv::saturate_cast<uchar>(Lerp(a.base_bgr[c], a.accent_bgr[c], pattern) * factor);
  }
  return out;
}

// --- Distances -------------------------------------------------------------------------------

// Signed distance to the surface of an axis-aligned box of half extents h centred at the origin,
// positive outside. Exact.
double BoxSignedDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& h) {
  const Eigen::Vector3d q = p.cwiseAbs() - h;
  return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
}

double BoxSignedDistance(const RoomBox& box, const Eigen::Vector3d& p_W) {
  return BoxSignedDistance(box.R_W_B.transpose() * (p_W - box.centre_W), box.half_extents);
}

double SphereSignedDistance(const RoomSphere& sphere, const Eigen::Vector3d& p_W) {
  return (p_W - sphere.centre_W).norm() - sphere.radius;
}

// Signed distance to the room's boundary, positive inside the room.
double RoomInsideDistance(const Eigen::Vector3d& p_W) {
  const Eigen::Vector3d centre = 0.5 * (kRoomMin + kRoomMax);
  return -BoxSignedDistance(p_W - centre, 0.5 * (kRoomMax - kRoomMin));
}

// --- Layout ----------------------------------------------------------------------------------

Eigen::Matrix3d RotationZ(double yaw) {
  return Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// Horizontal footprint of an object as a 2D shape: distance from a point of the floor plane.
struct Footprint {
  Eigen::Vector2d centre;
  Eigen::Matrix2d R;           // footprint axes (boxes); identity for discs
  Eigen::Vector2d half{0, 0};  // box half sides, or (radius, 0) for a disc
  bool disc = false;

  double Distance(const Eigen::Vector2d& p) const {
    if (disc) return (p - centre).norm() - half.x();
    const Eigen::Vector2d q = (R.transpose() * (p - centre)).cwiseAbs() - half;
    return q.cwiseMax(0.0).norm() + std::min(q.maxCoeff(), 0.0);
  }
  double BoundingRadius() const { return disc ? half.x() : half.norm(); }
  bool InsideRoom(double gap) const {
    const double ex = disc ? half.x() : std::abs(R(0, 0)) * half.x() + std::abs(R(0, 1)) * half.y();
    const double ey = disc ? half.x() : std::abs(R(1, 0)) * half.x() + std::abs(R(1, 1)) * half.y();
    return std::abs(centre.x()) + ex <= RoomScene::kHalfX - gap &&
           std::abs(centre.y()) + ey <= RoomScene::kHalfY - gap;
  }
};

class LayoutBuilder {
 public:
  LayoutBuilder(uint32_t seed, const RoomTrajectory& trajectory) : random_(seed, /*stream=*/3) {
    for (const Eigen::Vector3d& p : trajectory.SamplePath(kPathSamples))
      path_.push_back(p.head<2>());
    palette_.assign(kPalette.begin(), kPalette.end());
    for (size_t i = palette_.size() - 1; i > 0; --i) {  // Fisher–Yates with our own generator
      std::swap(palette_[i], palette_[random_.UniformInt(0, static_cast<int>(i))]);
    }
  }

  RoomLayout Build() {
    RoomLayout layout;
    const int box_count = random_.UniformInt(4, 6);
    for (int i = 0; i < box_count; ++i) {
      const bool axis_aligned = i < 2;
      for (int attempt = 0; attempt < kAttempts; ++attempt) {
        const Eigen::Vector3d half(random_.Uniform(0.15, 0.45), random_.Uniform(0.15, 0.45),
                                   random_.Uniform(0.15, 0.5));
        const double yaw = axis_aligned ? 0.0 : random_.Uniform(0.2, kPi / 2 - 0.2);
        const Eigen::Vector2d centre = RandomCentre(/*inner=*/i == 0);
        Footprint footprint{centre, RotationZ(yaw).topLeftCorner<2, 2>(), half.head<2>(), false};
        if (!Fits(footprint)) continue;
        RoomBox box;
        box.centre_W = Eigen::Vector3d(centre.x(), centre.y(), half.z());
        box.half_extents = half;
        box.R_W_B = RotationZ(yaw);
        box.appearance = NextAppearance(/*sphere=*/false);
        layout.boxes.push_back(box);
        footprints_.push_back(footprint);
        break;
      }
    }
    const int sphere_count = random_.UniformInt(3, 4);
    int placed = 0;
    // One sphere on the first box top that is big enough (its footprint is inside the box's).
    for (const RoomBox& box : layout.boxes) {
      const double room = std::min(box.half_extents.x(), box.half_extents.y());
      if (room < 0.2) continue;
      RoomSphere sphere;
      sphere.radius = random_.Uniform(0.12, std::min(0.25, room));
      sphere.centre_W = box.centre_W + Eigen::Vector3d(0, 0, box.half_extents.z() + sphere.radius);
      sphere.R_W_S = RandomRotation();
      sphere.appearance = NextAppearance(/*sphere=*/true);
      layout.spheres.push_back(sphere);
      ++placed;
      break;
    }
    const size_t spheres_on_boxes = layout.spheres.size();
    for (; placed < sphere_count; ++placed) {
      for (int attempt = 0; attempt < kAttempts; ++attempt) {
        const double radius = random_.Uniform(0.15, 0.4);
        const Eigen::Vector2d centre =
            RandomCentre(/*inner=*/layout.spheres.size() == spheres_on_boxes);
        Footprint footprint{centre, Eigen::Matrix2d::Identity(), {radius, 0}, true};
        if (!Fits(footprint)) continue;
        RoomSphere sphere;
        sphere.radius = radius;
        sphere.centre_W = Eigen::Vector3d(centre.x(), centre.y(), radius);
        sphere.R_W_S = RandomRotation();
        sphere.appearance = NextAppearance(/*sphere=*/true);
        layout.spheres.push_back(sphere);
        footprints_.push_back(footprint);
        break;
      }
    }
    return layout;
  }

 private:
  static constexpr int kPathSamples = 1440;  // ~1 cm apart along the path
  static constexpr int kAttempts = 400;
  static constexpr double kWallGap = 0.05;
  static constexpr double kObjectGap = 0.1;
  static constexpr double kInnerHalfX = 1.5;
  static constexpr double kInnerHalfY = 0.6;

  // A footprint centre anywhere in the room, or in the middle (inside the loop of the path, where
  // the camera mostly looks) for the first box and the first floor sphere.
  Eigen::Vector2d RandomCentre(bool inner) {
    const double x = inner ? kInnerHalfX : RoomScene::kHalfX;
    const double y = inner ? kInnerHalfY : RoomScene::kHalfY;
    return {random_.Uniform(-x, x), random_.Uniform(-y, y)};
  }

  // Inside the room, clear of the path and of the objects placed so far.
  bool Fits(const Footprint& candidate) const {
    if (!candidate.InsideRoom(kWallGap)) return false;
    for (const Footprint& other : footprints_) {
      if ((candidate.centre - other.centre).norm() <
          candidate.BoundingRadius() + other.BoundingRadius() + kObjectGap) {
        return false;
      }
    }
    for (const Eigen::Vector2d& p : path_) {
      if (candidate.Distance(p) < RoomScene::kPathClearanceM) return false;
    }
    return true;
  }

  SurfaceAppearance NextAppearance(bool sphere) {
    SurfaceAppearance a;
    a.base_bgr = palette_[next_colour_++ % palette_.size()];
    a.pattern = static_cast<Pattern>(random_.UniformInt(0, 2));
    const bool dark_accent = a.pattern == Pattern::kNoise;
    for (int c = 0; c < 3; ++c) {
      a.accent_bgr[c] = static_cast<uchar>(
          dark_accent ? 0.45 * a.base_bgr[c] : a.base_bgr[c] + 0.6 * (255 - a.base_bgr[c]));
    }
    switch (a.pattern) {
      case Pattern::kChecker:
        a.scale_m = random_.Uniform(0.08, 0.15);
        break;
      case Pattern::kStripes:
        a.scale_m = random_.Uniform(0.05, 0.1);
        break;
      case Pattern::kNoise:
        a.scale_m = random_.Uniform(sphere ? 0.06 : 0.08, sphere ? 0.12 : 0.15);
        break;
    }
    return a;
  }

  Eigen::Matrix3d RandomRotation() {
    Eigen::Vector3d axis(random_.Uniform(-1, 1), random_.Uniform(-1, 1), random_.Uniform(-1, 1));
    if (axis.norm() < 1e-3) axis = Eigen::Vector3d::UnitX();
    return Eigen::AngleAxisd(random_.Uniform(0, 2 * kPi), axis.normalized()).toRotationMatrix();
  }

  SeededRandom random_;
  std::vector<Eigen::Vector2d> path_;
  std::vector<cv::Vec3b> palette_;
  size_t next_colour_ = 0;
  std::vector<Footprint> footprints_;
};

// Pixels (inclusive, clamped to the image) that can see a sphere of radius r centred at c_C in
// the camera frame: the exact extent of its projection (tangent planes through the camera centre
// containing the image axes), widened by a pixel. The whole image when the sphere reaches the
// camera plane. Used to skip objects away from a pixel, so render time grows with object area.
struct PixelRect {
  int u0 = 0, u1 = -1, v0 = 0, v1 = -1;
  bool Contains(int u, int v) const { return u >= u0 && u <= u1 && v >= v0 && v <= v1; }
};

PixelRect SphereScreenRect(const Eigen::Vector3d& c_C, double r, const PinholeCamera& camera) {
  PixelRect rect;
  if (c_C.z() < -r) return rect;  // entirely behind the camera
  if (c_C.z() <= r * 1.0001) return {0, camera.width - 1, 0, camera.height - 1};
  const double denominator = c_C.z() * c_C.z() - r * r;
  // Extent along one image axis: roots x of (c_a − x c_z)² = r² (1 + x²).
  auto extent = [&](double c_a, double f, double principal, int size, int* lo, int* hi) {
    const double root = r * std::sqrt(std::max(0.0, c_a * c_a + denominator));
    const double x0 = (c_a * c_C.z() - root) / denominator;
    const double x1 = (c_a * c_C.z() + root) / denominator;
    const double p0 = std::floor(f * x0 + principal) - 1, p1 = std::ceil(f * x1 + principal) + 1;
    *lo = static_cast<int>(std::clamp(p0, 0.0, static_cast<double>(size)));
    *hi = static_cast<int>(std::clamp(p1, -1.0, static_cast<double>(size - 1)));
  };
  extent(c_C.x(), camera.fx, camera.cx, camera.width, &rect.u0, &rect.u1);
  extent(c_C.y(), camera.fy, camera.cy, camera.height, &rect.v0, &rect.v1);
  return rect;
}

}  // namespace

RoomScene::RoomScene(uint32_t seed) : RoomScene(RandomLayout(seed, RoomTrajectory(seed))) {}

RoomScene::RoomScene(RoomLayout layout) : layout_(std::move(layout)) {
  CV_Assert(static_cast<int>(layout_.boxes.size() + layout_.spheres.size()) <= kMaxObjects);
}

RoomLayout RoomScene::RandomLayout(uint32_t seed, const RoomTrajectory& trajectory) {
  return LayoutBuilder(seed, trajectory).Build();
}

RoomRender RoomScene::Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const {
  RoomRender out;
  Render(camera, T_W_C, /*with_colour=*/true, &out);
  return out;
}

cv::Mat RoomScene::RenderDepth(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const {
  RoomRender out;
  Render(camera, T_W_C, /*with_colour=*/false, &out);
  return out.depth_m;
}

cv::Mat RoomScene::RenderColour(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C) const {
  return Render(camera, T_W_C).colour_bgr;
}

void RoomScene::Render(const PinholeCamera& camera, const Eigen::Isometry3d& T_W_C,
                       bool with_colour, RoomRender* out) const {
  const int width = camera.width, height = camera.height;
  out->depth_m.create(height, width, CV_32FC1);
  out->surface_id.create(height, width, CV_8UC1);
  if (with_colour) {
    out->colour_bgr.create(height, width, CV_8UC3);
  } else {
    out->colour_bgr.release();
  }

  const Eigen::Matrix3d R_W_C = T_W_C.linear();
  const Eigen::Vector3d o_W = T_W_C.translation();

  // Per-view constants. The ray of pixel (u, v) is o + t·d with d_C = ((u−cx)/fx, (v−cy)/fy, 1),
  // so the ray parameter t at a hit is the depth along the optical axis.
  const Eigen::Matrix3d R_C_W = R_W_C.transpose();
  struct BoxInView {
    Eigen::Matrix3d R_B_C;  // camera directions into the box frame
    Eigen::Vector3d o_B;    // camera centre in the box frame
    Eigen::Vector3d half;
    PixelRect rect;  // of its bounding sphere
  };
  std::vector<BoxInView> boxes;
  boxes.reserve(layout_.boxes.size());
  for (const RoomBox& box : layout_.boxes) {
    boxes.push_back(
        {box.R_W_B.transpose() * R_W_C, box.R_W_B.transpose() * (o_W - box.centre_W),
         box.half_extents,
         SphereScreenRect(R_C_W * (box.centre_W - o_W), box.half_extents.norm(), camera)});
  }
  struct SphereInView {
    Eigen::Vector3d oc_W;  // camera centre relative to the sphere centre
    double c;              // |oc|² − r²
    PixelRect rect;
  };
  std::vector<SphereInView> spheres;
  spheres.reserve(layout_.spheres.size());
  for (const RoomSphere& s : layout_.spheres) {
    const Eigen::Vector3d oc = o_W - s.centre_W;
    spheres.push_back({oc, oc.squaredNorm() - s.radius * s.radius,
                       SphereScreenRect(R_C_W * (s.centre_W - o_W), s.radius, camera)});
  }
  std::vector<double> x_of_column(width);
  for (int u = 0; u < width; ++u) x_of_column[u] = (u - camera.cx) / camera.fx;
  const int first_sphere_id = kFirstObjectSurface + static_cast<int>(boxes.size());

  auto render_rows = [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v) {
      const double y = (v - camera.cy) / camera.fy;
      float* depth_row = out->depth_m.ptr<float>(v);
      uchar* id_row = out->surface_id.ptr<uchar>(v);
      cv::Vec3b* colour_row = with_colour ? out->colour_bgr.ptr<cv::Vec3b>(v) : nullptr;
      for (int u = 0; u < width; ++u) {
        const Eigen::Vector3d d_C(x_of_column[u], y, 1.0);
        const Eigen::Vector3d d_W = R_W_C * d_C;

        // The room from inside: the nearest of the three faces the ray heads for.
        double best_t = kInf;
        int best_id = kNoSurface;
        int best_axis = -1;
        for (int k = 0; k < 3; ++k) {
          if (d_W[k] == 0.0) continue;
          const double t = ((d_W[k] > 0 ? kRoomMax[k] : kRoomMin[k]) - o_W[k]) / d_W[k];
          if (t < best_t) {
            best_t = t;
            best_axis = k;
          }
        }
        if (best_axis >= 0 && best_t > 0) {
          static constexpr int kFaceIds[3][2] = {
              {kWallMinusX, kWallPlusX}, {kWallMinusY, kWallPlusY}, {kFloor, kCeiling}};
          best_id = kFaceIds[best_axis][d_W[best_axis] > 0 ? 1 : 0];
        } else {
          best_t = kInf;
        }

        // Boxes: slab test in the box frame; t is the entry point.
        int best_object = -1;
        for (size_t i = 0; i < boxes.size(); ++i) {
          const BoxInView& b = boxes[i];
          if (!b.rect.Contains(u, v)) continue;
          const Eigen::Vector3d d_B = b.R_B_C * d_C;
          double t_near = -kInf, t_far = kInf;
          int near_axis = -1;
          for (int k = 0; k < 3; ++k) {
            const double inv = 1.0 / d_B[k];
            double t0 = (-b.half[k] - b.o_B[k]) * inv, t1 = (b.half[k] - b.o_B[k]) * inv;
            if (t0 > t1) std::swap(t0, t1);
            if (t0 > t_near) {
              t_near = t0;
              near_axis = k;
            }
            t_far = std::min(t_far, t1);
          }
          if (near_axis >= 0 && t_near <= t_far && t_near > 0 && t_near < best_t) {
            best_t = t_near;
            best_id = kFirstObjectSurface + static_cast<int>(i);
            best_axis = near_axis;
            best_object = static_cast<int>(i);
          }
        }
        // Spheres: nearer root of |oc + t d|² = r², in the cancellation-free form t = c / q.
        const double dd = d_W.squaredNorm();
        for (size_t i = 0; i < spheres.size(); ++i) {
          if (!spheres[i].rect.Contains(u, v)) continue;
          const double b = d_W.dot(spheres[i].oc_W);
          if (b >= 0) continue;  // centre behind or beside the camera
          const double disc = b * b - dd * spheres[i].c;
          if (disc < 0) continue;
          const double t = spheres[i].c / (-b + std::sqrt(disc));
          if (t > 0 && t < best_t) {
            best_t = t;
            best_id = first_sphere_id + static_cast<int>(i);
            best_object = static_cast<int>(i);
          }
        }

        id_row[u] = static_cast<uchar>(best_id);
        depth_row[u] = best_id == kNoSurface ? 0.0f : static_cast<float>(best_t);
        if (!with_colour) continue;
        if (best_id == kNoSurface) {
          colour_row[u] = cv::Vec3b(0, 0, 0);
          continue;
        }

        const Eigen::Vector3d p_W = o_W + best_t * d_W;
        if (best_id < kFirstObjectSurface) {
          const int k = best_axis;
          Eigen::Vector3d normal_W = Eigen::Vector3d::Zero();
          normal_W[k] = d_W[k] > 0 ? -1.0 : 1.0;  // faces point into the room
          const double s = k == 0 ? p_W.y() : k == 1 ? p_W.z() : p_W.x();
          const double t = k == 0 ? p_W.z() : k == 1 ? p_W.x() : p_W.y();
          const SurfaceAppearance& a = kRoomAppearance[best_id - 1];
          const auto salt = static_cast<uint32_t>(best_id);
          colour_row[u] =
              Shade(a, FlatPattern(a, s, t, salt),
                    ValueNoise2(s / kGrainScaleM, t / kGrainScaleM, salt + 100), p_W, normal_W);
        } else if (best_id < first_sphere_id) {
          const BoxInView& b = boxes[best_object];
          const RoomBox& box = layout_.boxes[best_object];
          const Eigen::Vector3d d_B = b.R_B_C * d_C;
          const Eigen::Vector3d p_B = b.o_B + best_t * d_B;
          const int k = best_axis;
          Eigen::Vector3d normal_B = Eigen::Vector3d::Zero();
          normal_B[k] = d_B[k] > 0 ? -1.0 : 1.0;
          const double s = p_B[(k + 1) % 3], t = p_B[(k + 2) % 3];
          const auto salt = static_cast<uint32_t>(best_id * 16 + k);
          colour_row[u] = Shade(box.appearance, FlatPattern(box.appearance, s, t, salt),
                                ValueNoise2(s / kGrainScaleM, t / kGrainScaleM, salt + 100), p_W,
                                box.R_W_B * normal_B);
        } else {
          const RoomSphere& sphere = layout_.spheres[best_object];
          const Eigen::Vector3d normal_W = (p_W - sphere.centre_W) / sphere.radius;
          const Eigen::Vector3d q_S = sphere.R_W_S.transpose() * normal_W;
          const auto salt = static_cast<uint32_t>(best_id * 16);
          colour_row[u] =
              Shade(sphere.appearance, SpherePattern(sphere.appearance, q_S, sphere.radius, salt),
                    ValueNoise3(q_S * (sphere.radius / kGrainScaleM), salt + 100), p_W, normal_W);
        }
      }
    }
  };
  // About 16 rows per stripe: enough stripes to balance two cores, few enough to be cheap.
  cv::parallel_for_(cv::Range(0, height), render_rows, std::max(1.0, height / 16.0));
}

double RoomScene::DistanceToSurface(const Eigen::Vector3d& p_W) const {
  double d = std::abs(RoomInsideDistance(p_W));
  for (const RoomBox& box : layout_.boxes) d = std::min(d, std::abs(BoxSignedDistance(box, p_W)));
  for (const RoomSphere& s : layout_.spheres)
    d = std::min(d, std::abs(SphereSignedDistance(s, p_W)));
  return d;
}

double RoomScene::SignedDistance(const Eigen::Vector3d& p_W) const {
  bool solid = RoomInsideDistance(p_W) < 0;
  for (const RoomBox& box : layout_.boxes) solid = solid || BoxSignedDistance(box, p_W) < 0;
  for (const RoomSphere& s : layout_.spheres) solid = solid || SphereSignedDistance(s, p_W) < 0;
  const double d = DistanceToSurface(p_W);
  return solid ? -d : d;
}

std::string RoomScene::SurfaceName(int surface_id) const {
  switch (surface_id) {
    case kNoSurface:
      return "none";
    case kFloor:
      return "floor";
    case kCeiling:
      return "ceiling";
    case kWallMinusX:
      return "wall -x";
    case kWallPlusX:
      return "wall +x";
    case kWallMinusY:
      return "wall -y";
    case kWallPlusY:
      return "wall +y";
    default:
      break;
  }
  const int object = surface_id - kFirstObjectSurface;
  const int boxes = static_cast<int>(layout_.boxes.size());
  if (object >= 0 && object < boxes) return "box " + std::to_string(object);
  if (object >= boxes && object < boxes + static_cast<int>(layout_.spheres.size())) {
    return "sphere " + std::to_string(object - boxes);
  }
  return "unknown " + std::to_string(surface_id);
}

}  // namespace paintbrush::client
