// The simulated VLP-16 and the robot trajectory: in a closed box room built here (walls, floor,
// a pillar) every range is checked against the analytic distance, noise against its σ, and the
// layout (rings, azimuths, stamps) against the decoder's conventions; a few scans in the street
// world check that the beams see what is there.
#include "client/sim/lidar_sim.h"
#include "client/sim/world_building.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numbers>
#include <opencv2/core.hpp>
#include <set>

#include "client/sim/street_world.h"

namespace paintbrush::client::sim {
namespace {

constexpr double kPi = std::numbers::pi;

// The room: walls at x = ±5 and y = ±4 (inner faces), 3 m high, a floor plane at z = 0, a
// ceiling, and a cylindrical pillar of radius 0.3 at (1.5, 0.5).
constexpr double kRoomX = 5, kRoomY = 4, kRoomZ = 3;
const Eigen::Vector2d kPillar(1.5, 0.5);
constexpr double kPillarRadius = 0.3;
enum RoomClass : uint8_t { kAir = 0, kWall = 1, kFloor = 2, kPillarClass = 3 };

World BuildRoom() {
  std::vector<ClassInfo> classes = {{kAir, "air", {0, 0, 0}},
                                    {kWall, "wall", {200, 200, 200}},
                                    {kFloor, "floor", {100, 100, 100}},
                                    {kPillarClass, "pillar", {0, 0, 255}}};
  Material wall, floor, pillar;
  wall.base_bgr = {200, 200, 200};
  floor.base_bgr = {90, 90, 90};
  pillar.base_bgr = {60, 60, 200};
  std::vector<Primitive> primitives;
  const auto add = [&](Shape shape, Eigen::Vector3d centre, Eigen::Vector3d half, uint8_t class_id,
                       uint16_t object, uint16_t material) {
    primitives.push_back(MakePrimitive(shape, centre, half, Eigen::Matrix3d::Identity(), class_id,
                                       object, material));
  };
  add(Shape::kPlane, {0, 0, 0}, {1, 1, 1}, kFloor, 0, 1);
  for (int s : {-1, 1}) {
    add(Shape::kBox, {s * (kRoomX + 0.1), 0, 1.5}, {0.1, kRoomY + 0.2, 1.6}, kWall, 1, 0);
    add(Shape::kBox, {0, s * (kRoomY + 0.1), 1.5}, {kRoomX + 0.2, 0.1, 1.6}, kWall, 1, 0);
  }
  add(Shape::kBox, {0, 0, kRoomZ + 0.1}, {kRoomX + 0.2, kRoomY + 0.2, 0.1}, kWall, 1, 0);
  add(Shape::kCylinder, {kPillar.x(), kPillar.y(), 1.5}, {kPillarRadius, kPillarRadius, 1.5},
      kPillarClass, 2, 2);
  Result<World> world =
      World::Create(classes, kAir, {wall, floor, pillar}, primitives, {}, Lighting{});
  EXPECT_TRUE(world.ok()) << world.status().ToString();
  return std::move(world).value();
}

// Distance along the unit ray o + t d to the room's surfaces, and the class hit, computed
// without the World.
double AnalyticRange(const Eigen::Vector3d& o, const Eigen::Vector3d& d, uint8_t* class_id) {
  double best = std::numeric_limits<double>::infinity();
  const auto plane = [&](int axis, double at, uint8_t cls) {
    if (d[axis] == 0) return;
    const double t = (at - o[axis]) / d[axis];
    if (t > 0 && t < best) {
      best = t;
      *class_id = cls;
    }
  };
  plane(0, kRoomX, kWall);
  plane(0, -kRoomX, kWall);
  plane(1, kRoomY, kWall);
  plane(1, -kRoomY, kWall);
  plane(2, kRoomZ, kWall);
  plane(2, 0, kFloor);
  // Pillar: |o.xy + t d.xy − c|² = R².
  const Eigen::Vector2d q = o.head<2>() - kPillar, e = d.head<2>();
  const double a = e.squaredNorm(), b = 2 * q.dot(e);
  const double c = q.squaredNorm() - kPillarRadius * kPillarRadius;
  const double disc = b * b - 4 * a * c;
  if (a > 0 && disc >= 0) {
    const double t = (-b - std::sqrt(disc)) / (2 * a);
    const double z = o.z() + t * d.z();
    if (t > 0 && t < best && z >= 0 && z <= kRoomZ) {
      best = t;
      *class_id = kPillarClass;
    }
  }
  return best;
}

// Distance of a world point from the surface of its class.
double SurfaceDistance(const Eigen::Vector3d& p_W, uint8_t class_id) {
  switch (class_id) {
    case kFloor:
      return std::abs(p_W.z());
    case kPillarClass:
      return std::abs((p_W.head<2>() - kPillar).norm() - kPillarRadius);
    case kWall:
      return std::min({std::abs(std::abs(p_W.x()) - kRoomX), std::abs(std::abs(p_W.y()) - kRoomY),
                       std::abs(p_W.z() - kRoomZ)});
    default:
      return std::numeric_limits<double>::infinity();
  }
}

Eigen::Isometry3d Pose(double x, double y, double z, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

// Largest entry of |A − B| (a plain loop: Eigen's vectorised 4×4 reductions trip a false
// -Wmaybe-uninitialized of GCC 12 under -march=native).
double PoseDifference(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  double worst = 0;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) {
      worst = std::max(worst, std::abs(a.matrix()(r, c) - b.matrix()(r, c)));
    }
  }
  return worst;
}

LidarSimulator MakeSim(LidarSimOptions options) {
  Result<LidarSimulator> sim = LidarSimulator::Create(options);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  return std::move(sim).value();
}

LidarSimOptions ExactOptions() {
  LidarSimOptions options;
  options.range_noise_m = 0;
  options.range_resolution_m = 0;
  return options;
}

// A loop around the room's middle, clear of the pillar by ≥ 1.5 m.
RobotTrajectory RoomLoop(double speed = 0.8) {
  RobotTrajectoryOptions options;
  options.speed_mps = speed;
  Result<RobotTrajectory> robot =
      RobotTrajectory::Create({{-3, -2.5}, {3.5, -2.5}, {3.5, 2.5}, {-3, 2.5}}, options);
  EXPECT_TRUE(robot.ok()) << robot.status().ToString();
  return std::move(robot).value();
}

bool SameScan(const SimLidarScan& a, const SimLidarScan& b) {
  if (a.scan.points.size() != b.scan.points.size() || a.class_id != b.class_id ||
      a.object_id != b.object_id || a.scan.stamp_ns != b.scan.stamp_ns) {
    return false;
  }
  for (size_t i = 0; i < a.scan.points.size(); ++i) {
    const LidarPoint &p = a.scan.points[i], &q = b.scan.points[i];
    if (p.p_S != q.p_S || p.range_m != q.range_m || p.intensity != q.intensity ||
        p.azimuth_deg != q.azimuth_deg || p.stamp_ns != q.stamp_ns) {
      return false;
    }
  }
  return true;
}

TEST(LidarSimOptionsTest, StepRateAndRangesValidated) {
  LidarSimOptions options;
  EXPECT_TRUE(options.Validate().ok());
  for (double step : {0.05, 0.099, 0.41, 1.0, -0.2, std::nan("")}) {
    options.azimuth_step_deg = step;
    EXPECT_EQ(options.Validate().code(), StatusCode::kInvalidArgument) << step;
  }
  options.azimuth_step_deg = 0.4;
  EXPECT_TRUE(options.Validate().ok());
  options.rate_hz = 20;
  EXPECT_TRUE(options.Validate().ok());
  // 3600 sequences of 55.296 µs take 199 ms: only ≤ 5.02 Hz (the real sensor's 0.1° at 5 Hz).
  options.azimuth_step_deg = 0.1;
  options.rate_hz = 10;
  const Status too_fast = options.Validate();
  EXPECT_EQ(too_fast.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(too_fast.message().find("rate_hz"), std::string::npos) << too_fast.message();
  options.rate_hz = 5;
  EXPECT_TRUE(options.Validate().ok());
  LidarSimOptions bad;
  bad.range_noise_m = -0.01;
  EXPECT_FALSE(bad.Validate().ok());
  bad = {};
  bad.max_range_m = 0.4;  // below min_range_m
  EXPECT_FALSE(bad.Validate().ok());
  EXPECT_FALSE(LidarSimulator::Create(bad).ok());
}

TEST(LidarSimTest, RingsElevationsAndPointCountsAreTheVlp16s) {
  const World room = BuildRoom();
  const RobotTrajectory robot = RoomLoop();
  struct Case {
    double step, rate;
    size_t points;
  };
  for (const Case c :
       {Case{0.2, 10, 28800}, Case{0.1, 5, 57600}, Case{0.4, 10, 14400}, Case{0.3, 10, 19200}}) {
    LidarSimOptions options;
    options.azimuth_step_deg = c.step;
    options.rate_hz = c.rate;
    const LidarSimulator sim = MakeSim(options);
    EXPECT_EQ(sim.points_per_scan(), c.points) << c.step;
    const SimLidarScan scan = sim.Scan(room, robot, 3, 1);
    ASSERT_EQ(scan.scan.points.size(), c.points);
    ASSERT_EQ(scan.class_id.size(), c.points);
    ASSERT_EQ(scan.object_id.size(), c.points);
    std::map<int, std::set<float>> elevations_of_ring;
    std::map<int, size_t> points_of_ring;
    for (size_t i = 0; i < scan.scan.points.size(); ++i) {
      const LidarPoint& p = scan.scan.points[i];
      EXPECT_EQ(p.laser_id, i % 16);  // firing order
      EXPECT_EQ(p.elevation_deg, Vlp16::kElevationDeg[p.laser_id]);
      elevations_of_ring[p.ring].insert(p.elevation_deg);
      ++points_of_ring[p.ring];
      EXPECT_FALSE(p.last_return);
    }
    ASSERT_EQ(elevations_of_ring.size(), 16u);
    for (const auto& [ring, elevations] : elevations_of_ring) {
      ASSERT_EQ(elevations.size(), 1u);
      EXPECT_EQ(*elevations.begin(), -15.0f + 2.0f * ring);  // ring 0 = −15° … 15 = +15°
      EXPECT_EQ(points_of_ring[ring], c.points / 16);
    }
  }
  // The firing order of the manual: −15, 1, −13, 3, … .
  const SimLidarScan scan = MakeSim({}).Scan(room, robot, 0, 1);
  const float expected[16] = {-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15};
  for (int j = 0; j < 16; ++j) EXPECT_EQ(scan.scan.points[j].elevation_deg, expected[j]);
}

TEST(LidarSimTest, AzimuthsIncreaseAndStampsFollowTheFiringTiming) {
  const World room = BuildRoom();
  const RobotTrajectory robot = RoomLoop();
  const LidarSimulator sim = MakeSim({});
  for (uint64_t index : {0ull, 1ull, 7ull, 123456ull}) {
    EXPECT_EQ(sim.ScanStampNs(index), static_cast<int64_t>(index) * 100'000'000);
    const SimLidarScan scan = sim.Scan(room, robot, index, 2);
    const std::vector<LidarPoint>& points = scan.scan.points;
    EXPECT_EQ(scan.scan.stamp_ns, sim.ScanStampNs(index));
    EXPECT_EQ(scan.scan.stamp_ns, points.front().stamp_ns);
    EXPECT_EQ(scan.scan.end_stamp_ns, points.back().stamp_ns);
    EXPECT_EQ(scan.scan.packets, 75u);  // 1800 sequences, 24 per packet
    EXPECT_EQ(scan.scan_index, index);
    float previous = -1;
    for (size_t i = 0; i < points.size(); ++i) {
      const int k = static_cast<int>(i / 16), j = static_cast<int>(i % 16);
      ASSERT_EQ(points[i].stamp_ns, scan.scan.stamp_ns + k * 55296 + j * 2304) << i;
      ASSERT_GT(points[i].azimuth_deg, previous) << i;
      ASSERT_LT(points[i].azimuth_deg, 360.0f);
      // Azimuth advances by the step per sequence, interpolated per laser as the decoder does.
      ASSERT_NEAR(points[i].azimuth_deg, 0.2 * (k + j * 2.304 / 55.296), 1e-4) << i;
      previous = points[i].azimuth_deg;
    }
    EXPECT_EQ(points.front().azimuth_deg, 0.0f);
    // A revolution lasts 1800 × 55.296 µs = 99.53 ms, inside the 100 ms period.
    EXPECT_EQ(scan.scan.end_stamp_ns - scan.scan.stamp_ns, 1799 * 55296 + 15 * 2304);
  }
}

TEST(LidarSimTest, ZeroNoiseRangesEqualTheAnalyticDistances) {
  const World room = BuildRoom();
  const LidarSimulator sim = MakeSim(ExactOptions());
  for (const Eigen::Isometry3d& T_W_S : {Pose(-1, 0.5, 0.4, 0.3), Pose(3.2, -2.1, 1.1, -2.0)}) {
    const SimLidarScan scan = sim.ScanFrom(room, T_W_S, 0, 1);
    EXPECT_EQ(PoseDifference(scan.T_W_S, T_W_S), 0);
    double worst_range = 0, worst_plane = 0;
    std::map<uint8_t, size_t> classes;
    for (size_t i = 0; i < scan.scan.points.size(); ++i) {
      const LidarPoint& p = scan.scan.points[i];
      // The decoder's convention gives the ray direction in S.
      const double w = p.elevation_deg * kPi / 180, a = p.azimuth_deg * kPi / 180;
      const Eigen::Vector3d d_S(std::cos(w) * std::cos(a), -std::cos(w) * std::sin(a), std::sin(w));
      uint8_t expected_class = kAir;
      const double range =
          AnalyticRange(T_W_S.translation(), T_W_S.linear() * d_S, &expected_class);
      ASSERT_GT(p.range_m, 0) << i;  // the room is closed: every beam returns
      worst_range = std::max(worst_range, std::abs(p.range_m - range));
      ASSERT_EQ(scan.class_id[i], expected_class) << i << " range " << range;
      EXPECT_EQ(scan.object_id[i], expected_class == kFloor ? 0 : expected_class == kWall ? 1 : 2);
      EXPECT_NEAR(p.p_S.norm(), p.range_m, 1e-4);
      const Eigen::Vector3d p_W = T_W_S * p.p_S.cast<double>();
      worst_plane = std::max(worst_plane, SurfaceDistance(p_W, scan.class_id[i]));
      EXPECT_GE(p.intensity, 1);
      EXPECT_LE(p.intensity, 100);
      ++classes[scan.class_id[i]];
    }
    EXPECT_LE(worst_range, 1e-3);
    EXPECT_LE(worst_plane, 1e-3);
    EXPECT_GT(classes[kWall], 1000u);
    EXPECT_GT(classes[kFloor], 1000u);
    EXPECT_GT(classes[kPillarClass], 10u);
  }
}

TEST(LidarSimTest, NoReturnsBeyondMaxRange) {
  const World room = BuildRoom();
  LidarSimOptions options = ExactOptions();
  options.max_range_m = 3.0;
  const LidarSimulator sim = MakeSim(options);
  const Eigen::Isometry3d T_W_S = Pose(-1, 0.5, 0.4, 0.3);
  const SimLidarScan scan = sim.ScanFrom(room, T_W_S, 0, 1);
  size_t none = 0;
  for (size_t i = 0; i < scan.scan.points.size(); ++i) {
    const LidarPoint& p = scan.scan.points[i];
    if (p.range_m == 0) {
      ++none;
      EXPECT_EQ(p.p_S, Eigen::Vector3f::Zero());
      EXPECT_EQ(p.intensity, 0);
      EXPECT_EQ(scan.class_id[i], kAir);
      EXPECT_EQ(scan.object_id[i], 0);
    } else {
      EXPECT_LT(p.range_m, 3.0);
      uint8_t cls = kAir;
      const Eigen::Vector3d d_W = T_W_S.linear() * (p.p_S.cast<double>() / p.p_S.norm());
      EXPECT_NEAR(AnalyticRange(T_W_S.translation(), d_W, &cls), p.range_m, 1e-3);
    }
  }
  EXPECT_GT(none, 1000u);
  EXPECT_LT(none, scan.scan.points.size());
}

TEST(LidarSimTest, RangeNoiseHasTheConfiguredSigma) {
  const World room = BuildRoom();
  for (double sigma : {0.03, 0.01}) {
    LidarSimOptions options;  // default 2 mm resolution
    options.range_noise_m = sigma;
    const LidarSimulator sim = MakeSim(options);
    const Eigen::Isometry3d T_W_S = Pose(-1, 0.5, 0.4, 0.3);
    const SimLidarScan scan = sim.ScanFrom(room, T_W_S, 4, 9);
    double sum = 0, sum2 = 0;
    size_t n = 0;
    for (const LidarPoint& p : scan.scan.points) {
      ASSERT_GT(p.range_m, 0);
      // Quantised to the packet's 2 mm unit.
      EXPECT_NEAR(p.range_m / 0.002, std::round(p.range_m / 0.002), 1e-3);
      const double w = p.elevation_deg * kPi / 180, a = p.azimuth_deg * kPi / 180;
      const Eigen::Vector3d d_S(std::cos(w) * std::cos(a), -std::cos(w) * std::sin(a), std::sin(w));
      uint8_t cls = kAir;
      const double error =
          p.range_m - AnalyticRange(T_W_S.translation(), T_W_S.linear() * d_S, &cls);
      sum += error;
      sum2 += error * error;
      ++n;
    }
    const double mean = sum / n, std = std::sqrt(sum2 / n - mean * mean);
    EXPECT_NEAR(std, sigma, 0.2 * sigma) << "σ " << sigma;
    EXPECT_LT(std::abs(mean), 5 * sigma / std::sqrt(static_cast<double>(n)) + 1e-4);
  }
}

TEST(LidarSimTest, DeterministicInSeedAndScanIndexWhateverTheThreads) {
  const World room = BuildRoom();
  const RobotTrajectory robot = RoomLoop();
  const LidarSimulator sim = MakeSim({});
  const SimLidarScan a = sim.Scan(room, robot, 5, 1);
  EXPECT_TRUE(SameScan(a, sim.Scan(room, robot, 5, 1)));
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  const SimLidarScan single = sim.Scan(room, robot, 5, 1);
  cv::setNumThreads(threads);
  EXPECT_TRUE(SameScan(a, single));
  // Another seed: the same geometry, other noise.
  const SimLidarScan b = sim.Scan(room, robot, 5, 2);
  EXPECT_EQ(a.class_id, b.class_id);
  size_t differ = 0;
  for (size_t i = 0; i < a.scan.points.size(); ++i) {
    differ += a.scan.points[i].range_m != b.scan.points[i].range_m;
  }
  EXPECT_GT(differ, a.scan.points.size() * 8 / 10);
  // Another scan index from the same pose: other noise too.
  const SimLidarScan c = sim.ScanFrom(room, a.T_W_S, 5, 1), d = sim.ScanFrom(room, a.T_W_S, 6, 1);
  differ = 0;
  for (size_t i = 0; i < c.scan.points.size(); ++i) {
    differ += c.scan.points[i].range_m != d.scan.points[i].range_m;
  }
  EXPECT_GT(differ, c.scan.points.size() * 8 / 10);
}

TEST(LidarSimTest, SensorRidesAtMountHeightOnTheRobot) {
  const World room = BuildRoom();
  const RobotTrajectory robot = RoomLoop();
  LidarSimOptions options = ExactOptions();
  options.motion = LidarMotion::kNone;
  const LidarSimulator sim = MakeSim(options);
  for (uint64_t index : {0ull, 13ull, 77ull}) {
    const SimLidarScan scan = sim.Scan(room, robot, index, 1);
    const Eigen::Isometry3d T_W_B = robot.PoseAt(sim.ScanStartS(index));
    EXPECT_NEAR(scan.T_W_S.translation().z(), 0.40, 1e-12);
    Eigen::Isometry3d T_W_S = T_W_B;  // lifted by the mount height, not turned
    T_W_S.translation().z() += 0.40;
    EXPECT_LT(PoseDifference(scan.T_W_S, T_W_S), 1e-12);
    // The lowest beam meets the floor at 0.40 / tan 15° horizontally (no walls that near).
    for (size_t i = 0; i < scan.scan.points.size(); i += 16) {
      const LidarPoint& p = scan.scan.points[i];
      ASSERT_EQ(p.ring, 0);
      if (scan.class_id[i] != kFloor) continue;
      EXPECT_NEAR(p.range_m, 0.40 / std::sin(15 * kPi / 180), 1e-3);
      EXPECT_NEAR((scan.T_W_S * p.p_S.cast<double>()).z(), 0.0, 1e-3);
    }
  }
}

TEST(LidarSimTest, MotionDuringTheSweepIsThatOfTheRobot) {
  const World room = BuildRoom();
  const RobotTrajectory robot = RoomLoop(1.5);
  LidarSimOptions options = ExactOptions();
  options.motion = LidarMotion::kRaw;
  const LidarSimulator raw = MakeSim(options);
  options.motion = LidarMotion::kDeskewed;
  const LidarSimulator deskewed = MakeSim(options);
  // Scan 10 is on the first straight; scan 38 (3.8 s) on the first corner's arc, where the
  // robot turns at 3 rad/s while it sweeps.
  for (uint64_t index : {10ull, 38ull}) {
    const SimLidarScan a = raw.Scan(room, robot, index, 1);
    const SimLidarScan b = deskewed.Scan(room, robot, index, 1);
    double raw_in_scan_pose = 0, raw_deskewed = 0, deskewed_error = 0;
    for (size_t i = 0; i < a.scan.points.size(); ++i) {
      const LidarPoint &p = a.scan.points[i], &q = b.scan.points[i];
      ASSERT_GT(p.range_m, 0);
      EXPECT_EQ(p.range_m, q.range_m);
      // Raw points lie on the surfaces in the pose at their own stamp, not at the scan's start.
      const Eigen::Isometry3d T_W_S = raw.SensorPose(robot, p.stamp_ns * 1e-9);
      raw_deskewed =
          std::max(raw_deskewed, SurfaceDistance(T_W_S * p.p_S.cast<double>(), a.class_id[i]));
      raw_in_scan_pose = std::max(raw_in_scan_pose,
                                  SurfaceDistance(a.T_W_S * p.p_S.cast<double>(), a.class_id[i]));
      deskewed_error =
          std::max(deskewed_error, SurfaceDistance(b.T_W_S * q.p_S.cast<double>(), b.class_id[i]));
    }
    EXPECT_LE(raw_deskewed, 1e-3);
    EXPECT_LE(deskewed_error, 1e-3);
    EXPECT_GT(raw_in_scan_pose, 0.05);  // 1.5 m/s over a 0.1 s sweep: up to 15 cm of skew
  }
}

TEST(RobotTrajectoryTest, ContinuousAtTheSetSpeedAndClosed) {
  for (double speed : {0.8, 0.3}) {
    const RobotTrajectory robot = RoomLoop(speed);
    // Rectangle 6.5 × 5 with four 90° corners rounded at r = 0.5: each cuts 2r and adds πr/2.
    const double length = 2 * (6.5 + 5) - 4 * (2 * 0.5 - kPi * 0.5 / 2);
    EXPECT_NEAR(robot.LoopLengthM(), length, 1e-9);
    EXPECT_NEAR(robot.LoopPeriodS(), length / speed, 1e-9);
    const double dt = 0.002;
    const int steps = static_cast<int>(robot.LoopPeriodS() / dt) + 10;
    Eigen::Isometry3d previous = robot.PoseAt(0);
    double max_yaw_rate = 0, min_step = 1e9, max_step = 0, nearest_corner = 1e9;
    for (int k = 1; k <= steps; ++k) {
      const Eigen::Isometry3d pose = robot.PoseAt(k * dt);
      const double step = (pose.translation() - previous.translation()).norm();
      min_step = std::min(min_step, step);
      max_step = std::max(max_step, step);
      const Eigen::Matrix3d dR = previous.linear().transpose() * pose.linear();
      max_yaw_rate = std::max(max_yaw_rate, Eigen::AngleAxisd(dR).angle() / dt);
      // Heading along the direction of travel.
      const Eigen::Vector3d forward = pose.linear().col(0);
      const Eigen::Vector3d travel = (pose.translation() - previous.translation()).normalized();
      ASSERT_GT(forward.dot(travel), std::cos(speed / 0.5 * dt)) << k;
      EXPECT_EQ(pose.translation().z(), 0);
      EXPECT_NEAR(pose.linear().col(2).z(), 1, 1e-12);
      nearest_corner = std::min(nearest_corner,
                                (pose.translation().head<2>() - Eigen::Vector2d(3.5, 2.5)).norm());
      previous = pose;
    }
    EXPECT_NEAR(max_step / dt, speed, 1e-6 * speed);
    EXPECT_NEAR(min_step / dt, speed, 1e-4 * speed);  // chords on arcs are barely shorter
    EXPECT_NEAR(max_yaw_rate, speed / 0.5, 0.01 * speed / 0.5);  // v / r on the arcs
    EXPECT_NEAR(nearest_corner, 0.5 * (std::sqrt(2.0) - 1), 1e-3);
    // Closed: a period later (or earlier) the pose is the same.
    for (double t : {0.0, 3.3, 17.0}) {
      const Eigen::Isometry3d a = robot.PoseAt(t), b = robot.PoseAt(t + robot.LoopPeriodS()),
                              c = robot.PoseAt(t - robot.LoopPeriodS());
      EXPECT_LT(PoseDifference(a, b), 1e-9) << t;
      EXPECT_LT(PoseDifference(a, c), 1e-9) << t;
    }
    // t = 0 leaves waypoint 0's turn towards waypoint 1.
    EXPECT_TRUE(robot.PoseAt(0).translation().isApprox(Eigen::Vector3d(-2.5, -2.5, 0)));
  }
}

TEST(RobotTrajectoryTest, DeterministicAndRejectsBadPaths) {
  const RobotTrajectory a = RoomLoop(), b = RoomLoop();
  for (double t = -5; t < 40; t += 0.37) EXPECT_EQ(a.PoseAt(t).matrix(), b.PoseAt(t).matrix());
  EXPECT_FALSE(RobotTrajectory::Create({{0, 0}, {1, 0}}).ok());
  EXPECT_FALSE(RobotTrajectory::Create({{0, 0}, {1, 0}, {1, 0.001}, {0, 1}}).ok());
  EXPECT_FALSE(RobotTrajectory::Create({{0, 0}, {2, 0}, {0, 0.01}}).ok());  // reverses
  EXPECT_FALSE(RobotTrajectory::Create({{0, 0}, {2, 0}, {2, std::nan("")}}).ok());
  RobotTrajectoryOptions options;
  options.speed_mps = 0;
  EXPECT_FALSE(RobotTrajectory::Create({{0, 0}, {2, 0}, {2, 2}}, options).ok());
  // Short segments: the arcs shrink so that they never overlap; the loop stays continuous.
  Result<RobotTrajectory> small = RobotTrajectory::Create({{0, 0}, {0.4, 0}, {0.4, 0.3}, {0, 0.3}});
  ASSERT_TRUE(small.ok());
  Eigen::Vector2d previous = small->PointAt(0);
  for (double s = 0.001; s < 2 * small->LoopLengthM(); s += 0.001) {
    const Eigen::Vector2d p = small->PointAt(s);
    ASSERT_LT((p - previous).norm(), 0.0011) << s;
    previous = p;
  }
}

TEST(LidarSimStreetTest, ScansAlongTheWalkSeeBuildingsRoadAndSky) {
  const World street = BuildStreetWorld(1);
  RobotTrajectoryOptions drive;
  drive.floor_height_m = StreetLayout::kPavementHeightM;
  const double y = StreetLayout::kWalkY;
  Result<RobotTrajectory> robot =
      RobotTrajectory::Create({{-40, y}, {40, y}, {40, -y}, {-40, -y}}, drive);
  ASSERT_TRUE(robot.ok()) << robot.status().ToString();
  const LidarSimulator sim = MakeSim({});
  for (uint64_t index : {0ull, 200ull, 600ull}) {
    const SimLidarScan scan = sim.Scan(street, *robot, index, 3);
    EXPECT_NEAR(scan.T_W_S.translation().z(), StreetLayout::kPavementHeightM + 0.40, 1e-12);
    std::map<uint8_t, size_t> classes;
    size_t none = 0;
    for (size_t i = 0; i < scan.scan.points.size(); ++i) {
      const LidarPoint& p = scan.scan.points[i];
      if (p.range_m == 0) {
        ++none;
        EXPECT_EQ(scan.class_id[i], kBackground);
        continue;
      }
      ++classes[scan.class_id[i]];
      EXPECT_LE(p.range_m, 100.5);
      EXPECT_GE(p.range_m, 0.4);
    }
    EXPECT_GT(classes[kBuilding], 2000u) << index;
    EXPECT_GT(classes[kRoad] + classes[kCrossing], 200u) << index;
    EXPECT_GT(classes[kPavement], 2000u) << index;
    EXPECT_GT(none, 50u) << index;  // up along the street: sky or beyond 100 m
  }
}

}  // namespace
}  // namespace paintbrush::client::sim
