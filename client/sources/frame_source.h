// The one frame-source interface of paintbrush-client: what a pair of glasses, an RGB-D camera,
// a simulation or a recording gives per frame. A stereo rig (the simulated street, live or
// replayed) gives a rectified colour pair and the IR pair in which the laser dot shows; an RGB-D
// source (7-Scenes, the built-in room) gives one colour image with measured depth. Sources that
// know the truth (simulations, datasets with poses) give the true pose too, for evaluation and
// for the first frame's world frame. The kinds and how to create them are in source_registry.h.
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "client/sim/stereo_rig.h"
#include "common/geometry.h"
#include "common/rgbd_frame.h"
#include "common/status.h"

namespace paintbrush::client::sources {

// One frame of a source. Value type; cv::Mat shares pixel buffers.
struct Frame {
  uint64_t index = 0;
  int64_t stamp_ns = 0;
  PinholeCamera camera;       // of the colour image (a stereo rig's left camera, and its right one)
  double baseline_m = 0;      // stereo rigs; 0 for RGB-D sources
  cv::Mat colour_bgr;         // CV_8UC3; a stereo rig's left image
  cv::Mat right_bgr;          // CV_8UC3, rectified with colour_bgr; empty without a stereo pair
  cv::Mat ir_left, ir_right;  // CV_8UC1 IR pair for the laser; empty when the rig has none
  // CV_32FC1 metres along the axis, 0 = invalid, registered with colour_bgr: measured (RGB-D
  // sources), exact or the glasses' stereo (simulations); empty when the source has none.
  cv::Mat depth_m;
  std::optional<Eigen::Isometry3d> T_W_C_truth;  // when the source knows it
  // Simulations only: the class name of the surface the helper's laser beam hits while the
  // pointer is pressed (empty otherwise). Stands in for the helper naming what they paint.
  std::string truth_laser_class;
};

// The frame as it is streamed without the glasses pipeline: colour, depth and the true pose.
// INVALID_ARGUMENT when the frame has no depth or no true pose.
Result<RgbdFrame> ToRgbdFrame(const Frame& frame);
// An RGB-D frame whose pose is the truth, as a source frame.
Frame FromRgbdFrame(const RgbdFrame& frame);
// A simulated rig frame (live or replayed) as a source frame. `laser_class_name` names a laser
// class id; it is asked only while the pointer is pressed and its beam hits something.
Frame FromSimFrame(const sim::SimFrame& sim,
                   const std::function<std::string(uint32_t)>& laser_class_name);

// A finite or endless stream of frames. NOT thread safe.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Short description for logs ("room seed=1 640x480 f=525.000000 endless").
  virtual std::string Describe() const = 0;
  // Intrinsics of every frame this source gives.
  virtual PinholeCamera camera() const = 0;
  // Stereo baseline of every frame; 0 for RGB-D sources.
  virtual double baseline_m() const = 0;
  // False once the source is exhausted.
  virtual bool HasNext() const = 0;
  // The next frame; an error status if it cannot be produced (missing or corrupt file).
  virtual Result<Frame> Next() = 0;
};

}  // namespace paintbrush::client::sources
