// The built-in room as a frame source: exact depth and colour along the room's trajectory,
// 15 frames per second of trajectory time.
#pragma once

#include <cstdint>
#include <string>

#include "client/sim/room_scene.h"
#include "client/sim/room_trajectory.h"
#include "client/sources/frame_source.h"

namespace paintbrush::client {

// The camera the room renders with by default: square pixels, principal point at the image
// centre ((width − 1) / 2, (height − 1) / 2 in pixel-centre coordinates).
PinholeCamera RoomCamera(int width = 640, int height = 480, double focal_px = 525.0);

// Frames i = 0, 1, ... at trajectory time t = i / kRateHz (stamp_ns = i · 10⁹ / kRateHz, rounded
// down), pose RoomTrajectory(seed).PoseAt(t), rendered from RoomScene(seed). NOT thread safe
// (FrameSource); scene() and trajectory() are immutable and thread safe.
class RoomSource : public FrameSource {
 public:
  static constexpr double kRateHz = 15.0;

  // `max_frames` 0 means endless. The camera must be valid (ValidateCamera).
  RoomSource(const PinholeCamera& camera, uint32_t seed, uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return camera_; }
  bool HasNext() const override { return max_frames_ == 0 || next_index_ < max_frames_; }
  Result<RgbdFrame> Next() override;

  // Ground truth for tests and benchmarks.
  const RoomScene& scene() const { return scene_; }
  const RoomTrajectory& trajectory() const { return trajectory_; }
  // Trajectory time and stamp of frame i.
  static double FrameTimeS(uint64_t i) { return static_cast<double>(i) / kRateHz; }
  static int64_t FrameStampNs(uint64_t i);

 private:
  const PinholeCamera camera_;
  const uint32_t seed_;
  const uint64_t max_frames_;
  const RoomTrajectory trajectory_;
  const RoomScene scene_;
  uint64_t next_index_ = 0;
};

}  // namespace paintbrush::client
