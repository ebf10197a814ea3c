// The office world against its specification: floor area, chairs, doors (widths measured by ray
// casting), determinism, walking people, exact floor hits, rays through doors, a clear robot path
// and a rendered view.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <numbers>

#include "client/sim/office_world.h"

namespace paintbrush::client::sim {
namespace {

using L = OfficeLayout;

const OfficeObjectInfo& InfoOf(const OfficeScene& scene, uint16_t id) {
  return scene.info.at(id - 1);  // ids are 1-based positions
}

bool IsChair(uint8_t c) { return c == kOfficeChairStarBase || c == kOfficeChairFourLegs; }

// Camera at `eye` looking at `target`, world z up.
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target) {
  const Eigen::Vector3d forward = (target - eye).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() << right, down, forward;
  T_W_C.translation() = eye;
  return T_W_C;
}

TEST(OfficeWorldTest, FloorAreaIsAbout450SquareMetres) {
  const OfficeScene scene = BuildOfficeScene(1);
  double area = 0;
  for (const Primitive& p : scene.world.primitives()) {
    if (p.class_id != kOfficeFloor) continue;
    EXPECT_EQ(p.shape, Shape::kQuad);
    EXPECT_EQ(p.centre_W.z(), 0.0);
    area += 4 * p.half_extents.x() * p.half_extents.y();
  }
  EXPECT_NEAR(area, scene.floor_area_m2, 1e-9);
  EXPECT_GE(area, 400.0);
  EXPECT_LE(area, 500.0);
  EXPECT_NEAR(area, L::kLengthM * L::kWidthM, 1e-9);
  EXPECT_EQ(scene.rooms.size(), size_t{2 * L::kRoomsPerSide});
}

TEST(OfficeWorldTest, HasFortyChairsOfBothTypesInsideTheirRooms) {
  for (uint32_t seed : {1u, 2u, 3u, 4u}) {
    const OfficeScene scene = BuildOfficeScene(seed);
    std::map<uint8_t, int> count;
    std::map<uint16_t, std::map<Shape, int>> shapes;  // per chair: primitives by shape
    for (const Primitive& p : scene.world.primitives()) {
      if (IsChair(p.class_id)) ++shapes[p.object_id][p.shape];
    }
    std::map<uint16_t, const OfficeRoom*> room_of;
    for (const WorldObject& o : scene.world.objects()) {
      ++count[o.class_id];
      if (!IsChair(o.class_id)) continue;
      if (o.class_id == kOfficeChairStarBase) {
        EXPECT_EQ(shapes[o.id][Shape::kCylinder], 2) << "column and hub";
        EXPECT_EQ(shapes[o.id][Shape::kBox], 5 + 3) << "five star legs, seat, back post, back";
      } else {
        EXPECT_EQ(shapes[o.id][Shape::kCylinder], 4) << "four legs";
      }
      const OfficeRoom& room = scene.rooms.at(InfoOf(scene, o.id).room);
      room_of[o.id] = &room;
      EXPECT_NEAR(o.centre_W.z() - o.half_extents.z(), 0.0, 1e-9) << "stands on the floor";
    }
    // Every part of every chair lies inside its room: no chair stands in a wall.
    for (const Primitive& p : scene.world.primitives()) {
      if (!IsChair(p.class_id)) continue;
      const OfficeRoom& room = *room_of.at(p.object_id);
      Eigen::Vector3d h = p.half_extents;
      if (p.shape == Shape::kCylinder) h.y() = h.x();
      if (p.shape == Shape::kSphere) h.setConstant(h.x());
      const Eigen::Vector2d extent = (p.R_W_P.cwiseAbs() * h).head<2>();
      EXPECT_TRUE(((p.centre_W.head<2>() - extent).array() > room.min_W.array()).all() &&
                  ((p.centre_W.head<2>() + extent).array() < room.max_W.array()).all())
          << "seed " << seed << " chair " << p.object_id;
    }
    EXPECT_GE(count[kOfficeChairStarBase] + count[kOfficeChairFourLegs], 40) << "seed " << seed;
    EXPECT_GE(count[kOfficeChairStarBase], 10) << "seed " << seed;
    EXPECT_GE(count[kOfficeChairFourLegs], 5) << "seed " << seed;
    EXPECT_GE(count[kOfficeTable], 8) << "seed " << seed;
  }
}

TEST(OfficeWorldTest, DoorOpeningsAreNinetyTwoToNinetyEightCentimetresOpenAndClosed) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const OfficeScene scene = BuildOfficeScene(seed);
    int open = 0, closed = 0;
    for (const WorldObject& o : scene.world.objects()) {
      if (o.class_id != kOfficeDoor) continue;
      const OfficeObjectInfo& info = InfoOf(scene, o.id);
      EXPECT_GE(info.door_width_m, L::kDoorMinWidthM);
      EXPECT_LE(info.door_width_m, L::kDoorMaxWidthM);
      // Measure the opening: along the wall's centre line just below the lintel (above the
      // leaf), the jambs are the first hits either way.
      const Eigen::Vector3d o_W(info.door_opening_centre_W.x(), info.door_opening_centre_W.y(),
                                L::kDoorHeightM - 0.005);
      const RayHit left = scene.world.Cast(o_W, -Eigen::Vector3d::UnitX());
      const RayHit right = scene.world.Cast(o_W, Eigen::Vector3d::UnitX());
      ASSERT_TRUE(left.hit() && right.hit());
      EXPECT_EQ(scene.world.primitives()[left.primitive].class_id, kOfficeWall);
      EXPECT_EQ(scene.world.primitives()[right.primitive].class_id, kOfficeWall);
      EXPECT_NEAR(left.t + right.t, info.door_width_m, 1e-9);
      // An open leaf is turned about 90° from the wall; a closed one lies along it.
      const double along_wall = std::abs(std::cos(o.yaw - info.door_wall_yaw));
      if (info.door_open) {
        ++open;
        EXPECT_LT(along_wall, 0.2);
      } else {
        ++closed;
        EXPECT_NEAR(along_wall, 1.0, 1e-9);
        EXPECT_NEAR(o.centre_W.y(), info.door_opening_centre_W.y(), 1e-9) << "in the opening";
      }
    }
    EXPECT_GE(open + closed, 8);
    EXPECT_GE(open, L::kVisitedRooms);
    EXPECT_GE(closed, 3);
  }
}

