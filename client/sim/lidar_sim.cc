#include "client/sim/lidar_sim.h"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <opencv2/core.hpp>
#include <string>

#include "common/parallel.h"

namespace paintbrush::client::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kDegToRad = kPi / 180.0;
constexpr int64_t kLaserPeriodNs = 2304;      // Vlp16::kLaserPeriodUs
constexpr int64_t kSequencePeriodNs = 55296;  // Vlp16::kSequencePeriodUs
constexpr double kMaxTurnRad = 175.0 * kDegToRad;

Status Invalid(const std::string& message) { return Status(StatusCode::kInvalidArgument, message); }

// Angle in (−π, π].
double WrapAngle(double a) {
  a = std::remainder(a, 2 * kPi);
  return a <= -kPi ? a + 2 * kPi : a;
}

// SplitMix64's finaliser: a counter-based generator, so every point draws its own numbers
// whatever thread computes it.
uint64_t Mix(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// One standard normal from 64 random bits (Box–Muller on two 32-bit uniforms).
double Gaussian(uint64_t bits) {
  const double u1 = (static_cast<double>(bits >> 32) + 0.5) * 0x1.0p-32;  // (0, 1)
  const double u2 = static_cast<double>(bits & 0xFFFFFFFFull) * 0x1.0p-32;
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * kPi * u2);
}

// Diffuse reflectivity 0..1 of a material: the luminance of its base colour.
double Reflectivity(const Material& m) {
  return (0.114 * m.base_bgr[0] + 0.587 * m.base_bgr[1] + 0.299 * m.base_bgr[2]) / 255.0;
}

}  // namespace

