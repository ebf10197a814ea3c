#include "client/sim/office_world.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <utility>

#include "client/sim/seeded_random.h"
#include "client/sim/sim_proto.h"
#include "client/sim/world_building.h"

namespace paintbrush::client::sim {
namespace {

using L = OfficeLayout;
constexpr double kPi = std::numbers::pi;
constexpr double kHalfWall = 0.5 * L::kWallThicknessM;
constexpr double kLeafHalfThicknessM = 0.02;
constexpr double kLeafHeightM = 2.08;   // 1 cm above the floor, 1 cm below the lintel
constexpr double kChairRadiusM = 0.38;  // footprint of either chair type, any yaw
constexpr double kPersonRadiusM = 0.35;
constexpr double kDeskHalfX = 0.7, kDeskHalfY = 0.35;
constexpr double kStrideM = 1.5;    // distance of one full leg swing cycle
constexpr double kSwingRad = 0.35;  // amplitude of the legs' swing while walking
constexpr int kMinChairs = 44;

// Axis-aligned rectangle of the floor plan.
struct Box2 {
  Eigen::Vector2d lo, hi;
};

Box2 Around(const Eigen::Vector2d& c, double half_x, double half_y) {
  return {c - Eigen::Vector2d(half_x, half_y), c + Eigen::Vector2d(half_x, half_y)};
}

double PointBoxDistance(const Eigen::Vector2d& p, const Box2& b) {
  const Eigen::Vector2d d = (b.lo - p).cwiseMax(p - b.hi).cwiseMax(0.0);
  return d.norm();
}

double PointSegmentDistance(const Eigen::Vector2d& p, const Eigen::Vector2d& a,
                            const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double s = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + s * ab - p).norm();
}

// Distance between a segment and a rectangle (0 if they touch); sampled along the segment at
// 2 cm, which is exact to within 1 cm.
double SegmentBoxDistance(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Box2& box) {
  const int steps = std::max(1, static_cast<int>(std::ceil((b - a).norm() / 0.02)));
  double best = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= steps; ++i) {
    best = std::min(best, PointBoxDistance(a + (b - a) * (double(i) / steps), box));
  }
  return best;
}

struct DoorPlan {
  double x = 0, width = 0;
  bool open = false;
  int hinge_side = 1;     // the hinge is at x + hinge_side * width / 2
  double open_angle = 0;  // from the closed position, swung into the room
};

struct RoomPlan {
  double x0 = 0, x1 = 0;  // centre lines of the walls at its ends
  bool north = false;
  Box2 interior;  // inside the wall faces
  DoorPlan door;
  bool visited = false, meeting = false;
};

// The seed's floor plan: rooms, doors and the robot path. Uses its own random stream, so the
// path does not depend on the furniture.
struct OfficePlan {
  explicit OfficePlan(uint32_t seed) {
    SeededRandom random(seed, /*stream=*/21);
    for (bool north : {false, true}) {
      std::vector<double> walls = {0.0};
      for (int i = 1; i < L::kRoomsPerSide; ++i) {
        walls.push_back(L::kLengthM * i / L::kRoomsPerSide + random.Uniform(-0.7, 0.7));
      }
      walls.push_back(L::kLengthM);
      for (int i = 0; i < L::kRoomsPerSide; ++i) {
        RoomPlan r;
        r.north = north;
        r.x0 = walls[i];
        r.x1 = walls[i + 1];
        const double in0 = r.x0 + (i == 0 ? 2 * kHalfWall : kHalfWall);
        const double in1 = r.x1 - (i == L::kRoomsPerSide - 1 ? 2 * kHalfWall : kHalfWall);
        r.interior = north ? Box2{{in0, L::kCorridorNorthY + kHalfWall},
                                  {in1, L::kWidthM - L::kWallThicknessM}}
                           : Box2{{in0, L::kWallThicknessM}, {in1, L::kCorridorSouthY - kHalfWall}};
        rooms.push_back(r);
      }
    }
    // North rooms with desks that the robot visits (their doors open), and the meeting rooms.
    std::vector<int> north_rooms;
    for (int i = 0; i < L::kRoomsPerSide; ++i) north_rooms.push_back(L::kRoomsPerSide + i);
    for (int k = 0; k < L::kVisitedRooms; ++k) {
      const int pick = random.UniformInt(k, L::kRoomsPerSide - 1);
      std::swap(north_rooms[k], north_rooms[pick]);
      rooms[north_rooms[k]].visited = true;
    }
    // The north rooms left over are meeting rooms, and the robot visits them too. The draw that
    // once picked one of them is kept so that the seed's later draws stay as they were.
    random.UniformInt(L::kVisitedRooms, L::kRoomsPerSide - 1);
    for (int k = L::kVisitedRooms; k < L::kRoomsPerSide; ++k) {
      rooms[north_rooms[k]].meeting = rooms[north_rooms[k]].visited = true;
    }
    rooms[random.UniformInt(0, L::kRoomsPerSide - 1)].meeting = true;

    int closed = 0;
    for (RoomPlan& r : rooms) {
      DoorPlan& d = r.door;
      d.width = random.Uniform(L::kDoorMinWidthM, L::kDoorMaxWidthM);
      const double centre = 0.5 * (r.interior.lo.x() + r.interior.hi.x());
      const double half = 0.5 * (r.interior.hi.x() - r.interior.lo.x());
      // Visited rooms: door near the middle so that the loop inside fits on both sides.
      const double offset = r.visited ? 0.3 : half - 1.0;
      d.x = centre + random.Uniform(-offset, offset);
      d.hinge_side = random.Uniform01() < 0.5 ? -1 : 1;
      d.open = r.visited || random.Uniform01() < 0.45;
      d.open_angle = random.Uniform(0.5 * kPi, 0.5 * kPi + 0.17);
      closed += d.open ? 0 : 1;
    }
    // At least three closed doors (there are always kVisitedRooms open ones).
    for (size_t i = 0; i < rooms.size() && closed < 3; ++i) {
      if (rooms[i].door.open && !rooms[i].visited) {
        rooms[i].door.open = false;
        ++closed;
      }
    }

    // Robot loop: east along kRobotOutY with a triangle through each visited room, back west
    // along kRobotBackY. In a meeting room the triangle is a flat one (turns under 175°) between
    // the open leaf (up to 1 m from the wall) and the near row of chairs (their footprints at
    // least 2.05 m from the wall's centre line).
    path.push_back({1.2, L::kRobotOutY});
    for (const RoomPlan& r : rooms) {
      if (!r.visited) continue;
      const double x = r.door.x, y_in = L::kCorridorNorthY + (r.meeting ? 1.43 : 1.6);
      const double y_far = L::kCorridorNorthY + (r.meeting ? 1.63 : 3.3);
      const double half_span = r.meeting ? 1.3 : 1.2;
      const Eigen::Vector2d c(x, L::kRobotOutY), d(x, y_in);
      path.insert(path.end(), {c, d, {x + half_span, y_far}, {x - half_span, y_far}, d, c});
    }
    path.push_back({L::kLengthM - 1.2, L::kRobotOutY});
    path.push_back({L::kLengthM - 1.2, L::kRobotBackY});
    path.push_back({1.2, L::kRobotBackY});
  }