TEST(OfficeWorldTest, SameSeedSameWorldOtherSeedOtherWorld) {
  const World a = BuildOfficeWorld(7), b = BuildOfficeWorld(7), c = BuildOfficeWorld(8);
  ASSERT_EQ(a.primitives().size(), b.primitives().size());
  for (size_t i = 0; i < a.primitives().size(); ++i) {
    const Primitive &p = a.primitives()[i], &q = b.primitives()[i];
    EXPECT_EQ(p.shape, q.shape);
    EXPECT_EQ(p.centre_W, q.centre_W);
    EXPECT_EQ(p.half_extents, q.half_extents);
    EXPECT_EQ(p.R_W_P, q.R_W_P);
    EXPECT_EQ(p.class_id, q.class_id);
    EXPECT_EQ(p.object_id, q.object_id);
    EXPECT_EQ(p.material, q.material);
  }
  bool differs = a.primitives().size() != c.primitives().size();
  for (size_t i = 0; !differs && i < a.primitives().size(); ++i) {
    differs = a.primitives()[i].centre_W != c.primitives()[i].centre_W;
  }
  EXPECT_TRUE(differs);
}

TEST(OfficeWorldTest, WalkingPeopleMoveAtWalkingSpeedOthersStay) {
  const OfficeScene t0 = BuildOfficeScene(3, 0.0), t1 = BuildOfficeScene(3, 1.0);
  ASSERT_EQ(t0.world.objects().size(), t1.world.objects().size());
  std::map<PersonState, int> states;
  for (size_t i = 0; i < t0.world.objects().size(); ++i) {
    const WorldObject &a = t0.world.objects()[i], &b = t1.world.objects()[i];
    ASSERT_EQ(a.class_id, b.class_id);
    const OfficeObjectInfo& info = t0.info[i];
    if (a.class_id == kOfficePerson) ++states[info.person_state];
    if (info.person_state == PersonState::kWalking) {
      const Eigen::Vector2d moved = b.centre_W.head<2>() - a.centre_W.head<2>();
      EXPECT_NEAR(moved.norm(), L::kWalkerSpeedMps,
                  0.05);  // the box shifts a little with the stride
      EXPECT_NEAR(info.velocity_W.norm(), L::kWalkerSpeedMps, 1e-12);
      EXPECT_GT(moved.dot(info.velocity_W.head<2>()), 0);
      EXPECT_NEAR(std::cos(a.yaw), info.velocity_W.x() / L::kWalkerSpeedMps, 1e-9) << "faces ahead";
    } else {
      EXPECT_EQ(a.centre_W, b.centre_W);
      EXPECT_EQ(a.half_extents, b.half_extents);
      EXPECT_EQ(a.yaw, b.yaw);
    }
  }
  EXPECT_GE(states[PersonState::kWalking], 2);
  EXPECT_GE(states[PersonState::kStanding], 3);
  EXPECT_GE(states[PersonState::kSitting], 3);
}