Status LidarSimOptions::Validate() const {
  const auto name = [](const char* field, double value) {
    return std::string("lidar simulation: ") + field + " = " + std::to_string(value);
  };
  if (!(azimuth_step_deg >= 0.1 && azimuth_step_deg <= 0.4)) {
    return Invalid(name("azimuth_step_deg", azimuth_step_deg) + " is outside [0.1, 0.4]");
  }
  if (!(rate_hz > 0 && rate_hz <= 1000)) {
    return Invalid(name("rate_hz", rate_hz) + " is outside (0, 1000]");
  }
  const int sequences = static_cast<int>(std::floor(360.0 / azimuth_step_deg + 1e-9));
  const double revolution_s = sequences * kSequencePeriodNs * 1e-9;
  if (revolution_s > 1.0 / rate_hz * (1 + 1e-9)) {
    return Invalid(name("rate_hz", rate_hz) + ": a revolution at " +
                   std::to_string(azimuth_step_deg) + "° per firing sequence lasts " +
                   std::to_string(revolution_s * 1e3) + " ms, longer than the scan period; use " +
                   "rate_hz ≤ " + std::to_string(1.0 / revolution_s) +
                   " (a real VLP-16 runs 0.1° at 5 Hz, 0.2° at 10 Hz, 0.4° at 20 Hz)");
  }
  if (!(range_noise_m >= 0 && range_noise_m <= 10)) {
    return Invalid(name("range_noise_m", range_noise_m) + " is outside [0, 10]");
  }
  if (!(min_range_m >= 0 && std::isfinite(min_range_m))) {
    return Invalid(name("min_range_m", min_range_m) + " must be ≥ 0");
  }
  if (!(max_range_m > min_range_m && max_range_m <= 1e4)) {
    return Invalid(name("max_range_m", max_range_m) + " must be in (min_range_m, 10000]");
  }
  if (!(range_resolution_m >= 0 && range_resolution_m <= 1)) {
    return Invalid(name("range_resolution_m", range_resolution_m) + " is outside [0, 1]");
  }
  if (!(std::abs(mount_height_m) <= 100)) {
    return Invalid(name("mount_height_m", mount_height_m) + " is outside [−100, 100]");
  }
  if (motion != LidarMotion::kNone && motion != LidarMotion::kRaw &&
      motion != LidarMotion::kDeskewed) {
    return Invalid("lidar simulation: unknown motion mode");
  }
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// RobotTrajectory

Result<RobotTrajectory> RobotTrajectory::Create(std::vector<Eigen::Vector2d> waypoints,
                                                const RobotTrajectoryOptions& options) {
  if (!(options.speed_mps > 0 && std::isfinite(options.speed_mps))) {
    return Invalid("robot trajectory: speed_mps = " + std::to_string(options.speed_mps) +
                   " must be positive");
  }
  if (!(options.turn_radius_m > 0 && std::isfinite(options.turn_radius_m))) {
    return Invalid("robot trajectory: turn_radius_m = " + std::to_string(options.turn_radius_m) +
                   " must be positive");
  }
  if (!std::isfinite(options.floor_height_m)) {
    return Invalid("robot trajectory: floor_height_m must be finite");
  }
  const size_t n = waypoints.size();
  if (n < 3) {
    return Invalid("robot trajectory: a closed loop needs at least 3 waypoints, got " +
                   std::to_string(n));
  }
  std::vector<double> length(n), heading(n);
  for (size_t i = 0; i < n; ++i) {
    if (!waypoints[i].allFinite()) {
      return Invalid("robot trajectory: waypoint " + std::to_string(i) + " is not finite");
    }
    const Eigen::Vector2d d = waypoints[(i + 1) % n] - waypoints[i];
    length[i] = d.norm();
    if (length[i] < 0.01) {
      return Invalid("robot trajectory: waypoints " + std::to_string(i) + " and " +
                     std::to_string((i + 1) % n) + " are less than 1 cm apart");
    }
    heading[i] = std::atan2(d.y(), d.x());
  }
  // Corner i (at waypoint i, from segment i − 1 to segment i): turn angle, cut-back distance
  // along both segments and arc radius. Cuts take at most half a segment so arcs never overlap.
  std::vector<double> turn(n), cut(n), radius(n);
  for (size_t i = 0; i < n; ++i) {
    const size_t in = (i + n - 1) % n;
    turn[i] = WrapAngle(heading[i] - heading[in]);
    if (std::abs(turn[i]) > kMaxTurnRad) {
      return Invalid("robot trajectory: the path reverses at waypoint " + std::to_string(i) +
                     " (turn of " + std::to_string(std::abs(turn[i]) / kDegToRad) +
                     "°, at most 175°)");
    }
    const double half_tan = std::tan(0.5 * std::abs(turn[i]));
    if (half_tan < 1e-12) {
      cut[i] = radius[i] = 0;
      continue;
    }
    cut[i] = std::min(options.turn_radius_m * half_tan, 0.5 * std::min(length[in], length[i]));
    radius[i] = cut[i] / half_tan;
  }

  RobotTrajectory trajectory;
  trajectory.options_ = options;
  double s = 0;
  const auto add = [&](Piece piece) {
    piece.s0 = s;
    s += piece.length;
    trajectory.pieces_.push_back(piece);
  };
  for (size_t i = 0; i < n; ++i) {
    const size_t next = (i + 1) % n;
    const Eigen::Vector2d u(std::cos(heading[i]), std::sin(heading[i]));
    Piece straight;
    straight.start = waypoints[i] + cut[i] * u;
    straight.heading0 = heading[i];
    straight.length = std::max(0.0, length[i] - cut[i] - cut[next]);
    add(straight);
    if (radius[next] > 0) {
      Piece arc;
      arc.start = waypoints[next] - cut[next] * u;
      arc.heading0 = heading[i];
      arc.turn = turn[next];
      arc.radius = radius[next];
      arc.length = radius[next] * std::abs(turn[next]);
      add(arc);
    }
  }
  trajectory.length_m_ = s;
  return trajectory;
}

Eigen::Vector2d RobotTrajectory::PointAt(double s_m, double* heading) const {
  double s = std::fmod(s_m, length_m_);
  if (s < 0) s += length_m_;
  // The last piece starting at or before s.
  auto it = std::upper_bound(pieces_.begin(), pieces_.end(), s,
                             [](double value, const Piece& p) { return value < p.s0; });
  const Piece& p = *(it == pieces_.begin() ? it : it - 1);
  const double sigma = std::clamp(s - p.s0, 0.0, p.length);
  if (p.radius == 0) {
    if (heading) *heading = p.heading0;
    return p.start + sigma * Eigen::Vector2d(std::cos(p.heading0), std::sin(p.heading0));
  }
  const double k = p.turn > 0 ? 1.0 : -1.0;
  const double h = p.heading0 + k * sigma / p.radius;
  if (heading) *heading = WrapAngle(h);
  return p.start + k * p.radius *
                       Eigen::Vector2d(std::sin(h) - std::sin(p.heading0),
                                       std::cos(p.heading0) - std::cos(h));
}

Eigen::Isometry3d RobotTrajectory::PoseAt(double t_s) const {
  double yaw = 0;
  const Eigen::Vector2d xy = PointAt(options_.speed_mps * t_s, &yaw);
  Eigen::Isometry3d T_W_B = Eigen::Isometry3d::Identity();
  T_W_B.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_W_B.translation() = Eigen::Vector3d(xy.x(), xy.y(), options_.floor_height_m);
  return T_W_B;
}

// ---------------------------------------------------------------------------------------------
// LidarSimulator

Result<LidarSimulator> LidarSimulator::Create(const LidarSimOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  LidarSimulator sim;
  sim.options_ = options;
  sim.sequences_ = static_cast<int>(std::floor(360.0 / options.azimuth_step_deg + 1e-9));
  const size_t points = sim.points_per_scan();
  sim.directions_S_.resize(points);
  sim.azimuths_deg_.resize(points);
  for (int k = 0; k < sim.sequences_; ++k) {
    for (int j = 0; j < Vlp16::kLasers; ++j) {
      // The decoder's interpolation: the sequence's azimuth advanced by the laser's share of the
      // sequence period.
      const double azimuth = options.azimuth_step_deg *
                             (k + static_cast<double>(j * kLaserPeriodNs) / kSequencePeriodNs);
      const double alpha = azimuth * kDegToRad;
      const double omega = Vlp16::kElevationDeg[j] * kDegToRad;
      const size_t i = static_cast<size_t>(k) * Vlp16::kLasers + j;
      sim.directions_S_[i] = Eigen::Vector3d(std::cos(omega) * std::cos(alpha),
                                             -std::cos(omega) * std::sin(alpha), std::sin(omega));
      sim.azimuths_deg_[i] = static_cast<float>(azimuth);
    }
  }
  return sim;
}

int64_t LidarSimulator::ScanStampNs(uint64_t scan_index) const {
  return static_cast<int64_t>(static_cast<long double>(scan_index) * 1e9L /
                              static_cast<long double>(options_.rate_hz));
}

int64_t LidarSimulator::FiringOffsetNs(int sequence, int laser_id) {
  return sequence * kSequencePeriodNs + laser_id * kLaserPeriodNs;
}

Eigen::Isometry3d LidarSimulator::SensorPose(const RobotTrajectory& robot, double t_s) const {
  Eigen::Isometry3d T_W_S = robot.PoseAt(t_s);
  T_W_S.translation() += T_W_S.linear() * Eigen::Vector3d(0, 0, options_.mount_height_m);
  return T_W_S;
}

SimLidarScan LidarSimulator::Scan(const World& world, const RobotTrajectory& robot,
                                  uint64_t scan_index, uint32_t seed) const {
  return Simulate(world, &robot, SensorPose(robot, ScanStartS(scan_index)), scan_index, seed);
}

SimLidarScan LidarSimulator::ScanFrom(const World& world, const Eigen::Isometry3d& T_W_S,
                                      uint64_t scan_index, uint32_t seed) const {
  return Simulate(world, nullptr, T_W_S, scan_index, seed);
}

SimLidarScan LidarSimulator::Simulate(const World& world, const RobotTrajectory* robot,
                                      const Eigen::Isometry3d& T_W_S0, uint64_t scan_index,
                                      uint32_t seed) const {
  const size_t points = points_per_scan();
  const bool moving = robot != nullptr && options_.motion != LidarMotion::kNone;
  const bool deskew = moving && options_.motion == LidarMotion::kDeskewed;
  const int64_t stamp0 = ScanStampNs(scan_index);
  const Eigen::Isometry3d T_S0_W = T_W_S0.inverse();
  const uint64_t noise_key = Mix(Mix(seed * 0x9E3779B97F4A7C15ull + 0x5851F42D4C957F2Dull) ^
                                 (scan_index * 0xD1B54A32D192ED03ull));
  const double sigma = options_.range_noise_m, resolution = options_.range_resolution_m;
  const double min_range = options_.min_range_m, max_range = options_.max_range_m;
  const std::vector<Primitive>& primitives = world.primitives();
  const std::vector<Material>& materials = world.materials();

  SimLidarScan out;
  out.T_W_S = T_W_S0;
  out.scan_index = scan_index;
  out.scan.points.resize(points);
  out.class_id.resize(points);
  out.object_id.resize(points);
  out.scan.stamp_ns = stamp0;
  out.scan.end_stamp_ns = stamp0 + FiringOffsetNs(sequences_ - 1, Vlp16::kLasers - 1);
  // As the decoder counts them: 24 firing sequences (12 blocks of 2) per data packet.
  out.scan.packets = static_cast<uint32_t>((sequences_ + 23) / 24);

  // Moving: the sensor poses at the starts of sequence k and k + 1 (the trajectory's yaw-only
  // motion); each firing interpolates between them (linear in translation and yaw, which is
  // exact to nanometres over 55 µs on the trajectory's lines and arcs) instead of evaluating the
  // trajectory 16 times per sequence, which cost ~40 % of a scan.
  const auto sequence_pose = [&](int k) {
    return SensorPose(*robot, (stamp0 + FiringOffsetNs(k, 0)) * 1e-9);
  };
  const auto simulate_sequences = [&](const cv::Range& range) {
    Eigen::Isometry3d next = moving ? sequence_pose(range.start) : T_W_S0;
    for (int k = range.start; k < range.end; ++k) {
      const Eigen::Isometry3d start = next;
      double yaw_step = 0;  // over the sequence
      if (moving) {
        next = sequence_pose(k + 1);
        const Eigen::Matrix3d dR = start.linear().transpose() * next.linear();
        yaw_step = std::atan2(dR(1, 0), dR(0, 0));
      }
      const Eigen::Vector3d move = next.translation() - start.translation();
      for (int j = 0; j < Vlp16::kLasers; ++j) {
        const size_t i = static_cast<size_t>(k) * Vlp16::kLasers + j;
        const int64_t offset_ns = FiringOffsetNs(k, j);
        const Eigen::Vector3d& d_S = directions_S_[i];
        Eigen::Vector3d o_W = start.translation(), d_W;
        if (moving && j > 0) {
          const double f = static_cast<double>(j * kLaserPeriodNs) / kSequencePeriodNs;
          o_W += f * move;
          const double c = std::cos(f * yaw_step), s = std::sin(f * yaw_step);
          d_W = start.linear() *
                Eigen::Vector3d(c * d_S.x() - s * d_S.y(), s * d_S.x() + c * d_S.y(), d_S.z());
        } else {
          d_W = start.linear() * d_S;
        }
        LidarPoint& point = out.scan.points[i];
        point.azimuth_deg = azimuths_deg_[i];
        point.elevation_deg = Vlp16::kElevationDeg[j];
        point.ring = Vlp16::kRing[j];
        point.laser_id = static_cast<uint8_t>(j);
        point.stamp_ns = stamp0 + offset_ns;
        const RayHit hit = world.Cast(o_W, d_W, 1e-9, max_range);
        if (!hit.hit() || hit.t < min_range) {  // sky, beyond max range or too near: no return
          out.class_id[i] = world.background_class();
          out.object_id[i] = 0;
          continue;
        }
        const Primitive& prim = primitives[hit.primitive];
        double r = hit.t;
        if (sigma > 0) r += sigma * Gaussian(Mix(noise_key + i * 0x9E3779B97F4A7C15ull));
        if (resolution > 0) r = std::round(r / resolution) * resolution;
        r = std::max(r, resolution > 0 ? resolution : 1e-6);  // stays a return
        point.range_m = static_cast<float>(r);
        const Eigen::Vector3d p_S =
            deskew ? Eigen::Vector3d(T_S0_W * (o_W + r * d_W)) : Eigen::Vector3d(r * d_S);
        point.p_S = p_S.cast<float>();
        // Calibrated-reflectivity style: diffuse surfaces 0..100, Lambertian in the incidence.
        const double cos_incidence = std::abs((prim.R_W_P * hit.normal_P).dot(d_W));
        point.intensity = static_cast<float>(std::round(std::clamp(
            100.0 * Reflectivity(materials[prim.material]) * cos_incidence, 1.0, 100.0)));
        out.class_id[i] = prim.class_id;
        out.object_id[i] = prim.object_id;
      }
    }
  };
  // ~64 stripes: enough to balance two to a few dozen threads; each sequence is independent.
  ParallelFor(cv::Range(0, sequences_), simulate_sequences, 64);
  return out;
}

}  // namespace paintbrush::client::sim
