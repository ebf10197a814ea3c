#include "client/sim/street_walk.h"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "client/sim/seeded_random.h"
#include "client/sim/street_world.h"

namespace paintbrush::client::sim {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kHalfX = StreetLayout::kCrossingX;  // the loop turns over the crossings
constexpr double kHalfY = StreetLayout::kWalkY;
constexpr double kCornerR = 2.0;
constexpr double kStraightX = 2 * (kHalfX - kCornerR);
constexpr double kStraightY = 2 * (kHalfY - kCornerR);
constexpr double kArc = 0.5 * kPi * kCornerR;
constexpr double kSpeedWobble = 0.09;  // m/s
constexpr double kSpeedOmega = 0.21;   // rad/s
constexpr double kStepHz = 1.9;        // head bobs once per step

}  // namespace

StreetWalk::StreetWalk(uint32_t seed) {
  SeededRandom random(seed, /*stream=*/21);
  s0_ = random.Uniform(0.15, 0.45) * kStraightX;  // start on the north pavement, walking +x
  for (double& p : phase_) p = random.Uniform(0, 2 * kPi);
}

double StreetWalk::LoopLengthM() const { return 2 * kStraightX + 2 * kStraightY + 4 * kArc; }

double StreetWalk::DistanceAt(double t_s) const {
  return s0_ + kMeanSpeedMps * t_s -
         kSpeedWobble / kSpeedOmega *
             (std::cos(kSpeedOmega * t_s + phase_[0]) - std::cos(phase_[0]));
}

Eigen::Vector2d StreetWalk::PathPoint(double s, double* heading) const {
  const double length = LoopLengthM();
  s = std::fmod(s, length);
  if (s < 0) s += length;
  // Straight, arc, straight, arc, ... clockwise seen from above, from (−X + R, Y) heading +x.
  struct Straight {
    Eigen::Vector2d start;
    double heading, length;
  };
  const Straight straights[4] = {
      {{-kHalfX + kCornerR, kHalfY}, 0.0, kStraightX},
      {{kHalfX, kHalfY - kCornerR}, -0.5 * kPi, kStraightY},
      {{kHalfX - kCornerR, -kHalfY}, kPi, kStraightX},
      {{-kHalfX, -kHalfY + kCornerR}, 0.5 * kPi, kStraightY},
  };
  for (const Straight& straight : straights) {
    const Eigen::Vector2d dir(std::cos(straight.heading), std::sin(straight.heading));
    if (s < straight.length) {
      *heading = straight.heading;
      return straight.start + s * dir;
    }
    s -= straight.length;
    if (s < kArc) {  // turn right by 90° about the centre to the right of the path
      const Eigen::Vector2d end = straight.start + straight.length * dir;
      const Eigen::Vector2d right(dir.y(), -dir.x());
      const Eigen::Vector2d centre = end + kCornerR * right;
      const double phi = std::atan2(-right.y(), -right.x()) - s / kCornerR;
      *heading = straight.heading - s / kCornerR;
      return centre + kCornerR * Eigen::Vector2d(std::cos(phi), std::sin(phi));
    }
    s -= kArc;
  }
  *heading = 0.0;
  return straights[0].start;
}

double StreetWalk::GroundHeight(double y) {
  const double f =
      std::clamp((std::abs(y) - (StreetLayout::kRoadHalfWidthM - 0.1)) / 0.4, 0.0, 1.0);
  return StreetLayout::kPavementHeightM * f * f * (3 - 2 * f);
}

Eigen::Vector3d StreetWalk::FeetAt(double t_s, double* heading) const {
  double h = 0;
  const Eigen::Vector2d p = PathPoint(DistanceAt(t_s), &h);
  if (heading) *heading = h;
  return {p.x(), p.y(), GroundHeight(p.y())};
}

Eigen::Isometry3d StreetWalk::PoseAt(double t_s) const {
  double heading = 0;
  const Eigen::Vector3d feet = FeetAt(t_s, &heading);
  const double step = 2 * kPi * kStepHz * t_s;
  const Eigen::Vector2d forward(std::cos(heading), std::sin(heading));
  const Eigen::Vector2d left(-forward.y(), forward.x());
  const double sway = 0.02 * std::sin(0.5 * step + phase_[1]);
  const double bob = 0.018 * std::sin(step + phase_[2]);
  Eigen::Vector3d head = feet + Eigen::Vector3d(0, 0, kEyeHeightM + bob);
  head.head<2>() += sway * left;

  // Looking around: yaw sweeps ±40° over the facades and the road, pitch mostly a little down.
  const double yaw =
      heading + 0.5 * std::sin(0.31 * t_s + phase_[3]) + 0.2 * std::sin(0.83 * t_s + phase_[4]);
  const double pitch = -0.14 + 0.09 * std::sin(0.47 * t_s + phase_[5]) +
                       0.025 * std::sin(1.7 * t_s + phase_[6]);  // positive looks up
  const double roll = 0.03 * std::sin(1.1 * t_s + phase_[7]);
  // Body frame: x forward, y left, z up; camera axes in it: x = −y_b, y = −z_b, z = x_b.
  const Eigen::Matrix3d R_W_B = (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                                 Eigen::AngleAxisd(-pitch, Eigen::Vector3d::UnitY()) *
                                 Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX()))
                                    .toRotationMatrix();
  Eigen::Matrix3d R_B_H;
  R_B_H << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  Eigen::Isometry3d T_W_H = Eigen::Isometry3d::Identity();
  T_W_H.linear() = R_W_B * R_B_H;
  T_W_H.translation() = head;
  return T_W_H;
}

}  // namespace paintbrush::client::sim
