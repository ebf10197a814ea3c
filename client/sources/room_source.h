// The built-in room (client/sim/room_sequence.h) as a frame source: exact depth and colour along
// the room's trajectory, 15 frames per second of trajectory time, the true pose with each.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "client/sim/room_sequence.h"
#include "client/sources/source_registry.h"

namespace paintbrush::client::sources {

// Frames first_frame, first_frame + 1, ... of sim::RoomSequence(camera, seed). NOT thread safe
// (FrameSource); sequence() is thread safe.
class RoomSource : public FrameSource {
 public:
  // `max_frames` 0 means endless. The camera must be valid (ValidateCamera).
  RoomSource(const PinholeCamera& camera, uint32_t seed, uint64_t first_frame, uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return sequence_.camera(); }
  double baseline_m() const override { return 0; }
  bool HasNext() const override { return max_frames_ == 0 || next_ < first_ + max_frames_; }
  Result<Frame> Next() override;

  const sim::RoomSequence& sequence() const { return sequence_; }

 private:
  const sim::RoomSequence sequence_;
  const uint64_t first_, max_frames_;
  uint64_t next_;
};

// The "room" kind: width, height, focal_px (0: 640, 480, 525) and seed (0: 1) of the options.
Result<std::unique_ptr<FrameSource>> CreateRoomSource(const SourceRequest& request);

}  // namespace paintbrush::client::sources
