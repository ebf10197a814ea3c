#include "client/sim/room_sequence.h"

namespace paintbrush::client::sim {

PinholeCamera RoomCamera(int width, int height, double focal_px) {
  return PinholeCamera::Centred(width, height, focal_px);
}

RoomSequence::RoomSequence(const PinholeCamera& camera, uint32_t seed)
    : camera_(camera),
      seed_(seed),
      trajectory_(seed),
      scene_(RoomScene::RandomLayout(seed, trajectory_)) {}

int64_t RoomSequence::FrameStampNs(uint64_t i) {
  // Integer arithmetic so that stamps are exact and strictly increasing.
  return static_cast<int64_t>(i * 1'000'000'000ull / static_cast<uint64_t>(kRateHz));
}

Result<RgbdFrame> RoomSequence::Frame(uint64_t i) const {
  if (Status s = ValidateCamera(camera_); !s.ok()) return s;
  RgbdFrame frame;
  frame.frame_index = i;
  frame.stamp_ns = FrameStampNs(i);
  frame.camera = camera_;
  frame.T_W_C = trajectory_.PoseAt(FrameTimeS(i));
  RoomRender render = scene_.Render(camera_, frame.T_W_C);
  frame.depth_m = render.depth_m;
  frame.colour_bgr = render.colour_bgr;
  return frame;
}

}  // namespace paintbrush::client::sim
