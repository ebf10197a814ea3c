// A simulated Velodyne VLP-16 on a ground robot: the robot drives a closed loop of 2D waypoints
// (RobotTrajectory) and the LiDAR, mounted above the robot's base, casts its 16 beams into a
// World (LidarSimulator). Scans come out as the same LidarPoint / LidarScan values the pcap
// decoder (client/datasets/velodyne_pcap.h) produces, with the same sensor frame, ring, laser_id,
// azimuth and timing conventions, so that later code treats real and simulated clouds alike; each
// scan also carries the sensor pose and per-point ground truth (class and object of the hit).
//
// Frames: world W (z up), robot base B (x forward, y left, z up; on the floor), sensor S (the
// decoder's: x forward at azimuth 0, y left, z up; T_B_S is a pure lift by mount_height_m).
//
// Timing, as the real sensor's: a firing sequence fires laser ids 0..15 (elevations −15, 1, −13,
// 3, … °) at 2.304 µs intervals and lasts 55.296 µs; the azimuth advances by azimuth_step_deg per
// sequence and is interpolated per laser as the decoder does. A revolution starts at azimuth 0
// and has floor(360 / step) sequences; scan i starts at floor(i · 10⁹ / rate_hz) ns. (A real
// VLP-16 couples the two: step = 360° · rate · 55.296 µs, i.e. 0.1° at 5 Hz, 0.2° at 10 Hz,
// 0.4° at 20 Hz; here the step is free but a revolution must fit in one scan period.)
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "client/sim/world.h"
#include "common/lidar_scan.h"
#include "common/status.h"

namespace paintbrush::client::sim {

// How the sensor's motion during a sweep enters a scan.
enum class LidarMotion : uint8_t {
  // Every firing from the pose at the scan's start: no motion distortion (exact, for tests).
  kNone,
  // Every firing from the sensor's pose at its own stamp, points in the sensor frame at that
  // time: p_S = r·(cos ω cos α, −cos ω sin α, sin ω), exactly as a real sensor reports them.
  // Read in T_W_S (the scan start pose) the cloud is motion-distorted, as real clouds are;
  // LidarSimulator::SensorPose at the point's stamp undoes it (to nanometres: within a 55 µs
  // firing sequence the pose is interpolated between the sequence's ends).
  kRaw,
  // As kRaw, but points re-expressed in S at the scan's start (perfectly deskewed); range_m,
  // azimuth_deg and elevation_deg stay the measured ones, so p_S ≠ r·dir(α, ω) there.
  kDeskewed,
};

struct LidarSimOptions {
  // Azimuth advance per firing sequence, degrees; [0.1, 0.4] as the real sensor's 5–20 Hz.
  double azimuth_step_deg = 0.2;
  // Scans per second; one revolution (floor(360/step) · 55.296 µs) must fit in 1/rate_hz.
  double rate_hz = 10;
  // σ of the Gaussian range noise, metres (the VLP-16 spec says ±3 cm typical); ≥ 0.
  double range_noise_m = 0.03;
  // Returns beyond max_range_m, or nearer than min_range_m (the beam still stops at the near
  // surface), are no-returns. The VLP-16's spec: 100 m; it reports nothing within ~0.5 m.
  double max_range_m = 100;
  double min_range_m = 0.5;
  // Ranges are rounded to this resolution after the noise (the packet's 2 mm unit); 0: none.
  double range_resolution_m = 0.002;
  // Height of the sensor frame's origin above the robot base (the floor).
  double mount_height_m = 0.40;
  LidarMotion motion = LidarMotion::kRaw;

  // INVALID_ARGUMENT naming the field for values out of range or a revolution longer than
  // the scan period.
  Status Validate() const;
};

struct RobotTrajectoryOptions {
  double speed_mps = 0.8;      // constant speed along the path, > 0
  double turn_radius_m = 0.5;  // corners are rounded by circular arcs of this radius (or
                               // smaller where the segments are too short), > 0
  double floor_height_m = 0;   // z of the base frame (the floor the robot drives on)
};

// A robot driving a closed loop at constant speed: the waypoint polygon with its corners rounded
// by circular arcs tangent to both segments, so position and heading are continuous (yaw rate
// speed / radius on arcs, 0 on straights). t = 0 is where the path leaves the turn at
// waypoint 0 towards waypoint 1; times wrap with the loop period. Immutable after Create:
// thread safe.
class RobotTrajectory {
 public:
  // INVALID_ARGUMENT for fewer than 3 waypoints, non-finite ones, consecutive waypoints closer
  // than 1 cm, a turn sharper than 175° (a reversal, which has no rounded corner), or bad options.
  static Result<RobotTrajectory> Create(std::vector<Eigen::Vector2d> waypoints,
                                        const RobotTrajectoryOptions& options = {});

