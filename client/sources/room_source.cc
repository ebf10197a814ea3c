#include "client/sources/room_source.h"

#include <string>

namespace paintbrush::client {

PinholeCamera RoomCamera(int width, int height, double focal_px) {
  return PinholeCamera::Centred(width, height, focal_px);
}

RoomSource::RoomSource(const PinholeCamera& camera, uint32_t seed, uint64_t max_frames)
    : camera_(camera),
      seed_(seed),
      max_frames_(max_frames),
      trajectory_(seed),
      scene_(RoomScene::RandomLayout(seed, trajectory_)) {}

std::string RoomSource::Describe() const {
  std::string text = "room seed=" + std::to_string(seed_) + " " + std::to_string(camera_.width) +
                     "x" + std::to_string(camera_.height) + " f=" + std::to_string(camera_.fx);
  text += max_frames_ == 0 ? " endless" : " frames=" + std::to_string(max_frames_);
  return text;
}

int64_t RoomSource::FrameStampNs(uint64_t i) {
  // Integer arithmetic so that stamps are exact and strictly increasing (66 666 666.67 ns apart).
  return static_cast<int64_t>(i * 1'000'000'000ull / static_cast<uint64_t>(kRateHz));
}

Result<RgbdFrame> RoomSource::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound,
                  Describe() + ": no frames left after " + std::to_string(next_index_));
  }
  if (Status s = ValidateCamera(camera_); !s.ok()) return s;
  RgbdFrame frame;
  frame.frame_index = next_index_;
  frame.stamp_ns = FrameStampNs(next_index_);
  frame.camera = camera_;
  frame.T_W_C = trajectory_.PoseAt(FrameTimeS(next_index_));
  RoomRender render = scene_.Render(camera_, frame.T_W_C);
  frame.depth_m = render.depth_m;
  frame.colour_bgr = render.colour_bgr;
  ++next_index_;
  return frame;
}

}  // namespace paintbrush::client