  std::vector<RoomPlan> rooms;  // south rooms west to east, then north rooms
  std::vector<Eigen::Vector2d> path;
};

class OfficeBuilder {
 public:
  OfficeBuilder(uint32_t seed, double time_s)
      : plan_(seed), random_(seed, /*stream=*/22), time_s_(time_s) {}

  OfficeScene Build() {
    for (size_t i = 0; i + 1 < plan_.path.size(); ++i) {
      robot_segments_.push_back({plan_.path[i], plan_.path[i + 1]});
    }
    robot_segments_.push_back({plan_.path.back(), plan_.path.front()});
    MakeMaterials();
    BuildFloorsAndCeiling();
    BuildWalls();
    for (size_t i = 0; i < plan_.rooms.size(); ++i) BuildDoor(static_cast<int>(i));
    BuildWalkers();
    for (size_t i = 0; i < plan_.rooms.size(); ++i) FurnishRoom(static_cast<int>(i));
    BuildStandingPeople();
    BuildSittingPeople();
    BuildLooseChairs();

    std::vector<OfficeRoom> rooms;
    for (const RoomPlan& r : plan_.rooms) {
      OfficeRoom o;
      o.min_W = r.interior.lo;
      o.max_W = r.interior.hi;
      o.north = r.north;
      o.door_object_id = door_ids_[rooms.size()];
      o.visited_by_robot = r.visited;
      o.meeting_room = r.meeting;
      rooms.push_back(o);
    }
    Lighting lighting;  // ceiling lights, approximated by a high, oblique "sun" and much ambient
    lighting.to_sun_W = Eigen::Vector3d(0.3, 0.5, 0.8).normalized();
    lighting.sun_bgr = Eigen::Vector3d(0.3, 0.3, 0.3);
    lighting.ambient_bgr = Eigen::Vector3d(0.86, 0.85, 0.83);
    Result<World> world = World::Create(OfficeClasses(), kOfficeBackground, std::move(materials_),
                                        std::move(primitives_), std::move(objects_), lighting);
    CV_Assert(world.ok());  // the builder only makes valid primitives
    return OfficeScene{std::move(world).value(), std::move(info_), std::move(rooms),
                       floor_area_m2_};
  }

