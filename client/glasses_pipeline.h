// The glasses pipeline: per frame of a source (client/sources/frame_source.h), the laser dot is
// tracked in the IR pair and triangulated; stereo (support points with the laser prior: this dot
// and the open stroke's recent points) gives depth on the rectified colour pair; visual odometry
// on the grey image and that depth gives the pose; the dot goes to the world with that pose and
// into the stroke segmenter. What comes out is what paintbrush-client sends: the frame (depth,
// colour, pose), the laser point and the strokes that finished. RGB-D sources skip stereo and use
// their depth; rigs without IR skip the laser. Sources deliver rectified pairs (the simulated rig
// is rectified by construction); a calibrated raw rig goes through client/stereo/rectifier.h
// first.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "client/laser/stereo_laser_tracker.h"
#include "client/laser/stroke_segmenter.h"
#include "client/sources/frame_source.h"
#include "client/stereo/support_stereo.h"
#include "client/vo/visual_odometry.h"
#include "common/rgbd_frame.h"

namespace paintbrush::client {

struct GlassesPipelineOptions {
  stereo::SupportStereoOptions stereo;  // disp_max 0: min(127, width / 2)
  float min_stereo_confidence = 0.2f;   // stereo depth kept where the matcher is this confident
  vo::VoOptions vo;
  laser::StereoLaserOptions laser;
  laser::StrokeOptions strokes;
  // The open stroke's latest points (reprojected with the predicted pose) join this frame's dot
  // in the stereo prior; 0 uses the dot alone.
  int prior_stroke_points = 32;

  Status Validate() const;  // INVALID_ARGUMENT naming the first bad field
};

// Milliseconds per stage of one frame.
struct GlassesTiming {
  double laser_ms = 0, stereo_ms = 0, vo_ms = 0, strokes_ms = 0, total_ms = 0;
};

struct GlassesOutput {
  // Depth (stereo, or the source's measured depth), colour, and the VO pose (valid unless
  // vo.lost: then the last registered pose, and the frame should not be fused).
  RgbdFrame frame;
  vo::VoEstimate vo;
  laser::LaserMeasurement laser;  // point_W placed with this frame's VO pose
  std::vector<laser::PointerStroke> finished_strokes;
  GlassesTiming timing;
};

// What a run of the pipeline did: stage medians, lost frames, laser points, strokes, and the
// pose error against the source's truth where it has one. NOT thread safe.
class GlassesStats {
 public:
  void Add(const sources::Frame& rig, const GlassesOutput& out);
  // "pipeline": {...} as a JSON member (no braces around it).
  std::string Json() const;

  uint64_t frames = 0, vo_lost = 0, laser_points = 0, strokes = 0;
  std::vector<double> laser_ms, stereo_ms, vo_ms, total_ms;
  std::vector<double> pose_error_m;  // per registered frame with a true pose
};

// NOT thread safe: one per pair of glasses. Uses OpenCV's threads inside stereo and VO.
class GlassesPipeline {
 public:
  // `camera`/`baseline_m` of the rig (baseline 0: an RGB-D source). INVALID_ARGUMENT for invalid
  // options or camera.
  static Result<std::unique_ptr<GlassesPipeline>> Create(
      const PinholeCamera& camera, double baseline_m, const GlassesPipelineOptions& options = {});

  // One frame of the source. The first frame defines the world frame: its true pose when the source
  // knows it (so maps line up with simulated truth), else the identity. INVALID_ARGUMENT or
  // INVALID_FRAME_SIZE for frames that do not fit the rig (sizes, missing images).
  Result<GlassesOutput> Process(const sources::Frame& rig);
  // Ends the open stroke (end of the recording); returns the strokes that finished.
  std::vector<laser::PointerStroke> Flush();

 private:
  GlassesPipeline(const PinholeCamera& camera, double baseline_m,
                  const GlassesPipelineOptions& options);
  stereo::LaserPrior Prior(const laser::LaserMeasurement& m,
                           const Eigen::Isometry3d& T_W_C_predicted) const;

  const PinholeCamera camera_;
  const double baseline_m_;
  const GlassesPipelineOptions options_;
  std::optional<stereo::SupportStereo> stereo_;     // stereo rigs
  std::optional<laser::StereoLaserTracker> laser_;  // stereo rigs (IR pair)
  std::unique_ptr<vo::VisualOdometry> vo_;
  laser::StrokeSegmenter segmenter_;
  bool started_ = false;
  Eigen::Isometry3d T_W_C_last_ = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_prev_C_last_ = Eigen::Isometry3d::Identity();  // motion of the last frame
  std::vector<Eigen::Vector3d> open_stroke_W_;  // the open stroke's points, newest last
};

}  // namespace paintbrush::client
