// The helper's street walk as the glasses see it, for the street suites of paintbrush-bench and
// paintbrush-eval: the simulated street of seed 1 (client/sim), 640×480, every frame for
// kGlassesWalkFrames frames, through the glasses pipeline (client/glasses_pipeline.h: laser
// tracker, support-point stereo with the laser prior, visual odometry). What comes out per frame
// (the stereo depth, the colour, the VO pose, the true pose, and on every kTruthEvery-th frame the
// simulator's exact depth and classes at the true pose) is computed once and cached on disk, so
// that the suites time and score the map, not the client.
//
// The cache: the folder $PAINTBRUSH_STREET_CACHE (default $HOME/.cache/paintbrush), in it
// street_walk_seed<S>_<W>x<H>_<N>[_<ISA>]/ (the ISA of a native build: its floating-point results
// differ) with one folder per frame's images and poses.txt. It is
// recomputed when its key (format version, simulator and pipeline settings, frame count) differs
// or when the first kSpotCheckFrames frames, run afresh through the pipeline, do not give the
// cached depth and poses bit for bit (a change in the simulator, stereo or odometry code).
// PAINTBRUSH_STREET_CACHE=off computes the walk in memory, caching nothing.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "common/rgbd_frame.h"
#include "common/status.h"
#include "server/map/tsdf_map.h"

namespace paintbrush::bench {

constexpr int kGlassesWalkFrames = 1500;  // 100 s of walk at 15 Hz
constexpr int kTruthEvery = 10;           // frames with the simulator's exact depth and classes
constexpr int kSpotCheckFrames = 4;       // recomputed to check that the cache is current
// The glasses' disparity noise (px) as the map's noise model assumes it: σz = σd · z² / (f·B).
constexpr double kGlassesDisparitySigmaPx = 0.25;

// One frame of the walk.
struct GlassesWalkFrame {
  // Stereo depth, colour and the VO pose (the frame the client sends); lost: VO found no pose,
  // the frame is not fused.
  RgbdFrame frame;
  bool lost = false;
  Eigen::Isometry3d T_W_C_truth = Eigen::Isometry3d::Identity();
  double walked_m = 0;  // true distance walked up to this frame
  // Every kTruthEvery-th frame: the exact depth (CV_32FC1, 0 = sky) and class ids (CV_8UC1,
  // client::sim::World class ids) of the left camera at the true pose; empty otherwise.
  cv::Mat truth_depth_m;
  cv::Mat truth_class;
};

// The walk's frames in order, read from the cache (or computed, then cached). NOT thread safe.
class GlassesWalk {
 public:
  // Opens (checking or building) the cache. Errors: the simulator or pipeline failed, or the
  // cache folder cannot be written.
  static Result<std::unique_ptr<GlassesWalk>> Open(uint32_t seed = 1,
                                                   int frames = kGlassesWalkFrames);
  ~GlassesWalk();

  int size() const { return frames_; }
  // Frame i of the walk (0 ≤ i < size()); UNPARSABLE_PAYLOAD naming the file for an unreadable
  // cache.
  Result<GlassesWalkFrame> Frame(int i) const;
  // Class name of a class id of truth_class.
  std::string ClassName(uint32_t class_id) const;
  // Poses of every frame (cheap: no images): VO (lost frames keep the last pose), truth, and the
  // distance walked.
  const std::vector<Eigen::Isometry3d>& estimated_poses() const { return estimated_; }
  const std::vector<Eigen::Isometry3d>& true_poses() const { return truth_; }
  const std::vector<double>& walked_m() const { return walked_; }
  const std::vector<bool>& lost() const { return lost_; }
  const std::string& describe() const { return describe_; }
  double baseline_m() const;  // of the stereo rig
  // The map's noise model for this rig: kGlassesDisparitySigmaPx / (f·B), 1/m.
  double depth_sigma_per_m2() const;

 private:
  struct Impl;
  GlassesWalk(int frames, std::unique_ptr<Impl> impl);
  Status Load();

  const int frames_;
  std::unique_ptr<Impl> impl_;
  std::vector<Eigen::Isometry3d> estimated_, truth_;
  std::vector<double> walked_;
  std::vector<bool> lost_;
  std::string describe_;
};

// The map as the glasses' server is configured for this walk: it knows the stereo's uncertainty
// and carves free space.
inline void ConfigureForWalk(const GlassesWalk& walk, map::TsdfMapOptions* map_options) {
  map_options->depth_sigma_per_m2 = walk.depth_sigma_per_m2();
  map_options->carve_free_space = true;
}

}  // namespace paintbrush::bench