 private:
  uint16_t AddMaterial(const Material& m) {
    materials_.push_back(m);
    return static_cast<uint16_t>(materials_.size() - 1);
  }
  static Material Noise(const cv::Vec3b& base, double accent_factor, float scale) {
    return MakeMaterial(Pattern::kNoise, base, Scaled(base, accent_factor), scale);
  }
  void Add(Shape shape, const Eigen::Vector3d& centre, const Eigen::Vector3d& half,
           const Eigen::Matrix3d& R, uint8_t class_id, uint16_t object, uint16_t material) {
    primitives_.push_back(MakePrimitive(shape, centre, half, R, class_id, object, material));
  }
  // Adds a primitive given in an object's frame (origin on the floor at xy, rotated by yaw).
  void AddLocal(Shape shape, const Eigen::Vector2d& xy, double yaw, const Eigen::Vector3d& centre_O,
                const Eigen::Vector3d& half, const Eigen::Matrix3d& R_O_P, uint8_t class_id,
                uint16_t object, uint16_t material) {
    const Eigen::Matrix3d R_W_O = RotationZ(yaw);
    Add(shape, Eigen::Vector3d(xy.x(), xy.y(), 0) + R_W_O * centre_O, half, R_W_O * R_O_P, class_id,
        object, material);
  }
  uint16_t NextObjectId() const { return static_cast<uint16_t>(objects_.size() + 1); }
  // Closes the object made of primitives [first, end): its box is the tight box of those
  // primitives in the yaw frame.
  OfficeObjectInfo& FinishObject(uint16_t id, uint8_t class_id, double yaw, size_t first,
                                 int room) {
    const Eigen::Matrix3d R_Y_W = RotationZ(-yaw);
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
    Eigen::Vector3d hi = -lo;
    for (size_t i = first; i < primitives_.size(); ++i) {
      const Primitive& p = primitives_[i];
      Eigen::Vector3d h = p.half_extents;
      if (p.shape == Shape::kCylinder) h.y() = h.x();
      if (p.shape == Shape::kSphere) h = Eigen::Vector3d::Constant(h.x());
      const Eigen::Vector3d extent =
          p.shape == Shape::kSphere ? h : Eigen::Vector3d((R_Y_W * p.R_W_P).cwiseAbs() * h);
      const Eigen::Vector3d c = R_Y_W * p.centre_W;
      lo = lo.cwiseMin(c - extent);
      hi = hi.cwiseMax(c + extent);
    }
    WorldObject o;
    o.id = id;
    o.class_id = class_id;
    o.centre_W = RotationZ(yaw) * (0.5 * (lo + hi));
    o.half_extents = 0.5 * (hi - lo);
    o.yaw = yaw;
    o.aim_W = o.centre_W;
    o.aim_radius_m = std::min(0.3, 0.5 * o.half_extents.head<2>().minCoeff());
    objects_.push_back(o);
    OfficeObjectInfo info;
    info.object_id = id;
    info.class_id = class_id;
    info.room = room;
    info_.push_back(info);
    return info_.back();
  }

  // Floor-plan bookkeeping: a rectangle is free if it lies inside its room (with `margin` from
  // the walls), keeps `margin` from everything taken and kRobotClearanceM (+ 5 cm) from the
  // robot path.
  bool Free(const Box2& b, int room, double margin = 0.05) const {
    const Box2& in = plan_.rooms[room].interior;
    if ((b.lo - in.lo).minCoeff() < margin || (in.hi - b.hi).minCoeff() < margin) return false;
    const Eigen::Vector2d c = 0.5 * (b.lo + b.hi);
    const double r = 0.5 * (b.hi - b.lo).norm();
    for (const Box2& t : taken_) {
      if ((b.lo - t.hi).maxCoeff() < margin && (t.lo - b.hi).maxCoeff() < margin) return false;
    }
    for (const auto& [p, q] : robot_segments_) {
      if (PointSegmentDistance(c, p, q) > r + 1.0) continue;  // cheap reject
      if (SegmentBoxDistance(p, q, b) < L::kRobotClearanceM + 0.05) return false;
    }
    return true;
  }
  void Take(const Box2& b) { taken_.push_back(b); }
  Eigen::Vector2d RandomPoint(int room, double margin) {
    const Box2& in = plan_.rooms[room].interior;
    return {random_.Uniform(in.lo.x() + margin, in.hi.x() - margin),
            random_.Uniform(in.lo.y() + margin, in.hi.y() - margin)};
  }

  void MakeMaterials() {
    Material wall = Noise({208, 214, 216}, 0.9, 0.6f);
    wall_material_ = AddMaterial(wall);
    corridor_wall_material_ = AddMaterial(Noise({186, 206, 200}, 0.9, 0.6f));
    Material metal = Noise({70, 72, 75}, 1.4, 0.05f);
    metal.gloss = 1.5f;
    metal_material_ = AddMaterial(metal);
    Material chrome = Noise({175, 178, 180}, 1.2, 0.05f);
    chrome.gloss = 2.5f;
    chrome_material_ = AddMaterial(chrome);
    static const cv::Vec3b kFabric[] = {{45, 45, 48}, {120, 70, 35}, {40, 40, 130}, {80, 110, 60}};
    for (const cv::Vec3b& c : kFabric)
      fabric_materials_.push_back(AddMaterial(Noise(c, 1.35, 0.04f)));
    Material wood;
    wood.pattern = Pattern::kBark;  // its streaks read as wood grain
    wood.base_bgr = {70, 115, 160};
    wood.accent_bgr = {100, 150, 195};
    wood_material_ = AddMaterial(wood);
    desk_top_material_ = AddMaterial(Noise({150, 190, 215}, 0.85, 0.3f));
    desk_panel_material_ = AddMaterial(Noise({190, 192, 192}, 0.9, 0.2f));
  }

