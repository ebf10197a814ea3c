#include "client/sources/frame_source.h"

namespace paintbrush::client::sources {

Result<RgbdFrame> ToRgbdFrame(const Frame& frame) {
  if (frame.depth_m.empty() || !frame.T_W_C_truth) {
    return Status(StatusCode::kInvalidArgument,
                  "frame " + std::to_string(frame.index) +
                      " has no depth or no true pose to stream as it is");
  }
  RgbdFrame out;
  out.frame_index = frame.index;
  out.stamp_ns = frame.stamp_ns;
  out.camera = frame.camera;
  out.T_W_C = *frame.T_W_C_truth;
  out.depth_m = frame.depth_m;
  out.colour_bgr = frame.colour_bgr;
  return out;
}

Frame FromSimFrame(const sim::SimFrame& sim,
                   const std::function<std::string(uint32_t)>& laser_class_name) {
  Frame frame;
  frame.index = sim.index;
  frame.stamp_ns = sim.stamp_ns;
  frame.camera = sim.camera;
  frame.baseline_m = sim.baseline_m;
  frame.colour_bgr = sim.left_bgr;
  frame.right_bgr = sim.right_bgr;
  frame.ir_left = sim.ir_left;
  frame.ir_right = sim.ir_right;
  frame.depth_m = sim.depth_m;
  frame.T_W_C_truth = sim.T_W_C;
  if (sim.laser.on && sim.laser.hit) frame.truth_laser_class = laser_class_name(sim.laser.class_id);
  return frame;
}

Frame FromRgbdFrame(const RgbdFrame& frame) {
  Frame out;
  out.index = frame.frame_index;
  out.stamp_ns = frame.stamp_ns;
  out.camera = frame.camera;
  out.colour_bgr = frame.colour_bgr;
  out.depth_m = frame.depth_m;
  out.T_W_C_truth = frame.T_W_C;
  return out;
}

}  // namespace paintbrush::client::sources
