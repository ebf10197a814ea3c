#include "client/sim/laser_script.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <limits>
#include <numbers>
#include <utility>

namespace paintbrush::client::sim {
namespace {

// Classes painted in turn (street ids; other worlds fall back to the nearest object in view).
constexpr uint8_t kPreferred[] = {4 /*tree*/, 8 /*car*/, 1 /*building*/, 5 /*bin*/, 7 /*bus stop*/};

double Triangle(double x) {  // period 1, range [−1, 1]
  const double f = x - std::floor(x);
  return f < 0.5 ? 4 * f - 1 : 3 - 4 * f;
}

}  // namespace

LaserScript::LaserScript(const World* world, const StereoRig* rig, PoseFunction rig_pose)
    : world_(world), rig_(rig), rig_pose_(std::move(rig_pose)) {}

LaserStroke LaserScript::Stroke(int index) const {
  LaserStroke stroke;
  stroke.index = index;
  stroke.start_s = index * kPeriodS;
  stroke.end_s = stroke.start_s + kStrokeS;
  const Eigen::Isometry3d T_W_H = rig_pose_(stroke.start_s);
  const Eigen::Vector3d origin = rig_->PointerOrigin(T_W_H);
  const Eigen::Vector3d axis = T_W_H.linear().col(2);
  const uint8_t preferred = kPreferred[index % std::size(kPreferred)];
  double best_score = std::numeric_limits<double>::infinity();
  for (const WorldObject& object : world_->objects()) {
    if (object.aim_radius_m < 0.1) continue;  // too thin to paint (lamp posts)
    const Eigen::Vector3d to = object.aim_W - origin;
    const double range = to.norm();
    if (range < 1.5 || range > kMaxRangeM) continue;
    const double angle = std::acos(std::clamp(to.dot(axis) / range, -1.0, 1.0));
    if (angle > kMaxAngleRad) continue;
    // Seen: the beam towards the aim point hits the object itself.
    const RayHit hit = world_->Cast(origin, to / range, 1e-6);
    if (!hit.hit() || world_->primitives()[hit.primitive].object_id != object.id) continue;
    const double score = angle + (object.class_id == preferred ? 0.0 : 1.0);
    if (score < best_score) {
      best_score = score;
      stroke.target_object = object.id;
      stroke.aim_W = object.aim_W;
      stroke.radius_m = object.aim_radius_m;
    }
  }
  if (stroke.target_object == 0) {
    // The ground ahead, seen a little below the centre of the view (where the helper looks):
    // along the optical axis lowered by kGroundDipRad, 2.5 to 12 m away.
    Eigen::Vector3d ahead = axis;
    ahead.z() = 0;
    if (ahead.norm() < 1e-6) ahead = Eigen::Vector3d::UnitX();
    ahead.normalize();
    const double depression = std::asin(std::clamp(-axis.z(), -1.0, 1.0)) + kGroundDipRad;
    const double height = std::max(origin.z() - 0.1, 0.5);
    const double distance =
        depression > 0 ? std::clamp(height / std::tan(depression), 2.5, 12.0) : 12.0;
    stroke.aim_W = origin + distance * ahead;
    stroke.aim_W.z() = 0.1;
    stroke.radius_m = 0.5;
  }
  // Zigzag frame: perpendicular to the line of sight at the start.
  const Eigen::Vector3d sight = (stroke.aim_W - origin).normalized();
  stroke.across_W = sight.cross(Eigen::Vector3d::UnitZ());
  if (stroke.across_W.norm() < 1e-6) stroke.across_W = T_W_H.linear().col(0);
  stroke.across_W.normalize();
  stroke.up_W = stroke.across_W.cross(sight).normalized();
  return stroke;
}

bool LaserScript::AimAt(double t_s, LaserTruth* laser, Eigen::Vector3d* aim_W) const {
  const int index = static_cast<int>(std::floor(t_s / kPeriodS));
  const double tau = t_s - index * kPeriodS;
  laser->on = index >= 0 && tau < kStrokeS;
  laser->stroke = laser->on ? index : -1;
  laser->target_object = 0;
  if (!laser->on) return false;
  const LaserStroke stroke = Stroke(index);
  laser->target_object = stroke.target_object;
  // The helper puts the dot on the middle of what they paint, then zigzags across it at 0.8 Hz
  // while sweeping up, down and back to the middle, plus a hand tremor.
  const double a =
      0.8 * Triangle(0.8 * tau + 0.25) + 0.02 * std::sin(2 * std::numbers::pi * 7.3 * tau);
  const double b = 0.8 * std::sin(2 * std::numbers::pi * tau / kStrokeS) +
                   0.02 * std::sin(2 * std::numbers::pi * 5.1 * tau);
  *aim_W = stroke.aim_W + stroke.radius_m * (a * stroke.across_W + b * stroke.up_W);
  return true;
}

}  // namespace paintbrush::client::sim