  void BuildFloorsAndCeiling() {
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    // Floors are quads at exactly z = 0, one per room (carpet) and one for the corridor (tiles).
    static const cv::Vec3b kCarpet[] = {
        {110, 95, 85}, {95, 100, 105}, {85, 100, 90}, {120, 110, 100}};
    for (const RoomPlan& r : plan_.rooms) {
      const double y0 = r.north ? L::kCorridorNorthY : 0.0;
      const double y1 = r.north ? L::kWidthM : L::kCorridorSouthY;
      Material carpet = Noise(kCarpet[random_.UniformInt(0, 3)], 1.15, 0.05f);
      Add(Shape::kQuad, {0.5 * (r.x0 + r.x1), 0.5 * (y0 + y1), 0.0},
          {0.5 * (r.x1 - r.x0), 0.5 * (y1 - y0), 0}, I, kOfficeFloor, 0, AddMaterial(carpet));
      floor_area_m2_ += (r.x1 - r.x0) * (y1 - y0);
    }
    Material tiles = MakeMaterial(Pattern::kPavingSlabs, {165, 178, 185}, {195, 205, 210}, 0.5f);
    const double w = L::kCorridorNorthY - L::kCorridorSouthY;
    Add(Shape::kQuad, {0.5 * L::kLengthM, 0.5 * (L::kCorridorSouthY + L::kCorridorNorthY), 0.0},
        {0.5 * L::kLengthM, 0.5 * w, 0}, I, kOfficeFloor, 0, AddMaterial(tiles));
    floor_area_m2_ += L::kLengthM * w;

    Material ceiling;
    ceiling.pattern = Pattern::kPavingSlabs;  // suspended ceiling tiles
    ceiling.base_bgr = {225, 228, 228};
    ceiling.accent_bgr = {240, 242, 242};
    ceiling.scale_m = 0.6f;
    ceiling.exposure = 1.35f;  // lit by the lamps in it, not by the oblique "sun"
    Add(Shape::kBox, {0.5 * L::kLengthM, 0.5 * L::kWidthM, L::kWallHeightM + 0.05},
        {0.5 * L::kLengthM, 0.5 * L::kWidthM, 0.05}, I, kOfficeCeiling, 0, AddMaterial(ceiling));
  }

  void WallBox(double x0, double x1, double y0, double y1, double z0, double z1, uint16_t m) {
    Add(Shape::kBox, {0.5 * (x0 + x1), 0.5 * (y0 + y1), 0.5 * (z0 + z1)},
        {0.5 * (x1 - x0), 0.5 * (y1 - y0), 0.5 * (z1 - z0)}, Eigen::Matrix3d::Identity(),
        kOfficeWall, 0, m);
  }

  void BuildWalls() {
    const double t = L::kWallThicknessM, h = L::kWallHeightM, len = L::kLengthM, wid = L::kWidthM;
    WallBox(0, len, 0, t, 0, h, wall_material_);
    WallBox(0, len, wid - t, wid, 0, h, wall_material_);
    WallBox(0, t, t, wid - t, 0, h, wall_material_);
    WallBox(len - t, len, t, wid - t, 0, h, wall_material_);
    for (const RoomPlan& r : plan_.rooms) {  // partitions at each room's east end
      if (r.x1 >= len) continue;
      WallBox(r.x1 - kHalfWall, r.x1 + kHalfWall, r.interior.lo.y(), r.interior.hi.y(), 0, h,
              wall_material_);
    }
    // Corridor walls with the door openings and lintels above them.
    for (bool north : {false, true}) {
      const double y = north ? L::kCorridorNorthY : L::kCorridorSouthY;
      std::vector<std::pair<double, double>> openings;
      for (const RoomPlan& r : plan_.rooms) {
        if (r.north == north) {
          openings.push_back({r.door.x - 0.5 * r.door.width, r.door.x + 0.5 * r.door.width});
        }
      }
      std::sort(openings.begin(), openings.end());
      double x = t;
      for (const auto& [a, b] : openings) {
        WallBox(x, a, y - kHalfWall, y + kHalfWall, 0, h, corridor_wall_material_);
        WallBox(a, b, y - kHalfWall, y + kHalfWall, L::kDoorHeightM, h, corridor_wall_material_);
        x = b;
      }
      WallBox(x, len - t, y - kHalfWall, y + kHalfWall, 0, h, corridor_wall_material_);
    }
  }

  // The door leaf of a room: closed in the opening or swung into the room about its hinge.
  void BuildDoor(int room) {
    const RoomPlan& r = plan_.rooms[room];
    const DoorPlan& d = r.door;
    const double n = r.north ? 1.0 : -1.0;  // into the room along y
    const double s = d.hinge_side;
    const double wall_y = r.north ? L::kCorridorNorthY : L::kCorridorSouthY;
    const double leaf = d.width - 0.01;
    const double angle = d.open ? d.open_angle : 0.0;
    // Leaf direction from the hinge to its free edge, and its thickness direction (away from
    // the opening when open, so that the opening stays clear).
    const Eigen::Vector2d u =
        std::cos(angle) * Eigen::Vector2d(-s, 0) + std::sin(angle) * Eigen::Vector2d(0, n);
    const Eigen::Vector2d v(u.y() * s * n, -u.x() * s * n);
    const Eigen::Vector2d hinge(d.x + s * 0.5 * d.width, d.open ? wall_y + n * kHalfWall : wall_y);
    const Eigen::Vector2d centre =
        hinge + u * (0.5 * leaf) + (d.open ? kLeafHalfThicknessM : 0.0) * v;
    const double yaw = std::atan2(u.y(), u.x());
    Material wood;
    wood.pattern = Pattern::kBark;
    wood.base_bgr = Scaled(cv::Vec3b(55, 95, 140), random_.Uniform(0.8, 1.2));
    wood.accent_bgr = Scaled(wood.base_bgr, 1.3);
    const uint16_t dm = AddMaterial(wood);
    const uint16_t id = NextObjectId();
    const size_t first = primitives_.size();
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    AddLocal(Shape::kBox, centre, yaw, {0, 0, 0.01 + 0.5 * kLeafHeightM},
             {0.5 * leaf, kLeafHalfThicknessM, 0.5 * kLeafHeightM}, I, kOfficeDoor, id, dm);
    for (double side : {-1.0, 1.0}) {  // handles on both faces, near the free edge
      AddLocal(Shape::kBox, centre, yaw, {0.5 * leaf - 0.12, side * 0.045, 1.0},
               {0.06, 0.012, 0.012}, I, kOfficeDoor, id, chrome_material_);
    }
    OfficeObjectInfo& info = FinishObject(id, kOfficeDoor, yaw, first, room);
    info.door_open = d.open;
    info.door_width_m = d.width;
    info.door_opening_centre_W = {d.x, wall_y};
    info.door_wall_yaw = 0;
    door_ids_.push_back(id);
    // Keep the swing zone in front of the door (room side) free of furniture either way.
    const double y_face = wall_y + n * kHalfWall;
    const double reach = d.width + 0.25;
    const double x0 = d.x - 0.5 * d.width - 0.15, x1 = d.x + 0.5 * d.width + 0.15;
    Take(r.north ? Box2{{x0, y_face}, {x1, y_face + reach}}
                 : Box2{{x0, y_face - reach}, {x1, y_face}});
  }

