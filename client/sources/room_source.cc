#include "client/sources/room_source.h"

#include <string>

namespace paintbrush::client::sources {

RoomSource::RoomSource(const PinholeCamera& camera, uint32_t seed, uint64_t first_frame,
                       uint64_t max_frames)
    : sequence_(camera, seed), first_(first_frame), max_frames_(max_frames), next_(first_frame) {}

std::string RoomSource::Describe() const {
  const PinholeCamera camera = sequence_.camera();
  std::string text = "room seed=" + std::to_string(sequence_.seed()) + " " +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) +
                     " f=" + std::to_string(camera.fx);
  if (first_ != 0) text += " from frame " + std::to_string(first_);
  text += max_frames_ == 0 ? " endless" : " frames=" + std::to_string(max_frames_);
  return text;
}

Result<Frame> RoomSource::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound,
                  Describe() + ": no frames left after " + std::to_string(next_));
  }
  Result<RgbdFrame> frame = sequence_.Frame(next_);
  if (!frame.ok()) return frame.status();
  ++next_;
  return FromRgbdFrame(*frame);
}

Result<std::unique_ptr<FrameSource>> CreateRoomSource(const SourceRequest& request) {
  const proto::SourceOptions& options = request.options;
  if (options.width() < 0 || options.height() < 0 || options.focal_px() < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "room source: width, height and focal_px must be positive (0: default)");
  }
  const PinholeCamera camera = sim::RoomCamera(
      options.width() == 0 ? 640 : options.width(), options.height() == 0 ? 480 : options.height(),
      options.focal_px() == 0 ? 525.0 : options.focal_px());
  if (Status s = ValidateCamera(camera); !s.ok()) {
    return Status(StatusCode::kInvalidArgument, "room source: " + s.message());
  }
  const uint32_t seed = options.seed() == 0 ? 1 : options.seed();
  return std::unique_ptr<FrameSource>(
      std::make_unique<RoomSource>(camera, seed, request.first_frame, request.max_frames));
}

}  // namespace paintbrush::client::sources
