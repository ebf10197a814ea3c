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

// A stroke (brush 0.15 m) on the surface `frame` sees along image row `row`: a point every 10
// pixels from column u_begin to before u_end, where the depth is valid.
inline proto::Command StrokeAlongRow(const RgbdFrame& frame, uint64_t id, int row, int u_begin,
                                     int u_end) {
  proto::Command c;
  c.mutable_stroke()->set_stroke_id(id);
  c.mutable_stroke()->set_brush_radius_m(0.15f);
  for (int u = u_begin; u < u_end; u += 10) {
    const float z = frame.depth_m.at<float>(row, u);
    if (!(z > 0)) continue;
    const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, row, z);
    for (int k = 0; k < 3; ++k) c.mutable_stroke()->add_points_w(static_cast<float>(p[k]));
  }
  return c;
}

// A stroke of 10 points on the surface room frame `i` sees along image row `row`.
inline proto::Command ScriptRoomStroke(uint64_t id, int i, int row) {
  return StrokeAlongRow(ScriptRoom().Frame(static_cast<uint64_t>(i)).value(), id, row, 30, 130);
}

// Stroke `id` labelled with one of three classes.
inline proto::Command ScriptRoomLabel(uint64_t id) {
  proto::Command c;
  c.mutable_label()->set_stroke_id(id);
  c.mutable_label()->set_class_name("class" + std::to_string(id % 3));
  return c;
}

}  // namespace paintbrush::testing