  // A person in their own frame (x forward, y left, origin on the floor below the hips, or the
  // chair's origin when sitting). `swing` tilts the legs (and the arms against them).
  uint16_t BuildPerson(PersonState state, const Eigen::Vector2d& xy, double yaw, double height,
                       double swing, double seat_top, int room) {
    static const cv::Vec3b kShirts[] = {{200, 200, 200}, {150, 90, 40}, {60, 60, 170},
                                        {90, 150, 90},   {40, 40, 40},  {180, 140, 110},
                                        {60, 170, 220}};
    static const cv::Vec3b kTrousers[] = {
        {50, 40, 35}, {110, 80, 50}, {40, 40, 40}, {100, 110, 120}};
    static const cv::Vec3b kSkin[] = {
        {150, 180, 225}, {110, 145, 195}, {70, 100, 145}, {45, 65, 100}};
    const uint16_t shirt = AddMaterial(Noise(kShirts[random_.UniformInt(0, 6)], 1.25, 0.08f));
    const uint16_t trousers = AddMaterial(Noise(kTrousers[random_.UniformInt(0, 3)], 1.3, 0.06f));
    Material skin = Noise(kSkin[random_.UniformInt(0, 3)], 0.9, 0.03f);
    const uint16_t head = AddMaterial(skin);
    static const cv::Vec3b kHair[] = {{20, 25, 30}, {30, 50, 80}, {60, 110, 160}, {150, 150, 155}};
    const uint16_t hair = AddMaterial(Noise(kHair[random_.UniformInt(0, 3)], 1.4, 0.02f));
    const uint16_t id = NextObjectId();
    const size_t first = primitives_.size();
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    const double leg = 0.47 * height, torso = 0.3 * height;
    const double hip = state == PersonState::kSitting ? seat_top : leg;
    const double torso_x = state == PersonState::kSitting ? -0.08 : 0.0;
    auto add = [&](Shape shape, const Eigen::Vector3d& c, const Eigen::Vector3d& h,
                   const Eigen::Matrix3d& R,
                   uint16_t m) { AddLocal(shape, xy, yaw, c, h, R, kOfficePerson, id, m); };
    for (double side : {-1.0, 1.0}) {
      if (state == PersonState::kSitting) {
        add(Shape::kBox, {0.12, side * 0.1, seat_top + 0.07}, {0.22, 0.07, 0.07}, I, trousers);
        const double knee = seat_top + 0.14;
        add(Shape::kBox, {0.36, side * 0.1, 0.5 * knee}, {0.06, 0.06, 0.5 * knee}, I, trousers);
        // Upper arms down the sides, forearms forward on the lap.
        add(Shape::kBox, {torso_x, side * 0.25, hip + torso - 0.14}, {0.045, 0.045, 0.14}, I,
            shirt);
        add(Shape::kBox, {torso_x + 0.16, side * 0.25, hip + torso - 0.3}, {0.16, 0.04, 0.04}, I,
            shirt);
      } else {
        const Eigen::Matrix3d R_leg = RotationY(side * swing);
        add(Shape::kBox,
            Eigen::Vector3d(0, side * 0.1, leg) + R_leg * Eigen::Vector3d(0, 0, -0.5 * leg),
            {0.07, 0.075, 0.5 * leg}, R_leg, trousers);
        const Eigen::Matrix3d R_arm = RotationY(-side * swing);
        const double arm = 0.33 * height, shoulder = leg + torso - 0.03;
        add(Shape::kBox,
            Eigen::Vector3d(0, side * 0.25, shoulder) + R_arm * Eigen::Vector3d(0, 0, -0.5 * arm),
            {0.045, 0.045, 0.5 * arm}, R_arm, shirt);
      }
    }
    add(Shape::kBox, {torso_x, 0, hip + 0.5 * torso}, {0.11, 0.2, 0.5 * torso}, I, shirt);
    const double neck0 = hip + torso, head_c = hip + (height - leg) - 0.11;
    add(Shape::kCylinder, {torso_x, 0, 0.5 * (neck0 + head_c)},
        {0.05, 0.05, 0.5 * (head_c - neck0)}, I, head);
    add(Shape::kSphere, {torso_x + 0.01, 0, head_c}, Eigen::Vector3d::Constant(0.11), I, head);
    add(Shape::kSphere, {torso_x - 0.015, 0, head_c + 0.004}, Eigen::Vector3d::Constant(0.105), I,
        hair);  // shows at the back of the head only
    OfficeObjectInfo& info = FinishObject(id, kOfficePerson, yaw, first, room);
    info.person_state = state;
    return id;
  }

