// The built-in room walked along its trajectory: exact depth and colour of frame i, rendered at
// trajectory time i / 15 Hz. What tests, benchmarks and the room source
// (client/sources/room_source.h) share, so that none of them needs the others.
#pragma once

#include <cstdint>

#include "client/sim/room_scene.h"
#include "client/sim/room_trajectory.h"
#include "common/rgbd_frame.h"
#include "common/status.h"

namespace paintbrush::client::sim {

// The camera the room renders with by default: square pixels, principal point at the image
// centre ((width − 1) / 2, (height − 1) / 2 in pixel-centre coordinates).
PinholeCamera RoomCamera(int width = 640, int height = 480, double focal_px = 525.0);

// Frame i is at trajectory time t = i / kRateHz (stamp_ns = i · 10⁹ / kRateHz, rounded down),
// pose RoomTrajectory(seed).PoseAt(t), rendered from RoomScene(seed). Next() is NOT thread safe;
// everything else is immutable and thread safe.
class RoomSequence {
 public:
  static constexpr double kRateHz = 15.0;

  RoomSequence(const PinholeCamera& camera, uint32_t seed);

  // Frame i; INVALID_ARGUMENT when the camera is not valid (ValidateCamera).
  Result<RgbdFrame> Frame(uint64_t i) const;
  // Frames 0, 1, 2, ... in turn.
  Result<RgbdFrame> Next() { return Frame(next_index_++); }

  PinholeCamera camera() const { return camera_; }
  uint32_t seed() const { return seed_; }
  // Ground truth for tests and benchmarks.
  const RoomScene& scene() const { return scene_; }
  const RoomTrajectory& trajectory() const { return trajectory_; }
  // Trajectory time and stamp of frame i.
  static double FrameTimeS(uint64_t i) { return static_cast<double>(i) / kRateHz; }
  static int64_t FrameStampNs(uint64_t i);

 private:
  const PinholeCamera camera_;
  const uint32_t seed_;
  const RoomTrajectory trajectory_;
  const RoomScene scene_;
  uint64_t next_index_ = 0;
};

}  // namespace paintbrush::client::sim
