#include "client/sim/room_scene.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <utility>

#include "client/sim/seeded_random.h"
#include "client/sim/world_building.h"

namespace paintbrush::client {
namespace {

using sim::Material;
using sim::Pattern;
using sim::Primitive;
using sim::Shape;

constexpr double kPi = std::numbers::pi;
constexpr int kMaxObjects = 255 - kFirstObjectSurface + 1;

const Eigen::Vector3d kRoomMin(-RoomScene::kHalfX, -RoomScene::kHalfY, 0.0);
const Eigen::Vector3d kRoomMax(RoomScene::kHalfX, RoomScene::kHalfY, RoomScene::kHeight);

// Classes of the room world's primitives.
enum RoomClass : uint8_t {
  kClassOutside = 0,  // the world's background: only seen from outside the room
  kClassFloor = 1,
  kClassCeiling = 2,
  kClassWall = 3,
  kClassBox = 4,
  kClassSphere = 5,
};

std::vector<sim::ClassInfo> RoomClasses() {
  return {{kClassOutside, "outside", {0, 0, 0}},       {kClassFloor, "floor", {60, 90, 140}},
          {kClassCeiling, "ceiling", {220, 220, 220}}, {kClassWall, "wall", {160, 130, 100}},
          {kClassBox, "box", {40, 40, 200}},           {kClassSphere, "sphere", {200, 60, 200}}};
}

// One lamp as the world's directional light: from the room's centre towards a point below the
// ceiling, off centre so that the walls are lit differently. Grey light, strong sky-like ambient
// (the room has no shadows either way).
sim::Lighting RoomLighting() {
  sim::Lighting lighting;
  const Eigen::Vector3d lamp_W(0.5, -0.4, 2.6);
  lighting.to_sun_W = (lamp_W - 0.5 * (kRoomMin + kRoomMax)).normalized();
  lighting.sun_bgr = Eigen::Vector3d::Constant(0.4);
  lighting.ambient_bgr = Eigen::Vector3d::Constant(0.7);
  return lighting;
}

// One face of the room: a plane whose frame P has z along the face's normal and x, y along its
// face coordinates (s, t): floor and ceiling (x, y); walls ±x (y, z); walls ±y (z, x), so
// stripes on ±x are vertical and on ±y horizontal. From inside the (convex) room, the nearest of
// the six planes ahead of a ray is the face it meets, so infinite planes need no bounds.
struct RoomFace {
  int axis;   // 0, 1, 2: the face is x, y or z = const
  bool high;  // at kRoomMax (else kRoomMin)
  RoomClass class_id;
  Material material;
};

// In surface-id order (floor, ceiling, −x, +x, −y, +y).
const std::array<RoomFace, 6> kRoomFaces = {{
    {2, false, kClassFloor,  // brown tiles
     sim::MakeMaterial(Pattern::kChecker, {70, 100, 150}, {115, 155, 205}, 0.5f)},
    {2, true, kClassCeiling,  // off-white
     sim::MakeMaterial(Pattern::kNoise, {225, 228, 230}, {195, 200, 205}, 0.4f)},
    {0, false, kClassWall,  // blue, vertical stripes
     sim::MakeMaterial(Pattern::kStripes, {190, 150, 110}, {225, 200, 170}, 0.2f)},
    {0, true, kClassWall,  // green, blotches
     sim::MakeMaterial(Pattern::kNoise, {120, 170, 120}, {170, 215, 170}, 0.3f)},
    {1, false, kClassWall,  // salmon, horizontal stripes
     sim::MakeMaterial(Pattern::kStripes, {130, 150, 220}, {175, 195, 245}, 0.3f)},
    {1, true, kClassWall,  // yellow tiles
     sim::MakeMaterial(Pattern::kChecker, {120, 200, 215}, {185, 235, 245}, 0.4f)},
}};

// A face's plane. Its rotation permutes the axes, so the frame change of a ray is exact and the
// hit's depth is the division of the closed-form ray–plane intersection.
Primitive FacePrimitive(const RoomFace& face) {
  const int k = face.axis, s = (k + 1) % 3, t = (k + 2) % 3;
  Eigen::Matrix3d R_W_P = Eigen::Matrix3d::Zero();  // columns: s, t, normal (a proper rotation)
  R_W_P(s, 0) = R_W_P(t, 1) = R_W_P(k, 2) = 1.0;
  Eigen::Vector3d centre = 0.5 * (kRoomMin + kRoomMax);
  centre[k] = face.high ? kRoomMax[k] : kRoomMin[k];
  return sim::MakePrimitive(Shape::kPlane, centre, Eigen::Vector3d::Zero(), R_W_P, face.class_id,
                            /*object=*/0, /*material=*/0);
}

// The room world: primitive i has surface id i + 1 (faces, boxes, spheres) and material i.
sim::World BuildRoomWorld(const RoomLayout& layout) {
  CV_Assert(static_cast<int>(layout.boxes.size() + layout.spheres.size()) <= kMaxObjects);
  std::vector<Material> materials;
  std::vector<Primitive> primitives;
  const auto add = [&](Primitive p, const Material& m) {
    p.material = static_cast<uint16_t>(materials.size());
    materials.push_back(m);
    primitives.push_back(p);
  };
  for (const RoomFace& face : kRoomFaces) add(FacePrimitive(face), face.material);
  uint16_t object = 0;
  for (const RoomBox& box : layout.boxes) {
    add(sim::MakePrimitive(Shape::kBox, box.centre_W, box.half_extents, box.R_W_B, kClassBox,
                           ++object, 0),
        box.material);
  }
  for (const RoomSphere& sphere : layout.spheres) {
    add(sim::MakePrimitive(Shape::kSphere, sphere.centre_W,
                           Eigen::Vector3d::Constant(sphere.radius), sphere.R_W_S, kClassSphere,
                           ++object, 0),
        sphere.material);
  }
  Result<sim::World> world = sim::World::Create(RoomClasses(), kClassOutside, std::move(materials),
                                                std::move(primitives), {}, RoomLighting());
  if (!world.ok()) CV_Error(cv::Error::StsBadArg, "room: " + world.status().ToString());
  return std::move(world).value();
}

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
        Footprint footprint{centre, sim::RotationZ(yaw).topLeftCorner<2, 2>(), half.head<2>(),
                            false};
        if (!Fits(footprint)) continue;
        RoomBox box;
        box.centre_W = Eigen::Vector3d(centre.x(), centre.y(), half.z());
        box.half_extents = half;
        box.R_W_B = sim::RotationZ(yaw);
        box.material = NextMaterial(/*sphere=*/false);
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
      sphere.material = NextMaterial(/*sphere=*/true);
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
        sphere.material = NextMaterial(/*sphere=*/true);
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