  // Chair of `type` at xy; its front (where a sitter looks) is +x of the yaw frame.
  uint16_t BuildChair(uint8_t type, const Eigen::Vector2d& xy, double yaw, int room) {
    const uint16_t id = NextObjectId();
    const size_t first = primitives_.size();
    const uint16_t fabric =
        fabric_materials_[random_.UniformInt(0, int(fabric_materials_.size()) - 1)];
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    auto add = [&](Shape shape, const Eigen::Vector3d& c, const Eigen::Vector3d& h,
                   const Eigen::Matrix3d& R,
                   uint16_t m) { AddLocal(shape, xy, yaw, c, h, R, type, id, m); };
    if (type == kOfficeChairStarBase) {
      const double spin = random_.Uniform(0, 2 * kPi / 5);  // the base turns freely
      for (int k = 0; k < 5; ++k) {
        const double a = spin + 2 * kPi * k / 5;
        const Eigen::Vector3d dir(std::cos(a), std::sin(a), 0);
        add(Shape::kBox, dir * 0.165 + Eigen::Vector3d(0, 0, 0.075), {0.165, 0.022, 0.015},
            RotationZ(a), metal_material_);
        add(Shape::kSphere, dir * 0.31 + Eigen::Vector3d(0, 0, 0.03),
            Eigen::Vector3d::Constant(0.03), I, metal_material_);  // castors
      }
      add(Shape::kCylinder, {0, 0, 0.25}, {0.028, 0.028, 0.16}, I, chrome_material_);
      add(Shape::kCylinder, {0, 0, 0.095}, {0.05, 0.05, 0.035}, I, metal_material_);
      add(Shape::kBox, {0, 0, 0.45}, {0.24, 0.24, 0.04}, I, fabric);
      add(Shape::kBox, {-0.23, 0, 0.44}, {0.015, 0.03, 0.05}, I, metal_material_);  // back post
      add(Shape::kBox, {-0.25, 0, 0.78}, {0.03, 0.22, 0.23}, RotationY(-0.1), fabric);
    } else {
      for (double lx : {-0.2, 0.2}) {
        for (double ly : {-0.2, 0.2}) {
          add(Shape::kCylinder, {lx, ly, 0.21}, {0.018, 0.018, 0.21}, I, chrome_material_);
        }
      }
      add(Shape::kBox, {0, 0, 0.445}, {0.23, 0.23, 0.025}, I, wood_material_);
      for (double ly : {-0.2, 0.2}) {
        add(Shape::kBox, {-0.215, ly, 0.6}, {0.015, 0.015, 0.13}, I, chrome_material_);
      }
      add(Shape::kBox, {-0.215, 0, 0.8}, {0.015, 0.23, 0.09}, I, wood_material_);
    }
    FinishObject(id, type, yaw, first, room);
    ++chairs_;
    return id;
  }
  static double SeatTop(uint8_t type) { return type == kOfficeChairStarBase ? 0.49 : 0.47; }

  bool TryChair(uint8_t type, const Eigen::Vector2d& xy, double yaw, int room) {
    const Box2 b = Around(xy, kChairRadiusM, kChairRadiusM);
    if (!Free(b, room)) return false;
    Take(b);
    BuildChair(type, xy, yaw, room);
    return true;
  }

  void BuildDesk(const Eigen::Vector2d& xy, int room) {
    const uint16_t id = NextObjectId();
    const size_t first = primitives_.size();
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    const double wall_side = plan_.rooms[room].north ? 1.0 : -1.0;
    auto add = [&](const Eigen::Vector3d& c, const Eigen::Vector3d& h, uint16_t m) {
      AddLocal(Shape::kBox, xy, 0.0, c, h, I, kOfficeTable, id, m);
    };
    add({0, 0, 0.73}, {kDeskHalfX, kDeskHalfY, 0.02}, desk_top_material_);
    for (double sx : {-1.0, 1.0}) {
      add({sx * (kDeskHalfX - 0.03), 0, 0.355}, {0.02, kDeskHalfY - 0.02, 0.355},
          desk_panel_material_);
    }
    add({0, wall_side * (kDeskHalfY - 0.06), 0.45}, {kDeskHalfX - 0.06, 0.012, 0.22},
        desk_panel_material_);  // modesty panel
    FinishObject(id, kOfficeTable, 0.0, first, room);
  }

