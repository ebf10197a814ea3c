// Hand-built scenes for the detector tests: a 30 m × 30 m hall (floor, four walls) with one
// object in it, scanned by the simulated VLP-16 from a fixed pose 0.4 m above the floor at the
// origin, looking along +x. The objects copy the simulated office's dimensions (people, the two
// chair types, a door in a wall), so what the detectors find is known exactly.
#pragma once

#include <Eigen/Geometry>
#include <cmath>
#include <numbers>
#include <vector>

#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "client/sim/world.h"
#include "client/sim/world_building.h"
#include "common/objects/level_cloud.h"

namespace paintbrush::objects::testing {

namespace sim = paintbrush::client::sim;

constexpr float kSensorHeightM = 0.4f;

class SceneBuilder {
 public:
  SceneBuilder() {
    materials_.push_back(
        sim::MakeMaterial(sim::Pattern::kNoise, {150, 150, 150}, {170, 170, 170}, 0.2f));
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    Box({0, 0, -0.05}, {15, 15, 0.05}, I, sim::kOfficeFloor);
    for (int side : {-1, 1}) {
      Box({side * 15.05, 0, 1.35}, {0.05, 15, 1.35}, I, sim::kOfficeWall);
      Box({0, side * 15.05, 1.35}, {15, 0.05, 1.35}, I, sim::kOfficeWall);
    }
  }

  // A standing person `height` tall centred at xy, facing `yaw` (the office's proportions).
  void Person(const Eigen::Vector2d& xy, double yaw, double height = 1.75) {
    const double leg = 0.47 * height, torso = 0.3 * height;
    const Eigen::Matrix3d R = sim::RotationZ(yaw), I = Eigen::Matrix3d::Identity();
    const auto at = [&](const Eigen::Vector3d& c_O) -> Eigen::Vector3d {
      return Eigen::Vector3d(xy.x(), xy.y(), 0) + R * c_O;
    };
    for (double side : {-1.0, 1.0}) {
      Box(at({0, side * 0.1, 0.5 * leg}), {0.07, 0.075, 0.5 * leg}, R, sim::kOfficePerson);
      const double arm = 0.33 * height, shoulder = leg + torso - 0.03;
      Box(at({0, side * 0.25, shoulder - 0.5 * arm}), {0.045, 0.045, 0.5 * arm}, R,
          sim::kOfficePerson);
    }
    Box(at({0, 0, leg + 0.5 * torso}), {0.11, 0.2, 0.5 * torso}, R, sim::kOfficePerson);
    Add(sim::Shape::kSphere, at({0.01, 0, height - 0.11}), Eigen::Vector3d::Constant(0.11), I,
        sim::kOfficePerson);
  }

  // Chair type 1 (central column on a five-leg star base) or 2 (four legs) centred at xy, its
  // back towards -x of its yaw frame.
  void Chair(uint8_t type, const Eigen::Vector2d& xy, double yaw) {
    const Eigen::Matrix3d R = sim::RotationZ(yaw), I = Eigen::Matrix3d::Identity();
    const auto at = [&](const Eigen::Vector3d& c_O) -> Eigen::Vector3d {
      return Eigen::Vector3d(xy.x(), xy.y(), 0) + R * c_O;
    };
    const uint8_t c = type;
    if (type == sim::kOfficeChairStarBase) {
      for (int k = 0; k < 5; ++k) {
        const double a = 0.3 + 2 * std::numbers::pi * k / 5;
        const Eigen::Vector3d leg_O(0.165 * std::cos(a), 0.165 * std::sin(a), 0.075);
        const Eigen::Vector3d castor_O(0.31 * std::cos(a), 0.31 * std::sin(a), 0.03);
        Box(at(leg_O), {0.165, 0.022, 0.015}, R * sim::RotationZ(a), c);
        Add(sim::Shape::kSphere, at(castor_O), Eigen::Vector3d::Constant(0.03), I, c);
      }
      Add(sim::Shape::kCylinder, at({0, 0, 0.25}), {0.028, 0.028, 0.16}, R, c);
      Add(sim::Shape::kCylinder, at({0, 0, 0.095}), {0.05, 0.05, 0.035}, R, c);
      Box(at({0, 0, 0.45}), {0.24, 0.24, 0.04}, R, c);
      Box(at({-0.23, 0, 0.44}), {0.015, 0.03, 0.05}, R, c);
      Box(at({-0.25, 0, 0.78}), {0.03, 0.22, 0.23}, R * sim::RotationY(-0.1), c);
    } else {
      for (double lx : {-0.2, 0.2}) {
        for (double ly : {-0.2, 0.2}) {
          Add(sim::Shape::kCylinder, at({lx, ly, 0.21}), {0.018, 0.018, 0.21}, R, c);
        }
      }
      Box(at({0, 0, 0.445}), {0.23, 0.23, 0.025}, R, c);
      for (double ly : {-0.2, 0.2}) Box(at({-0.215, ly, 0.6}), {0.015, 0.015, 0.13}, R, c);
      Box(at({-0.215, 0, 0.8}), {0.015, 0.23, 0.09}, R, c);
    }
  }

