#include "client/glasses_pipeline.h"

#include <algorithm>
#include <cstdio>

#include <opencv2/imgproc.hpp>

#include "client/stereo/disparity_depth.h"
#include "common/stage_timer.h"

namespace paintbrush::client {

Status GlassesPipelineOptions::Validate() const {
  if (!(min_stereo_confidence >= 0 && min_stereo_confidence <= 1)) {
    return {StatusCode::kInvalidArgument, "glasses min_stereo_confidence must be in [0, 1]"};
  }
  if (prior_stroke_points < 0) {
    return {StatusCode::kInvalidArgument, "glasses prior_stroke_points must be >= 0"};
  }
  for (const Status& s : {vo.Validate(), laser.Validate(), strokes.Validate()}) {
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

GlassesPipeline::GlassesPipeline(const PinholeCamera& camera, double baseline_m,
                                 const GlassesPipelineOptions& options)
    : camera_(camera), baseline_m_(baseline_m), options_(options), segmenter_(options.strokes) {}

Result<std::unique_ptr<GlassesPipeline>> GlassesPipeline::Create(
    const PinholeCamera& camera, double baseline_m, const GlassesPipelineOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (Status s = ValidateCamera(camera); !s.ok()) return s;
  if (!(baseline_m >= 0 && baseline_m < 10)) {
    return Status(StatusCode::kInvalidArgument, "glasses baseline must be in [0, 10) m");
  }
  std::unique_ptr<GlassesPipeline> p(new GlassesPipeline(camera, baseline_m, options));
  if (baseline_m > 0) {
    stereo::SupportStereoOptions stereo_options = options.stereo;
    if (stereo_options.disp_max <= 0) stereo_options.disp_max = std::min(127, camera.width / 2);
    Result<stereo::SupportStereo> matcher = stereo::SupportStereo::Create(stereo_options);
    if (!matcher.ok()) return matcher.status();
    p->stereo_.emplace(std::move(matcher).value());
    Result<laser::StereoLaserTracker> tracker = laser::StereoLaserTracker::Create(
        laser::StereoGeometry::Rectified(camera, baseline_m), options.laser);
    if (!tracker.ok()) return tracker.status();
    p->laser_.emplace(std::move(tracker).value());
  }
  Result<std::unique_ptr<vo::VisualOdometry>> odometry =
      vo::VisualOdometry::Create(camera, options.vo);
  if (!odometry.ok()) return odometry.status();
  p->vo_ = std::move(odometry).value();
  return p;
}

stereo::LaserPrior GlassesPipeline::Prior(const laser::LaserMeasurement& m,
                                          const Eigen::Isometry3d& T_W_C_predicted) const {
  stereo::LaserPrior prior;
  const double fb = camera_.fx * baseline_m_;
  const auto add = [&](const Eigen::Vector3d& p_C) {
    if (!(p_C.z() > 0.3)) return;
    const Eigen::Vector2d px = camera_.Project(p_C);
    if (px.x() < 0 || px.y() < 0 || px.x() > camera_.width - 1 || px.y() > camera_.height - 1)
      return;
    prior.points.push_back(
        {static_cast<float>(px.x()), static_cast<float>(px.y()), static_cast<float>(fb / p_C.z())});
  };
  if (m.has_point) {
    // This frame's dot where each camera saw it: the most exact disparity there is.
    prior.points.push_back({static_cast<float>(m.left.pixel.x()),
                            static_cast<float>(m.left.pixel.y()),
                            static_cast<float>(m.left.pixel.x() - m.right.pixel.x())});
  }
  const Eigen::Isometry3d T_C_W = T_W_C_predicted.inverse();
  const size_t n = std::min<size_t>(open_stroke_W_.size(), options_.prior_stroke_points);
  for (size_t i = open_stroke_W_.size() - n; i < open_stroke_W_.size(); ++i) {
    add(T_C_W * open_stroke_W_[i]);
  }
  return prior;
}

Result<GlassesOutput> GlassesPipeline::Process(const sources::Frame& rig) {
  const cv::Size size(camera_.width, camera_.height);
  if (rig.colour_bgr.size() != size || rig.colour_bgr.type() != CV_8UC3) {
    return Status(StatusCode::kInvalidFrameSize, "left image is not BGR8 of the rig's size");
  }
  const bool stereo_rig = stereo_.has_value();
  if (stereo_rig && (rig.right_bgr.size() != size || rig.right_bgr.type() != CV_8UC3)) {
    return Status(StatusCode::kInvalidFrameSize, "right image is not BGR8 of the rig's size");
  }
  if (!stereo_rig && (rig.depth_m.size() != size || rig.depth_m.type() != CV_32FC1)) {
    return Status(StatusCode::kInvalidFrameSize,
                  "an RGB-D rig frame needs float depth of its size");
  }
  const bool has_ir = stereo_rig && !rig.ir_left.empty() && !rig.ir_right.empty();
  if (has_ir && (rig.ir_left.size() != size || rig.ir_right.size() != size ||
                 rig.ir_left.type() != CV_8UC1 || rig.ir_right.type() != CV_8UC1)) {
    return Status(StatusCode::kInvalidFrameSize, "IR images are not 8-bit of the rig's size");
  }
  if (!started_) {
    T_W_C_last_ = rig.T_W_C_truth.value_or(Eigen::Isometry3d::Identity());
    vo_->Reset(T_W_C_last_);
    started_ = true;
  }
  GlassesOutput out;
  Stopwatch total, watch;
  // Constant-velocity prediction for the laser's world point and the stereo prior.
  const Eigen::Isometry3d T_W_C_predicted = T_W_C_last_ * T_prev_C_last_;

  // 1. Laser dot in the IR pair (image positions and the camera-frame point need no pose).
  if (has_ir) out.laser = laser_->Track(rig.ir_left, rig.ir_right, T_W_C_predicted, rig.stamp_ns);
  out.timing.laser_ms = watch.ElapsedMs();

  // 2. Depth: stereo with the laser prior, or the source's measured depth.
  watch.Restart();
  cv::Mat depth_m = rig.depth_m;
  if (stereo_rig) {
    const stereo::LaserPrior prior = Prior(out.laser, T_W_C_predicted);
    Result<stereo::StereoResult> disparity =
        stereo_->Compute(rig.colour_bgr, rig.right_bgr, prior.points.empty() ? nullptr : &prior);
    if (!disparity.ok()) return disparity.status();
    stereo::DisparityDepthOptions depth_options;
    depth_options.min_confidence = options_.min_stereo_confidence;
    Result<stereo::DepthImage> depth = stereo::DepthFromDisparity(
        disparity->disparity, disparity->confidence, camera_.fx, baseline_m_, depth_options);
    if (!depth.ok()) return depth.status();
    depth_m = depth->depth_m;
  }
  out.timing.stereo_ms = watch.ElapsedMs();

  // 3. Pose from visual odometry on the grey image and that depth.
  watch.Restart();
  cv::Mat grey;
  cv::cvtColor(rig.colour_bgr, grey, cv::COLOR_BGR2GRAY);
  Result<vo::VoEstimate> estimate = vo_->Track(grey, depth_m, rig.stamp_ns);
  if (!estimate.ok()) return estimate.status();
  out.vo = *estimate;
  out.timing.vo_ms = watch.ElapsedMs();
  if (!out.vo.lost) {
    T_prev_C_last_ = out.vo.T_prev_C;
    T_W_C_last_ = out.vo.T_W_C;
  } else {
    T_prev_C_last_ = Eigen::Isometry3d::Identity();
  }

  // 4. The dot in the world with this frame's pose, then strokes. A frame whose pose is lost
  // cannot place its dot: it counts as a miss.
  watch.Restart();
  if (out.laser.has_point && !out.vo.lost) {
    out.laser.point_W = out.vo.T_W_C * out.laser.point_C;
    segmenter_.AddPoint(rig.stamp_ns, out.laser.point_W);
    open_stroke_W_.push_back(out.laser.point_W);
  } else {
    out.laser.has_point = false;
    segmenter_.AddMiss(rig.stamp_ns);
  }
  out.finished_strokes = segmenter_.TakeFinished();
  if (!segmenter_.has_open_stroke()) open_stroke_W_.clear();
  if (open_stroke_W_.size() > static_cast<size_t>(4 * options_.prior_stroke_points + 1)) {
    open_stroke_W_.erase(open_stroke_W_.begin(),
                         open_stroke_W_.end() - options_.prior_stroke_points);
  }
  out.timing.strokes_ms = watch.ElapsedMs();

  out.frame.frame_index = rig.index;
  out.frame.stamp_ns = rig.stamp_ns;
  out.frame.camera = camera_;
  out.frame.T_W_C = out.vo.T_W_C;
  out.frame.depth_m = depth_m;
  out.frame.colour_bgr = rig.colour_bgr;
  out.timing.total_ms = total.ElapsedMs();
  return out;
}

void GlassesStats::Add(const sources::Frame& rig, const GlassesOutput& out) {
  ++frames;
  laser_ms.push_back(out.timing.laser_ms);
  stereo_ms.push_back(out.timing.stereo_ms);
  vo_ms.push_back(out.timing.vo_ms);
  total_ms.push_back(out.timing.total_ms);
  if (out.vo.lost) {
    ++vo_lost;
    return;
  }
  laser_points += out.laser.has_point;
  if (rig.T_W_C_truth) {
    pose_error_m.push_back((out.vo.T_W_C.translation() - rig.T_W_C_truth->translation()).norm());
  }
}

std::string GlassesStats::Json() const {
  char text[512];
  const auto median = [](const std::vector<double>& v) { return Summarise(v).median_ms; };
  double error_mean = 0;
  for (double e : pose_error_m) error_mean += e;
  if (!pose_error_m.empty()) error_mean /= static_cast<double>(pose_error_m.size());
  std::snprintf(text, sizeof(text),
                "\"pipeline\": {\"frames\": %llu, \"vo_lost\": %llu, \"laser_points\": %llu, "
                "\"strokes\": %llu, \"laser_ms\": %.2f, \"stereo_ms\": %.2f, \"vo_ms\": %.2f, "
                "\"total_ms\": %.2f, \"pose_error_cm_mean\": %.2f, \"pose_error_cm_last\": %.2f}",
                static_cast<unsigned long long>(frames), static_cast<unsigned long long>(vo_lost),
                static_cast<unsigned long long>(laser_points),
                static_cast<unsigned long long>(strokes), median(laser_ms), median(stereo_ms),
                median(vo_ms), median(total_ms), 100 * error_mean,
                pose_error_m.empty() ? 0.0 : 100 * pose_error_m.back());
  return text;
}

std::vector<laser::PointerStroke> GlassesPipeline::Flush() {
  segmenter_.Flush();
  open_stroke_W_.clear();
  return segmenter_.TakeFinished();
}

}  // namespace paintbrush::client
