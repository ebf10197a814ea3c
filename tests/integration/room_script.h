// The scripted session of the kill-and-restart checks (tests/integration/persist_kill_test.cc and
// the reliability eval): frames of a small analytic room, strokes on the surface they see, and
// labels for those strokes. Deterministic, so that a server that never stopped can fuse the same.
#pragma once

#include <cstdint>
#include <string>

#include <Eigen/Geometry>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"

namespace paintbrush::testing {

inline const client::sim::RoomSequence& ScriptRoom() {
  static const client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 130), 3);
  return room;
}

inline proto::DepthFrame ScriptRoomFrame(int i) {
  return FrameToProto(ScriptRoom().Frame(static_cast<uint64_t>(i)).value(), FrameEncoding{});
}

// A stroke of 10 points on the surface room frame `i` sees along image row `row`.
inline proto::Command ScriptRoomStroke(uint64_t id, int i, int row) {
  const RgbdFrame frame = ScriptRoom().Frame(static_cast<uint64_t>(i)).value();
  proto::Command c;
  c.mutable_stroke()->set_stroke_id(id);
  c.mutable_stroke()->set_brush_radius_m(0.15f);
  for (int u = 30; u < 130; u += 10) {
    const Eigen::Vector3d p =
        frame.T_W_C * frame.camera.Unproject(u, row, frame.depth_m.at<float>(row, u));
    for (int k = 0; k < 3; ++k) c.mutable_stroke()->add_points_w(static_cast<float>(p[k]));
  }
  return c;
}

// Stroke `id` labelled with one of three classes.
inline proto::Command ScriptRoomLabel(uint64_t id) {
  proto::Command c;
  c.mutable_label()->set_stroke_id(id);
  c.mutable_label()->set_class_name("class" + std::to_string(id % 3));
  return c;
}

}  // namespace paintbrush::testing