  // A 10 cm wall across the x axis at x = wall_x from y = -6 to 6, with a door opening of
  // `width` centred at y = centre_y (2.1 m high, lintel above) and a second wall 3 m behind
  // it. The leaf (4 cm) stands closed in the opening or swung 90° to the far side.
  void DoorWall(double wall_x, double centre_y, double width, bool open) {
    const Eigen::Matrix3d I = Eigen::Matrix3d::Identity();
    const double a = centre_y - 0.5 * width, b = centre_y + 0.5 * width, h = 2.7;
    Box({wall_x, 0.5 * (-6 + a), 0.5 * h}, {0.05, 0.5 * (a + 6), 0.5 * h}, I, sim::kOfficeWall);
    Box({wall_x, 0.5 * (b + 6), 0.5 * h}, {0.05, 0.5 * (6 - b), 0.5 * h}, I, sim::kOfficeWall);
    Box({wall_x, centre_y, 0.5 * (2.1 + h)}, {0.05, 0.5 * width, 0.5 * (h - 2.1)}, I,
        sim::kOfficeWall);
    Box({wall_x + 3, 0, 0.5 * h}, {0.05, 6, 0.5 * h}, I, sim::kOfficeWall);
    const double leaf = width - 0.01;
    if (open) {  // hinged at y = b, swung to the far side
      Box({wall_x + 0.05 + 0.5 * leaf, b - 0.02, 1.05}, {0.5 * leaf, 0.02, 1.04}, I,
          sim::kOfficeDoor);
    } else {
      Box({wall_x, centre_y, 1.05}, {0.5 * leaf, 0.02, 1.04},
          sim::RotationZ(0.5 * std::numbers::pi), sim::kOfficeDoor);
    }
  }

  // A plain 10 cm wall across the x axis at x = wall_x from y = -6 to 6, 2.7 m high.
  void Wall(double wall_x) {
    Box({wall_x, 0, 1.35}, {0.05, 6, 1.35}, Eigen::Matrix3d::Identity(), sim::kOfficeWall);
  }

  // A 10 cm wall across the x axis at x = wall_x from y = -6 to y = end_y, 2.7 m high.
  void HalfWall(double wall_x, double end_y) {
    Box({wall_x, 0.5 * (end_y - 6), 1.35}, {0.05, 0.5 * (end_y + 6), 1.35},
        Eigen::Matrix3d::Identity(), sim::kOfficeWall);
  }

  // A desk (0.75 m high, 1.4 m × 0.7 m) centred at xy, along y.
  void Desk(const Eigen::Vector2d& xy) {
    Box({xy.x(), xy.y(), 0.375}, {0.35, 0.7, 0.375}, Eigen::Matrix3d::Identity(),
        sim::kOfficeTable);
  }

  // The scene scanned once from the origin (sensor 0.4 m up, looking along +x), as a cloud.
  LevelCloud Scan(double range_noise_m = 0.01, uint32_t seed = 1) const {
    sim::LidarSimOptions options;  // 0.1° steps at 5 Hz: the resolution Table 2's Hr assumes
    options.azimuth_step_deg = 0.1;
    options.rate_hz = 5;
    options.range_noise_m = range_noise_m;
    Result<sim::LidarSimulator> lidar = sim::LidarSimulator::Create(options);
    Result<sim::World> world = sim::World::Create(sim::OfficeClasses(), sim::kOfficeBackground,
                                                  materials_, primitives_, {}, sim::Lighting{});
    if (!lidar.ok() || !world.ok()) return {};
    Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
    T_W_S.translation() = Eigen::Vector3d(0, 0, kSensorHeightM);
    const sim::SimLidarScan scan = lidar->ScanFrom(*world, T_W_S, 0, seed);
    return MakeLevelCloud(scan.scan, kSensorHeightM);
  }

 private:
  void Box(const Eigen::Vector3d& c, const Eigen::Vector3d& half, const Eigen::Matrix3d& R,
           uint8_t class_id) {
    Add(sim::Shape::kBox, c, half, R, class_id);
  }
  void Add(sim::Shape shape, const Eigen::Vector3d& c, const Eigen::Vector3d& half,
           const Eigen::Matrix3d& R, uint8_t class_id) {
    primitives_.push_back(sim::MakePrimitive(shape, c, half, R, class_id, 0, 0));
  }

  std::vector<sim::Material> materials_;
  std::vector<sim::Primitive> primitives_;
};

// Scan `index` of the objects eval's walk: the robot on the simulated office's route (seed 1),
// the VLP-16 0.4 m up at 0.1° steps and 5 Hz, deskewed, 3 cm range noise, walkers moving with
// the scan's time; with the office's truth at that time.
struct OfficeView {
  sim::OfficeScene scene;
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  LevelCloud cloud;
};

inline OfficeView ScanOfficeWalk(uint64_t index) {
  sim::LidarSimOptions options;
  options.azimuth_step_deg = 0.1;
  options.rate_hz = 5;
  options.motion = sim::LidarMotion::kDeskewed;
  Result<sim::LidarSimulator> lidar = sim::LidarSimulator::Create(options);
  Result<sim::RobotTrajectory> robot = sim::RobotTrajectory::Create(sim::OfficeRobotPath(1));
  OfficeView view{sim::BuildOfficeScene(1, lidar.ok() ? lidar->ScanStartS(index) : 0), {}, {}};
  if (!lidar.ok() || !robot.ok()) return view;
  const sim::SimLidarScan scan = lidar->Scan(view.scene.world, *robot, index, 1);
  view.T_W_S = scan.T_W_S;
  view.cloud = MakeLevelCloud(scan.scan, kSensorHeightM);
  return view;
}

}  // namespace paintbrush::objects::testing