TEST(OfficeWorldTest, PeopleHaveHumanHeights) {
  const OfficeScene scene = BuildOfficeScene(2);
  for (const WorldObject& o : scene.world.objects()) {
    if (o.class_id != kOfficePerson) continue;
    const OfficeObjectInfo& info = InfoOf(scene, o.id);
    const double top = o.centre_W.z() + o.half_extents.z();
    EXPECT_NEAR(o.centre_W.z() - o.half_extents.z(), 0.0, 0.02);
    if (info.person_state == PersonState::kSitting) {
      EXPECT_GT(top, 1.2);
      EXPECT_LT(top, 1.5);
      const WorldObject& seat = scene.world.objects().at(info.seat_object_id - 1);
      EXPECT_TRUE(IsChair(seat.class_id));
      EXPECT_LT((seat.centre_W.head<2>() - o.centre_W.head<2>()).norm(), 0.3);
    } else {
      EXPECT_GE(top, 1.6 - 0.01);
      EXPECT_LE(top, 1.9 + 0.01);
    }
  }
}

TEST(OfficeWorldTest, DownwardRayHitsTheFloorAtZeroExactly) {
  const OfficeScene scene = BuildOfficeScene(1);
  const std::vector<Eigen::Vector2d> path = OfficeRobotPath(1);
  for (const Eigen::Vector2d& p : {path.front(), path[2]}) {  // the corridor and a room
    for (double height : {1.0, 0.4, 2.3}) {
      const Eigen::Vector3d o(p.x(), p.y(), height);
      const RayHit hit = scene.world.Cast(o, -Eigen::Vector3d::UnitZ());
      ASSERT_TRUE(hit.hit());
      EXPECT_EQ(scene.world.primitives()[hit.primitive].class_id, kOfficeFloor);
      EXPECT_EQ((o - hit.t * Eigen::Vector3d::UnitZ()).z(), 0.0);
      EXPECT_EQ(hit.t, height);
    }
  }
}

TEST(OfficeWorldTest, RaysPassOpenDoorsAndHitClosedOnes) {
  const OfficeScene scene = BuildOfficeScene(4);
  int checked_open = 0, checked_closed = 0;
  for (const WorldObject& o : scene.world.objects()) {
    if (o.class_id != kOfficeDoor) continue;
    const OfficeObjectInfo& info = InfoOf(scene, o.id);
    const Eigen::Vector2d& c = info.door_opening_centre_W;
    const double into_room = c.y() > 0.5 * L::kWidthM ? 1.0 : -1.0;
    // From the corridor, 0.2 m in front of the wall (clear of the walkers' lane).
    const Eigen::Vector3d from(c.x(), c.y() - into_room * 0.25, 1.0);
    const RayHit hit = scene.world.Cast(from, Eigen::Vector3d(0, into_room, 0));
    ASSERT_TRUE(hit.hit());
    const Primitive& p = scene.world.primitives()[hit.primitive];
    if (info.door_open) {
      ++checked_open;
      EXPECT_NE(p.class_id, kOfficeDoor);
      EXPECT_GT(hit.t, 0.25 + 0.5 * L::kWallThicknessM) << "went through the opening";
    } else {
      ++checked_closed;
      EXPECT_EQ(p.class_id, kOfficeDoor);
      EXPECT_EQ(p.object_id, o.id);
      EXPECT_NEAR(hit.t, 0.25 - 0.02, 1e-9);
    }
  }
  EXPECT_GE(checked_open, 1);
  EXPECT_GE(checked_closed, 1);
}

