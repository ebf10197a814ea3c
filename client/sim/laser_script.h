// The helper's laser pointer, scripted: every kPeriodS seconds a stroke of kStrokeS seconds paints
// one object the glasses look at (a tree, car, building, bin or bus stop, in turn when there is a
// choice), starting in its middle and sweeping a zigzag over it; when nothing paintable is in the
// middle of the view it paints the ground a few metres ahead. Between strokes the pointer is off.
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <functional>

#include "client/sim/stereo_rig.h"
#include "client/sim/world.h"

namespace paintbrush::client::sim {

// One stroke: what it paints, and the world-fixed frame of its zigzag.
struct LaserStroke {
  int index = 0;
  double start_s = 0, end_s = 0;
  uint16_t target_object = 0;  // 0: the ground ahead
  Eigen::Vector3d aim_W = Eigen::Vector3d::Zero();
  double radius_m = 0.3;
  Eigen::Vector3d across_W = Eigen::Vector3d::UnitX(), up_W = Eigen::Vector3d::UnitZ();
};

// Immutable after construction: thread safe. Strokes are computed on demand from the rig pose at
// their start, so any frame can be produced without the ones before it.
class LaserScript {
 public:
  static constexpr double kPeriodS = 4.5;
  static constexpr double kStrokeS = 3.0;
  static constexpr double kMaxRangeM = 18.0;
  // The helper paints what they look at: objects within kMaxAngleRad of the optical axis (the
  // tracker starts on a dot in the central rectangle of the view, about ±0.18 × ±0.14 rad).
  static constexpr double kMaxAngleRad = 0.12;
  static constexpr double kGroundDipRad = 0.08;  // the ground: this far below the axis

  using PoseFunction = std::function<Eigen::Isometry3d(double t_s)>;
  // `world` and `rig` are not owned and must outlive the script; `rig_pose` gives T_W_H.
  LaserScript(const World* world, const StereoRig* rig, PoseFunction rig_pose);

  LaserStroke Stroke(int index) const;
  // Pointer state at time t: sets laser->on, stroke and target_object; returns the aim point
  // (through which the beam passes) when on.
  bool AimAt(double t_s, LaserTruth* laser, Eigen::Vector3d* aim_W) const;

 private:
  const World* world_;
  const StereoRig* rig_;
  PoseFunction rig_pose_;
};

}  // namespace paintbrush::client::sim
