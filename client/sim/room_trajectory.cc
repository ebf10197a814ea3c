#include "client/sim/room_trajectory.h"

#include <cmath>
#include <numbers>

#include "client/sim/seeded_random.h"

namespace paintbrush::client {
namespace {

constexpr double kTwoPi = 2.0 * std::numbers::pi;

// Path: ellipse semi-axes (m), radial wobble (fraction, lobes per loop), loop rate (rad/s).
// With these numbers the speed stays in 0.53–0.93 m/s and the walls are ≥ 1.3 m away.
constexpr double kSemiAxisX = 2.5;
constexpr double kSemiAxisY = 1.6;
constexpr double kWobble = 0.04;
constexpr int kWobbleLobes = 3;
constexpr double kLoopRate = 0.35;
// Head height and its slow bob (m).
constexpr double kHeadHeight = 1.45;
constexpr double kBob = 0.04;

// Head motion: the camera looks at a point drifting around the room centre at table height, plus
// a sweep of the yaw (so the view passes over the objects along the walls), pitch and roll wobble.
constexpr double kTargetHeight = 0.6;
constexpr double kYawSweep[2] = {0.52, 0.17};  // rad (30° + 10°)
constexpr double kYawSweepHz[2] = {0.05, 0.17};
constexpr double kPitchWobble = 0.10;  // rad (6°)
constexpr double kPitchWobbleHz = 0.11;
constexpr double kRollWobble = 0.05;  // rad (3°)
constexpr double kRollWobbleHz = 0.13;

// Camera rotation (columns: right, down, forward in world) looking along yaw/pitch, rolled about
// the optical axis. World z is up.
Eigen::Matrix3d LookRotation(double yaw, double pitch, double roll) {
  const Eigen::Vector3d forward(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw),
                                std::sin(pitch));
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Eigen::Matrix3d R_W_C;
  R_W_C << right, down, forward;
  return R_W_C * Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

}  // namespace

RoomTrajectory::RoomTrajectory(uint32_t seed) : seed_(seed) {
  SeededRandom random(seed, /*stream=*/1);
  phi0_ = random.Uniform(0, kTwoPi);
  direction_ = random.Uniform01() < 0.5 ? 1.0 : -1.0;
  wobble_phase_ = random.Uniform(0, kTwoPi);
  bob_phase_ = random.Uniform(0, kTwoPi);
  for (double& p : target_phase_) p = random.Uniform(0, kTwoPi);
  for (double& p : yaw_phase_) p = random.Uniform(0, kTwoPi);
  pitch_phase_ = random.Uniform(0, kTwoPi);
  roll_phase_ = random.Uniform(0, kTwoPi);
}

double RoomTrajectory::PhiAt(double t_s) const { return phi0_ + direction_ * kLoopRate * t_s; }

Eigen::Vector3d RoomTrajectory::PathPoint(double phi) const {
  const double scale = 1.0 + kWobble * std::sin(kWobbleLobes * phi + wobble_phase_);
  return {kSemiAxisX * scale * std::cos(phi), kSemiAxisY * scale * std::sin(phi),
          kHeadHeight + kBob * std::sin(2.0 * phi + bob_phase_)};
}

Eigen::Vector3d RoomTrajectory::PositionAt(double t_s) const { return PathPoint(PhiAt(t_s)); }

Eigen::Isometry3d RoomTrajectory::PoseAt(double t_s) const {
  const Eigen::Vector3d position = PositionAt(t_s);
  const Eigen::Vector3d target(0.6 * std::sin(0.21 * t_s + target_phase_[0]),
                               0.3 * std::sin(0.17 * t_s + target_phase_[1]), kTargetHeight);
  const Eigen::Vector3d to_target = target - position;
  double yaw = std::atan2(to_target.y(), to_target.x());
  for (int i = 0; i < 2; ++i)
    yaw += kYawSweep[i] * std::sin(kTwoPi * kYawSweepHz[i] * t_s + yaw_phase_[i]);
  const double pitch = std::atan2(to_target.z(), to_target.head<2>().norm()) +
                       kPitchWobble * std::sin(kTwoPi * kPitchWobbleHz * t_s + pitch_phase_);
  const double roll = kRollWobble * std::sin(kTwoPi * kRollWobbleHz * t_s + roll_phase_);

  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() = LookRotation(yaw, pitch, roll);
  T_W_C.translation() = position;
  return T_W_C;
}

Eigen::Isometry3d RoomTrajectory::HeldOutPose(int64_t i, double rate_hz) const {
  const Eigen::Isometry3d base = PoseAt((static_cast<double>(i) + 0.5) / rate_hz);
  SeededRandom random(seed_ ^ static_cast<uint64_t>(i) * 0x2545F4914F6CDD1Dull, /*stream=*/2);
  // Offset inside a cube of half side max/√3 (so its length ≤ max), in the camera frame.
  Eigen::Vector3d offset_C;
  for (int k = 0; k < 3; ++k)
    offset_C[k] = random.Uniform(-1, 1) * kHeldOutMaxOffsetM / std::sqrt(3.0);
  Eigen::Vector3d axis(random.Uniform(-1, 1), random.Uniform(-1, 1), random.Uniform(-1, 1));
  if (axis.norm() < 1e-3) axis = Eigen::Vector3d::UnitY();
  const double angle = random.Uniform(-1, 1) * kHeldOutMaxAngleRad;
  Eigen::Isometry3d delta = Eigen::Isometry3d::Identity();
  delta.linear() = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  delta.translation() = offset_C;
  return base * delta;
}

double RoomTrajectory::LoopPeriodS() const { return kTwoPi / kLoopRate; }

std::vector<Eigen::Vector3d> RoomTrajectory::SamplePath(int count) const {
  std::vector<Eigen::Vector3d> points;
  points.reserve(count);
  for (int j = 0; j < count; ++j) points.push_back(PathPoint(kTwoPi * j / count));
  return points;
}

}  // namespace paintbrush::client