  // Meeting room: a table in the middle with four-legged chairs around it. Other rooms: desks
  // along the outer wall, each with a swivel chair (some get a sitter later).
  void FurnishRoom(int room) {
    const RoomPlan& r = plan_.rooms[room];
    const Box2& in = r.interior;
    const double n = r.north ? 1.0 : -1.0;  // from the corridor into the room
    if (r.meeting) {
      const Eigen::Vector2d c(0.5 * (in.lo.x() + in.hi.x()) + random_.Uniform(-0.3, 0.3),
                              0.5 * (in.lo.y() + in.hi.y()) + n * random_.Uniform(0.2, 0.5));
      const double hx = 1.2, hy = 0.55;
      const Box2 b = Around(c, hx, hy);
      if (!Free(b, room, 1.0)) return;
      const uint16_t id = NextObjectId();
      const size_t first = primitives_.size();
      const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
      AddLocal(Shape::kBox, c, 0.0, {0, 0, 0.73}, {hx, hy, 0.025}, I, kOfficeTable, id,
               wood_material_);
      for (double sx : {-1.0, 1.0}) {
        for (double sy : {-1.0, 1.0}) {
          AddLocal(Shape::kCylinder, c, 0.0, {sx * (hx - 0.1), sy * (hy - 0.1), 0.355},
                   {0.03, 0.03, 0.355}, I, kOfficeTable, id, chrome_material_);
        }
      }
      FinishObject(id, kOfficeTable, 0.0, first, room);
      for (double sy : {-1.0, 1.0}) {
        for (double dx : {-0.8, 0.0, 0.8}) {
          const Eigen::Vector2d p =
              c + Eigen::Vector2d(dx + random_.Uniform(-0.05, 0.05), sy * (hy + 0.3));
          TryChair(kOfficeChairFourLegs, p, -sy * 0.5 * kPi + random_.Uniform(-0.2, 0.2), room);
        }
      }
      for (double sx : {-1.0, 1.0}) {
        const Eigen::Vector2d p = c + Eigen::Vector2d(sx * (hx + 0.3), 0);
        TryChair(kOfficeChairFourLegs, p, (sx > 0 ? kPi : 0.0) + random_.Uniform(-0.2, 0.2), room);
      }
      Take(b);  // after the chairs, which stand partly under the table
      return;
    }
    const double width = in.hi.x() - in.lo.x();
    const int desks = std::clamp(static_cast<int>((width - 0.4) / 1.75), 1, 3);
    const double wall_y = r.north ? in.hi.y() : in.lo.y();
    const double desk_y = wall_y - n * (kDeskHalfY + 0.02);
    const double chair_y = desk_y - n * (kDeskHalfY + 0.45);
    for (int k = 0; k < desks; ++k) {
      const double x = in.lo.x() + width * (k + 0.5) / desks + random_.Uniform(-0.15, 0.15);
      const Box2 desk = Around({x, desk_y}, kDeskHalfX, kDeskHalfY);
      const Eigen::Vector2d chair(x + random_.Uniform(-0.15, 0.15),
                                  chair_y + random_.Uniform(-0.05, 0.1) * n);
      const Box2 chair_box = Around(chair, kChairRadiusM, kChairRadiusM);
      if (!Free(desk, room, 0.01) || !Free(chair_box, room)) continue;
      Take(desk);
      BuildDesk({x, desk_y}, room);
      if (random_.Uniform01() < 0.1) continue;  // someone took this chair away
      Take(chair_box);
      const double yaw = n * 0.5 * kPi + random_.Uniform(-0.35, 0.35);  // facing the desk
      const uint16_t id = BuildChair(kOfficeChairStarBase, chair, yaw, room);
      desk_chairs_.push_back({id, chair, yaw, room});
    }
  }

  // Walking people: one in the corridor's south lane, one in each of one or two south rooms, on
  // straight lanes walked back and forth at kWalkerSpeedMps.
  void BuildWalkers() {
    struct Lane {
      Eigen::Vector2d a, b;
      int room;
    };
    std::vector<Lane> lanes = {
        {{2.0, L::kCorridorWalkerY}, {L::kLengthM - 2.0, L::kCorridorWalkerY}, -1}};
    std::vector<int> candidates;
    for (int i = 0; i < L::kRoomsPerSide; ++i) {
      if (!plan_.rooms[i].meeting) candidates.push_back(i);
    }
    const int room_walkers = random_.UniformInt(1, 2);
    for (int k = 0; k < room_walkers; ++k) {
      const int pick = random_.UniformInt(k, int(candidates.size()) - 1);
      std::swap(candidates[k], candidates[pick]);
      const Box2& in = plan_.rooms[candidates[k]].interior;
      const double y = 0.5 * (in.lo.y() + in.hi.y()) + random_.Uniform(-0.3, 0.3);
      lanes.push_back({{in.lo.x() + 0.7, y}, {in.hi.x() - 0.7, y}, candidates[k]});
      Take({{in.lo.x(), y - 0.5}, {in.hi.x(), y + 0.5}});
    }
    for (const Lane& lane : lanes) {
      const double length = (lane.b - lane.a).norm();
      const Eigen::Vector2d dir = (lane.b - lane.a) / length;
      // Starts heading towards b, far enough from it not to turn within the first 1.5 s.
      const double s0 = random_.Uniform(0.2, length - 2.0);
      const double travelled = s0 + L::kWalkerSpeedMps * time_s_;
      const double s = std::fmod(travelled, 2 * length);
      const bool forward = s < length;
      const Eigen::Vector2d p = forward ? Eigen::Vector2d(lane.a + s * dir)
                                        : Eigen::Vector2d(lane.b - (s - length) * dir);
      const Eigen::Vector2d heading = forward ? dir : Eigen::Vector2d(-dir);
      const double swing = kSwingRad * std::sin(2 * kPi * travelled / kStrideM);
      BuildPerson(PersonState::kWalking, p, std::atan2(heading.y(), heading.x()),
                  random_.Uniform(1.6, 1.9), swing, 0, lane.room);
      info_.back().velocity_W = L::kWalkerSpeedMps * Eigen::Vector3d(heading.x(), heading.y(), 0);
    }
  }