TEST(OfficeWorldTest, RobotPathIsClearAtLidarHeight) {
  for (uint32_t seed : {1u, 2u, 3u}) {
    const std::vector<Eigen::Vector2d> path = OfficeRobotPath(seed);
    ASSERT_GE(path.size(), size_t{8});
    for (double time_s : {0.0, 1.0, 6.5, 23.0}) {
      const OfficeScene scene = BuildOfficeScene(seed, time_s);
      for (size_t i = 0; i < path.size(); ++i) {
        const Eigen::Vector2d a = path[i], b = path[(i + 1) % path.size()];
        const double length = (b - a).norm();
        if (length < 1e-9) continue;
        const Eigen::Vector2d dir = (b - a) / length, side(-dir.y(), dir.x());
        for (double offset : {-0.35, 0.0, 0.35}) {
          const Eigen::Vector2d o = a + offset * side;
          const RayHit hit = scene.world.Cast(Eigen::Vector3d(o.x(), o.y(), 0.4),
                                              Eigen::Vector3d(dir.x(), dir.y(), 0), 1e-9, length);
          EXPECT_FALSE(hit.hit())
              << "seed " << seed << " t " << time_s << " segment " << i << " offset " << offset
              << " hits "
              << scene.world.ClassName(
                     scene.world.primitives()[std::max(hit.primitive, 0)].class_id)
              << " at " << hit.t;
        }
      }
      if (time_s > 0) continue;
      // The loop enters every visited room, through its (open) door.
      for (const OfficeRoom& room : scene.rooms) {
        if (!room.visited_by_robot) continue;
        EXPECT_TRUE(InfoOf(scene, room.door_object_id).door_open);
        int inside = 0;
        for (const Eigen::Vector2d& p : path) {
          inside +=
              (p.array() > room.min_W.array()).all() && (p.array() < room.max_W.array()).all();
        }
        EXPECT_GE(inside, 3);
      }
    }
  }
}

// The route enters two meeting rooms, whose table and four-legged chairs still stand (the
// furniture keeps clear of the route, so a route through them would leave them empty; a row's
// middle chair may not fit beside its neighbours, route or not), and
// passes within 1.5-3 m of most of those chairs, the angle segmentation's reference distance.
TEST(OfficeWorldTest, RobotPathEntersTwoFurnishedMeetingRooms) {
  for (uint32_t seed : {1u, 2u, 3u, 4u}) {
    const OfficeScene scene = BuildOfficeScene(seed);
    const std::vector<Eigen::Vector2d> path = OfficeRobotPath(seed);
    auto inside = [](const OfficeRoom& room, const Eigen::Vector2d& p) {
      return (p.array() > room.min_W.array()).all() && (p.array() < room.max_W.array()).all();
    };
    int entered = 0;
    for (size_t r = 0; r < scene.rooms.size(); ++r) {
      const OfficeRoom& room = scene.rooms[r];
      if (!room.meeting_room) continue;
      int waypoints = 0;
      for (const Eigen::Vector2d& p : path) waypoints += inside(room, p);
      if (waypoints == 0) continue;
      ++entered;
      EXPECT_TRUE(room.visited_by_robot) << "seed " << seed << " room " << r;
      int tables = 0, chairs = 0, near = 0;
      for (const WorldObject& o : scene.world.objects()) {
        if (InfoOf(scene, o.id).room != static_cast<int>(r)) continue;
        tables += o.class_id == kOfficeTable;
        if (o.class_id != kOfficeChairFourLegs) continue;
        ++chairs;
        double closest = 1e9;
        for (const Eigen::Vector2d& p : path) {
          if (inside(room, p)) closest = std::min(closest, (p - o.centre_W.head<2>()).norm());
        }
        near += closest > 1.0 && closest < 3.0;
      }
      EXPECT_EQ(tables, 1) << "seed " << seed << " room " << r;
      EXPECT_GE(chairs, 6) << "seed " << seed << " room " << r;  // two a side, one each end
      EXPECT_GE(near, chairs / 2) << "seed " << seed << " room " << r;
    }
    EXPECT_GE(entered, 2) << "seed " << seed;
  }
}