  // T_W_B at time t_s (any real value): base on the floor, x along the direction of travel.
  Eigen::Isometry3d PoseAt(double t_s) const;
  // Position (x, y) and heading (radians about z, 0 = +x) at arc length s (wraps).
  Eigen::Vector2d PointAt(double s_m, double* heading = nullptr) const;
  double LoopLengthM() const { return length_m_; }
  double LoopPeriodS() const { return length_m_ / options_.speed_mps; }
  const RobotTrajectoryOptions& options() const { return options_; }

 private:
  // A straight (radius 0) or a circular arc starting at `start` with heading `heading0` and
  // turning by `turn` radians (left positive) over `length` metres.
  struct Piece {
    double s0 = 0, length = 0;
    Eigen::Vector2d start = Eigen::Vector2d::Zero();
    double heading0 = 0, turn = 0, radius = 0;
  };
  RobotTrajectory() = default;

  RobotTrajectoryOptions options_;
  std::vector<Piece> pieces_;
  double length_m_ = 0;
};

// One simulated revolution with ground truth. Plain value type.
struct SimLidarScan {
  // All floor(360/step) · 16 firings in firing order, no-returns included (range 0, p_S = 0).
  // Single (strongest) return: last_return is false. intensity: calibrated-reflectivity style
  // 0..100, the material's base-colour luminance times the cosine of the incidence angle.
  LidarScan scan;
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();  // sensor pose at scan.stamp_ns
  uint64_t scan_index = 0;
  // Per point (parallel to scan.points): class id of the primitive hit (the world's background
  // class for a no-return) and its object id (0: none, or not an object).
  std::vector<uint8_t> class_id;
  std::vector<uint16_t> object_id;
};

// The VLP-16 model. Immutable after Create: every method is const and thread safe. Scan() runs
// on the client's thread pool (ParallelFor, sized by cv::setNumThreads); every point is computed on
// its own from (seed, scan index, point index), so results do not depend on the number of threads.
class LidarSimulator {
 public:
  // INVALID_ARGUMENT for invalid options.
  static Result<LidarSimulator> Create(const LidarSimOptions& options = {});

  // Revolution `scan_index` of the sensor on the robot at its time ScanStartS(scan_index).
  // Noise is a function of (seed, scan_index) only.
  SimLidarScan Scan(const World& world, const RobotTrajectory& robot, uint64_t scan_index,
                    uint32_t seed) const;
  // One revolution from a fixed sensor pose (the sensor does not move; `motion` is ignored),
  // stamped as scan `scan_index`.
  SimLidarScan ScanFrom(const World& world, const Eigen::Isometry3d& T_W_S, uint64_t scan_index,
                        uint32_t seed) const;

  // T_W_S of the sensor on the robot at time t_s (T_W_B(t) · T_B_S).
  Eigen::Isometry3d SensorPose(const RobotTrajectory& robot, double t_s) const;
  // Exact, strictly increasing scan stamps: floor(i · 10⁹ / rate_hz); ScanStartS = that in s.
  int64_t ScanStampNs(uint64_t scan_index) const;
  double ScanStartS(uint64_t scan_index) const { return ScanStampNs(scan_index) * 1e-9; }
  // Offset of firing (sequence, laser id) from the scan's start: sequence · 55296 + laser · 2304.
  static int64_t FiringOffsetNs(int sequence, int laser_id);

  int sequences_per_scan() const { return sequences_; }
  size_t points_per_scan() const { return static_cast<size_t>(sequences_) * Vlp16::kLasers; }
  const LidarSimOptions& options() const { return options_; }

 private:
  LidarSimulator() = default;
  // The scan from the moving sensor on `robot` (motion ≠ kNone) or, when `robot` is null or
  // motion is kNone, from the fixed pose T_W_S.
  SimLidarScan Simulate(const World& world, const RobotTrajectory* robot,
                        const Eigen::Isometry3d& T_W_S, uint64_t scan_index, uint32_t seed) const;

  LidarSimOptions options_;
  int sequences_ = 0;
  // Per firing (sequence · 16 + laser id): unit direction in S and azimuth in degrees.
  std::vector<Eigen::Vector3d> directions_S_;
  std::vector<float> azimuths_deg_;
};

}  // namespace paintbrush::client::sim