  void BuildStandingPeople() {
    const int count = random_.UniformInt(3, 4);
    for (int i = 0, attempts = 0; i < count && attempts < 500; ++attempts) {
      const int room = random_.UniformInt(0, int(plan_.rooms.size()) - 1);
      const Eigen::Vector2d p = RandomPoint(room, kPersonRadiusM + 0.1);
      const Box2 b = Around(p, kPersonRadiusM, kPersonRadiusM);
      if (!Free(b, room)) continue;
      Take(b);
      BuildPerson(PersonState::kStanding, p, random_.Uniform(-kPi, kPi), random_.Uniform(1.6, 1.9),
                  0, 0, room);
      ++i;
    }
  }

  void BuildSittingPeople() {
    const int count = std::min(int(desk_chairs_.size()), random_.UniformInt(3, 5));
    for (int k = 0; k < count; ++k) {
      const int pick = random_.UniformInt(k, int(desk_chairs_.size()) - 1);
      std::swap(desk_chairs_[k], desk_chairs_[pick]);
      const DeskChair& c = desk_chairs_[k];
      BuildPerson(PersonState::kSitting, c.xy, c.yaw, random_.Uniform(1.6, 1.9), 0,
                  SeatTop(kOfficeChairStarBase), c.room);
      info_.back().seat_object_id = c.id;
    }
  }

  // One or two chairs put anywhere in each room, then more until there are kMinChairs.
  void BuildLooseChairs() {
    auto one = [&](int room) {
      const uint8_t type = random_.Uniform01() < 0.5 ? kOfficeChairStarBase : kOfficeChairFourLegs;
      const Eigen::Vector2d p = RandomPoint(room, kChairRadiusM + 0.06);
      return TryChair(type, p, random_.Uniform(-kPi, kPi), room);
    };
    for (size_t room = 0; room < plan_.rooms.size(); ++room) {
      const int count = random_.UniformInt(1, 2);
      for (int i = 0, attempts = 0; i < count && attempts < 100; ++attempts)
        i += one(int(room)) ? 1 : 0;
    }
    for (int attempts = 0; chairs_ < kMinChairs && attempts < 5000; ++attempts) {
      one(random_.UniformInt(0, int(plan_.rooms.size()) - 1));
    }
  }

  struct DeskChair {
    uint16_t id;
    Eigen::Vector2d xy;
    double yaw;
    int room;
  };

  OfficePlan plan_;
  SeededRandom random_;
  double time_s_;
  std::vector<Material> materials_;
  std::vector<Primitive> primitives_;
  std::vector<WorldObject> objects_;
  std::vector<OfficeObjectInfo> info_;
  std::vector<uint16_t> door_ids_;  // per room
  std::vector<Box2> taken_;
  std::vector<std::pair<Eigen::Vector2d, Eigen::Vector2d>> robot_segments_;
  std::vector<DeskChair> desk_chairs_;
  int chairs_ = 0;
  double floor_area_m2_ = 0;
  uint16_t wall_material_ = 0, corridor_wall_material_ = 0, metal_material_ = 0,
           chrome_material_ = 0, wood_material_ = 0, desk_top_material_ = 0,
           desk_panel_material_ = 0;
  std::vector<uint16_t> fabric_materials_;
};

}  // namespace

std::vector<ClassInfo> OfficeClasses() {
  return {
      {kOfficeBackground, "background", {0, 0, 0}},
      {kOfficeWall, "wall", {156, 102, 102}},
      {kOfficeFloor, "floor", {128, 64, 128}},
      {kOfficeCeiling, "ceiling", {180, 130, 70}},
      {kOfficeDoor, "door", {0, 120, 255}},
      {kOfficeChairStarBase, "chair_star_base", {0, 220, 220}},
      {kOfficeChairFourLegs, "chair_four_legs", {35, 142, 107}},
      {kOfficePerson, "person", {60, 20, 220}},
      {kOfficeTable, "table", {142, 0, 0}},
  };
}

OfficeScene BuildOfficeScene(uint32_t seed, double time_s) {
  return OfficeBuilder(seed, time_s).Build();
}

World BuildOfficeWorld(uint32_t seed, double time_s) {
  return BuildOfficeScene(seed, time_s).world;
}

void ExportOfficeObjects(const OfficeScene& scene,
                         google::protobuf::RepeatedPtrField<proto::SimObject>* out) {
  const std::vector<WorldObject>& objects = scene.world.objects();
  const int first = out->size();
  ExportObjects(scene.world, out);  // class, box and yaw; the office's extras below
  for (size_t i = 0; i < objects.size(); ++i) {
    const WorldObject& o = objects[i];
    const OfficeObjectInfo& info = scene.info[i];
    proto::SimObject* p = out->Mutable(first + static_cast<int>(i));
    if (o.class_id == kOfficePerson) {
      p->set_person_state(static_cast<proto::SimObject::PersonState>(info.person_state));
      for (int k = 0; k < 3; ++k) p->add_velocity_w(info.velocity_W[k]);
      p->set_seat_id(info.seat_object_id);
    }
    if (o.class_id == kOfficeDoor) {
      p->set_door_open(info.door_open);
      p->set_door_width_m(info.door_width_m);
    }
  }
}

std::vector<Eigen::Vector2d> OfficeRobotPath(uint32_t seed) { return OfficePlan(seed).path; }

}  // namespace paintbrush::client::sim