  // The next palette colour, with a pattern and scale from the seed.
  Material NextMaterial(bool sphere) {
    static constexpr Pattern kPatterns[] = {Pattern::kChecker, Pattern::kStripes, Pattern::kNoise};
    Material m;
    m.base_bgr = palette_[next_colour_++ % palette_.size()];
    m.pattern = kPatterns[random_.UniformInt(0, 2)];
    const bool dark_accent = m.pattern == Pattern::kNoise;
    for (int c = 0; c < 3; ++c) {
      m.accent_bgr[c] = static_cast<uchar>(
          dark_accent ? 0.45 * m.base_bgr[c] : m.base_bgr[c] + 0.6 * (255 - m.base_bgr[c]));
    }
    double scale_m = 0;
    switch (m.pattern) {
      case Pattern::kChecker:
        scale_m = random_.Uniform(0.08, 0.15);
        break;
      case Pattern::kStripes:
        scale_m = random_.Uniform(0.05, 0.1);
        break;
      default:
        scale_m = random_.Uniform(sphere ? 0.06 : 0.08, sphere ? 0.12 : 0.15);
        break;
    }
    m.scale_m = static_cast<float>(scale_m);
    return m;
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

}  // namespace

RoomScene::RoomScene(uint32_t seed) : RoomScene(RandomLayout(seed, RoomTrajectory(seed))) {}

RoomScene::RoomScene(RoomLayout layout)
    : layout_(std::move(layout)), world_(BuildRoomWorld(layout_)) {}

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
  sim::ViewRender view = world_.Render(camera, T_W_C, {.colour = with_colour, .ir = false});
  out->depth_m = std::move(view.depth_m);
  view.surface_id.convertTo(out->surface_id, CV_8U);  // at most 255 surfaces: ids fit
  out->colour_bgr = with_colour ? std::move(view.colour_bgr) : cv::Mat();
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
