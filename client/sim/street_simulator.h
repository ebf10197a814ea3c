// The street simulation put together: the street world of a seed, the walk through it, the
// scripted laser pointer and the stereo rig, giving SimFrame i at 15 Hz of walk time. Any frame
// can be produced on its own and the same (seed, options, i) always gives byte-identical images.
#pragma once

#include <cstdint>
#include <memory>

#include "client/sim/laser_script.h"
#include "client/sim/stereo_rig.h"
#include "client/sim/street_walk.h"
#include "client/sim/street_world.h"
#include "common/rgbd_frame.h"

namespace paintbrush::client::sim {

struct StreetSimOptions {
  uint32_t seed = 1;  // world layout, walk phases, IR noise
  RigOptions rig;
  double rate_hz = 15.0;  // frames per second of walk time

  Status Validate() const;  // rig valid, rate in (0, 1000]
};

// Immutable after construction: thread safe (frames may be rendered from several threads).
class StreetSimulator {
 public:
  // INVALID_ARGUMENT for invalid options.
  static Result<std::unique_ptr<StreetSimulator>> Create(const StreetSimOptions& options);
  StreetSimulator(const StreetSimulator&) = delete;
  StreetSimulator& operator=(const StreetSimulator&) = delete;

  double FrameTimeS(uint64_t i) const { return static_cast<double>(i) / options_.rate_hz; }
  // Exact, strictly increasing stamps: floor(i · 10⁹ / rate_hz).
  int64_t FrameStampNs(uint64_t i) const;
  Eigen::Isometry3d RigPose(uint64_t i) const { return walk_.PoseAt(FrameTimeS(i)); }

  // The laser ground truth of frame i (cheap: no images).
  LaserTruth Laser(uint64_t i) const;
  // Everything of frame i: stereo RGB, IR with the dot, ground truth.
  SimFrame Frame(uint64_t i) const;
  // Only what a depth source streams: left colour and GT depth (0 for the sky) with the pose.
  RgbdFrame LeftRgbd(uint64_t i) const;

  const StreetSimOptions& options() const { return options_; }
  const World& world() const { return world_; }
  const StreetWalk& walk() const { return walk_; }
  const StereoRig& rig() const { return rig_; }
  const LaserScript& laser_script() const { return laser_; }

 private:
  explicit StreetSimulator(const StreetSimOptions& options);

  const StreetSimOptions options_;
  const World world_;
  const StreetWalk walk_;
  const StereoRig rig_;  // points into world_
  const LaserScript laser_;
};

}  // namespace paintbrush::client::sim
