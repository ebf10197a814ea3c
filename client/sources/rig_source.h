// Sources of rig frames for the glasses pipeline (client/glasses_pipeline.h): what the glasses'
// cameras give per frame. A stereo rig (the simulated street, live or replayed from a dataset)
// gives a rectified colour pair and the IR pair in which the laser dot shows; an RGB-D source
// (7-Scenes, the built-in room) gives one colour image with measured depth instead. Sources that
// know the truth (simulations, datasets with poses) give the true pose too, for evaluation and for
// the first frame's world frame; the pipeline itself never reads it after that.
#pragma once

#include <memory>
#include <optional>
#include <string>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/geometry.h"
#include "common/status.h"
#include "proto/client_options.pb.h"

namespace paintbrush::client {

// One frame of the glasses' cameras. Value type; cv::Mat shares pixel buffers.
struct RigFrame {
  uint64_t index = 0;
  int64_t stamp_ns = 0;
  PinholeCamera camera;       // of the (rectified) left camera, and of the right one
  double baseline_m = 0;      // stereo rigs; 0 for RGB-D sources
  cv::Mat left_bgr;           // CV_8UC3
  cv::Mat right_bgr;          // CV_8UC3, rectified with left_bgr; empty for RGB-D sources
  cv::Mat ir_left, ir_right;  // CV_8UC1 IR pair for the laser; empty when the rig has none
  cv::Mat depth_m;            // CV_32FC1 measured depth (RGB-D sources); empty for stereo rigs
  std::optional<Eigen::Isometry3d> T_W_C_truth;  // when the source knows it
  // Simulations only: the class name of the surface the helper's laser beam hits while the
  // pointer is pressed (empty otherwise). Stands in for the helper naming what they paint.
  std::string truth_laser_class;
};

// A finite or endless stream of rig frames. NOT thread safe.
class RigSource {
 public:
  virtual ~RigSource() = default;
  virtual std::string Describe() const = 0;
  virtual PinholeCamera camera() const = 0;
  virtual double baseline_m() const = 0;  // 0 for RGB-D sources
  virtual bool HasNext() const = 0;
  virtual Result<RigFrame> Next() = 0;
};

// The rig source named by options.kind: "street" (the simulated rig on the street walk) and
// "sim_dataset" (a recorded rig) are stereo rigs; "room" and "7scenes" are RGB-D sources.
// INVALID_ARGUMENT for an unknown kind, NOT_FOUND for a missing dataset.
Result<std::unique_ptr<RigSource>> CreateRigSource(const proto::SourceOptions& options);

}  // namespace paintbrush::client
