#include "client/sim/street_simulator.h"

#include <string>

namespace paintbrush::client::sim {

Status StreetSimOptions::Validate() const {
  if (Status s = rig.Validate(); !s.ok()) return s;
  if (!(rate_hz > 0 && rate_hz <= 1000)) {
    return Status(
        StatusCode::kInvalidArgument,
        "street simulation: rate_hz must be in (0, 1000], got " + std::to_string(rate_hz));
  }
  return Status::Ok();
}

Result<std::unique_ptr<StreetSimulator>> StreetSimulator::Create(const StreetSimOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  return std::unique_ptr<StreetSimulator>(new StreetSimulator(options));
}

StreetSimulator::StreetSimulator(const StreetSimOptions& options)
    : options_(options),
      world_(BuildStreetWorld(options.seed)),
      walk_(options.seed),
      rig_(&world_, options.rig, options.seed),
      laser_(&world_, &rig_, [this](double t) { return walk_.PoseAt(t); }) {}

int64_t StreetSimulator::FrameStampNs(uint64_t i) const {
  return static_cast<int64_t>(static_cast<long double>(i) * 1e9L /
                              static_cast<long double>(options_.rate_hz));
}

LaserTruth StreetSimulator::Laser(uint64_t i) const {
  LaserTruth laser;
  Eigen::Vector3d aim;
  const bool on = laser_.AimAt(FrameTimeS(i), &laser, &aim);
  rig_.TraceLaser(RigPose(i), on ? &aim : nullptr, &laser);
  return laser;
}

SimFrame StreetSimulator::Frame(uint64_t i) const {
  return rig_.Render(i, FrameStampNs(i), RigPose(i), Laser(i));
}

RgbdFrame StreetSimulator::LeftRgbd(uint64_t i) const {
  RgbdFrame frame;
  frame.frame_index = i;
  frame.stamp_ns = FrameStampNs(i);
  frame.camera = rig_.camera();
  frame.T_W_C = rig_.LeftPose(RigPose(i));
  const ViewRender view = world_.Render(frame.camera, frame.T_W_C, {.colour = true, .ir = false});
  frame.depth_m = view.depth_m;
  frame.colour_bgr = view.colour_bgr;
  return frame;
}

}  // namespace paintbrush::client::sim
