// The office world (the LiDAR paper's indoor setting, 30 m × 15 m = 450 m²), built from a seed:
// a corridor along x with five rooms on each side, 10 cm walls, a floor (carpet in the rooms,
// tiles in the corridor) and a ceiling, one door per room (opening 0.92–0.98 m wide from the
// seed, leaf closed in the opening or swung ~90° into the room), desks, meeting tables (two
// north rooms, one south), ≥ 40 chairs of two types (type 1: central column on a five-leg star
// base; type 2: four legs) and standing, walking and sitting people. Walking people move at
// kWalkerSpeedMps along fixed lanes as a function of time_s; everything else is independent of
// time_s.
//
// Classes: the two chair types are separate classes (kOfficeChairStarBase, kOfficeChairFourLegs)
// so that class images and detection ground truth both tell them apart; people are one class
// (kOfficePerson) whose state (standing / walking / sitting) is in OfficeObjectInfo and in
// proto::SimObject::person_state. The ceiling is modelled (class kOfficeCeiling) so that no ray
// escapes the building: the world has no sky, and a background pixel is a bug.
//
// Layout (metres, world frame z up, floor top at z = 0): floor x ∈ [0, kLengthM], y ∈ [0,
// kWidthM]; outer walls inside that rectangle; corridor walls centred at y = kCorridorSouthY and
// y = kCorridorNorthY (the corridor is 2.3 m clear); partition walls between rooms at x ≈ 6, 12,
// 18, 24 (± 0.7 from the seed). Corridor walkers use the lane y = kCorridorWalkerY; the robot
// path (OfficeRobotPath) goes east along y = kRobotOutY, loops through every north room (whose
// doors are open: kVisitedRooms with desks, the others meeting rooms) and returns west along y =
// kRobotBackY, ≥ kRobotClearanceM from every obstacle, the walkers included, at all times.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "client/sim/world.h"
#include "proto/sim_dataset.pb.h"

namespace paintbrush::client::sim {

// Class ids of the office world; 0 is the background, as in StreetClass (never rendered here).
enum OfficeClass : uint8_t {
  kOfficeBackground = 0,
  kOfficeWall = 1,
  kOfficeFloor = 2,
  kOfficeCeiling = 3,
  kOfficeDoor = 4,
  kOfficeChairStarBase = 5,  // chair type 1: central column with a five-leg star base
  kOfficeChairFourLegs = 6,  // chair type 2: four legs
  kOfficePerson = 7,
  kOfficeTable = 8,  // desks and the meeting tables
};

struct OfficeLayout {
  static constexpr double kLengthM = 30.0;  // along x
  static constexpr double kWidthM = 15.0;   // along y
  static constexpr double kWallThicknessM = 0.1;
  static constexpr double kWallHeightM = 2.7;     // the ceiling's underside
  static constexpr double kCorridorSouthY = 6.3;  // centre lines of the corridor walls
  static constexpr double kCorridorNorthY = 8.7;
  static constexpr int kRoomsPerSide = 5;
  static constexpr double kDoorMinWidthM = 0.92;  // of the wall opening
  static constexpr double kDoorMaxWidthM = 0.98;
  static constexpr double kDoorHeightM = 2.1;  // of the opening; the lintel fills the rest
  static constexpr double kWalkerSpeedMps = 1.2;
  static constexpr double kCorridorWalkerY = 6.85;
  static constexpr double kRobotOutY = 8.0;   // eastbound lane of the robot path
  static constexpr double kRobotBackY = 7.6;  // westbound lane
  static constexpr double kRobotClearanceM = 0.4;
  static constexpr int kVisitedRooms =
      3;  // north rooms with desks; the other two are meeting rooms
};

enum class PersonState : uint8_t { kNone = 0, kStanding = 1, kWalking = 2, kSitting = 3 };

// Ground truth beyond WorldObject, one per World::objects() entry (same order, same id).
struct OfficeObjectInfo {
  uint16_t object_id = 0;
  uint8_t class_id = 0;
  PersonState person_state = PersonState::kNone;
  // People: velocity at the world's time (zero unless walking); sitting: the chair's object id.
  Eigen::Vector3d velocity_W = Eigen::Vector3d::Zero();
  uint16_t seat_object_id = 0;
  // Doors: the wall opening (centre at the floor, width) and whether the leaf is swung open.
  bool door_open = false;
  double door_width_m = 0;
  Eigen::Vector2d door_opening_centre_W = Eigen::Vector2d::Zero();
  double door_wall_yaw = 0;  // direction of the wall containing the opening (0: along x)
  int room = -1;             // index of the room holding the object, −1 for the corridor
};

// A room: its clear interior (inside the wall faces) and its door.
struct OfficeRoom {
  Eigen::Vector2d min_W = Eigen::Vector2d::Zero(), max_W = Eigen::Vector2d::Zero();
  bool north = false;  // off the corridor's north wall
  uint16_t door_object_id = 0;
  bool visited_by_robot = false;
  bool meeting_room = false;  // a central table with four-legged chairs, no desks
};

// A built office: the world and its ground truth. Value type.
struct OfficeScene {
  World world;
  std::vector<OfficeObjectInfo> info;  // parallel to world.objects()
  std::vector<OfficeRoom> rooms;       // south rooms west to east, then north rooms
  double floor_area_m2 = 0;            // sum of the floor boxes
};

// The class table of the office world.
std::vector<ClassInfo> OfficeClasses();

// The office of `seed` at time `time_s` (room sizes, door widths and states, furniture, people
// and their lanes). Deterministic in (seed, time_s); only walking people depend on time_s. Every
// WorldObject is one door, chair, table or person; walls, floor and ceiling have object id 0.
OfficeScene BuildOfficeScene(uint32_t seed, double time_s = 0);
World BuildOfficeWorld(uint32_t seed, double time_s = 0);

// Ground truth of every object of `scene`, appended to `out` (id, class, bounding box centre,
// half extents in the yaw frame, yaw; the footprint is the xy part) with the office extras:
// person_state, door_open, door_width_m, velocity_w, seat_id.
void ExportOfficeObjects(const OfficeScene& scene,
                         google::protobuf::RepeatedPtrField<proto::SimObject>* out);

// A closed loop of waypoints (the last connects back to the first) for a robot carrying a LiDAR
// 0.4 m above the floor: east along the corridor, into and around every north room through
// their open doors (crossing each doorway at its centre, perpendicular to the wall), and
// back west. Every segment is ≥ kRobotClearanceM from every obstacle of BuildOfficeScene(seed, t)
// for any t. Deterministic in `seed`.
std::vector<Eigen::Vector2d> OfficeRobotPath(uint32_t seed);

}  // namespace paintbrush::client::sim
