// The walk through the built-in room (client/sim/room_scene.h): a smooth closed loop at head
// height, walking speed, with the head turning towards the middle of the room where the objects
// are.
//
// Conventions (shared with RoomScene): world frame W has z up, the room spans
// x ∈ [−4, 4] m, y ∈ [−3, 3] m, z ∈ [0, 3] m (floor at z = 0). Camera frame C is x right, y down,
// z forward (optical axis). Poses are T_W_C (camera to world).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

namespace paintbrush::client {

// The camera path of one seed. The path in space is a closed loop (a wobbly ellipse around the
// room centre, semi-axes about 2.5 m × 1.6 m, head height 1.41–1.49 m) walked at 0.53–0.93 m/s,
// one loop every ~18 s; the direction of travel, the starting point and the head motion (yaw sweep
// ±40°, pitch and roll wobble) come from the seed. The head motion never repeats exactly.
// Immutable after construction: thread safe.
class RoomTrajectory {
 public:
  explicit RoomTrajectory(uint32_t seed);

  // Camera pose at time t_s (seconds, any real value; smooth in t).
  Eigen::Isometry3d PoseAt(double t_s) const;
  // Camera centre at time t_s; the translation of PoseAt(t_s).
  Eigen::Vector3d PositionAt(double t_s) const;

  // A pose near the trajectory but on none of its frame times: PoseAt((i + 0.5) / rate_hz)
  // moved by up to kHeldOutMaxOffsetM and turned by up to kHeldOutMaxAngleRad, deterministically
  // from i. For testing rendering and fusion at viewpoints the source never produced.
  Eigen::Isometry3d HeldOutPose(int64_t i, double rate_hz = 15.0) const;
  static constexpr double kHeldOutMaxOffsetM = 0.08;
  static constexpr double kHeldOutMaxAngleRad = 0.07;  // 4°

  // Seconds per loop of the path (the position repeats with this period; the head motion does not).
  double LoopPeriodS() const;
  // `count` camera centres evenly spaced in loop angle around the whole closed path (used to keep
  // the scene's objects clear of it).
  std::vector<Eigen::Vector3d> SamplePath(int count) const;

  uint32_t seed() const { return seed_; }

 private:
  // Camera centre at loop angle phi (radians); the path is a function of phi only.
  Eigen::Vector3d PathPoint(double phi) const;
  double PhiAt(double t_s) const;

  const uint32_t seed_;
  double phi0_ = 0;       // loop angle at t = 0
  double direction_ = 1;  // +1 anticlockwise (seen from above), −1 clockwise
  // Phases of the path wobble and of the head motion, drawn from the seed.
  double wobble_phase_ = 0, bob_phase_ = 0;
  double target_phase_[2] = {0, 0};
  double yaw_phase_[2] = {0, 0};
  double pitch_phase_ = 0, roll_phase_ = 0;
};

}  // namespace paintbrush::client