TEST(OfficeWorldTest, RenderedViewSeesWallFloorAndChairs) {
  const OfficeScene scene = BuildOfficeScene(1);
  const std::vector<Eigen::Vector2d> path = OfficeRobotPath(1);
  PinholeCamera camera;
  camera.width = 640;
  camera.height = 480;
  camera.fx = camera.fy = 400;
  camera.cx = 319.5;
  camera.cy = 239.5;
  // From inside the first visited room, looking at its desks along the outer wall.
  const Eigen::Vector3d eye(path[2].x(), path[2].y(), 1.4);
  const ViewRender view = scene.world.Render(
      camera, LookAt(eye, Eigen::Vector3d(eye.x(), L::kWidthM, 0.5)), RenderParts{true, false});
  std::map<int, int> pixels;
  for (int v = 0; v < view.class_id.rows; ++v) {
    for (int u = 0; u < view.class_id.cols; ++u) ++pixels[view.class_id.at<uint8_t>(v, u)];
  }
  EXPECT_EQ(pixels[kOfficeBackground], 0) << "the building is closed";
  EXPECT_GT(pixels[kOfficeWall], 10000);
  EXPECT_GT(pixels[kOfficeFloor], 10000);
  EXPECT_GT(pixels[kOfficeChairStarBase] + pixels[kOfficeChairFourLegs], 1000);
  EXPECT_GT(pixels[kOfficeTable], 1000);
}

TEST(OfficeWorldTest, ExportsObjectGroundTruth) {
  const OfficeScene scene = BuildOfficeScene(5, 2.0);
  google::protobuf::RepeatedPtrField<proto::SimObject> objects;
  ExportOfficeObjects(scene, &objects);
  ASSERT_EQ(objects.size(), static_cast<int>(scene.world.objects().size()));
  std::map<int, int> states;
  int doors = 0, chairs = 0;
  for (int i = 0; i < objects.size(); ++i) {
    const proto::SimObject& p = objects[i];
    const WorldObject& o = scene.world.objects()[i];
    EXPECT_EQ(p.id(), o.id);
    EXPECT_EQ(p.class_id(), o.class_id);
    ASSERT_EQ(p.centre_w_size(), 3);
    ASSERT_EQ(p.half_extents_size(), 3);
    for (int k = 0; k < 3; ++k) {
      EXPECT_EQ(p.centre_w(k), o.centre_W[k]);
      EXPECT_EQ(p.half_extents(k), o.half_extents[k]);
    }
    EXPECT_EQ(p.yaw(), o.yaw);
    chairs += IsChair(static_cast<uint8_t>(p.class_id()));
    if (p.class_id() == kOfficeDoor) {
      ++doors;
      EXPECT_EQ(p.door_open(), scene.info[i].door_open);
      EXPECT_GE(p.door_width_m(), L::kDoorMinWidthM);
    }
    if (p.class_id() == kOfficePerson) {
      ++states[p.person_state()];
      ASSERT_EQ(p.velocity_w_size(), 3);
      EXPECT_EQ(p.person_state() == proto::SimObject::WALKING,
                p.velocity_w(0) != 0 || p.velocity_w(1) != 0);
      if (p.person_state() == proto::SimObject::SITTING) {
        EXPECT_TRUE(IsChair(static_cast<uint8_t>(objects[p.seat_id() - 1].class_id())));
      }
    } else {
      EXPECT_EQ(p.person_state(), proto::SimObject::PERSON_STATE_NONE);
    }
  }
  EXPECT_EQ(doors, 2 * L::kRoomsPerSide);
  EXPECT_GE(chairs, 40);
  EXPECT_GE(states[proto::SimObject::STANDING], 1);
  EXPECT_GE(states[proto::SimObject::WALKING], 1);
  EXPECT_GE(states[proto::SimObject::SITTING], 1);
}

}  // namespace
}  // namespace paintbrush::client::sim
