// Eval suite "vo": visual odometry (client/vo) against ground truth.
//  * The simulated street walk of seed 1 (client/sim): 300 m at 15 Hz, every frame, rendered at
//    320×240 (f = 250 px, the default rig scaled by ½ to keep the run short) with the exact depth.
//    vo_drift_percent is the KITTI-style translation error of all 100 m sub-trajectories
//    (starting every 10 frames) divided by 100 m, averaged; vo_rot_deg_per_m the same for the
//    rotation. vo_end_drift_percent is the end-point error over the whole distance walked.
//  * The 7-Scenes frames in rgbd/7scenes-chess-50 (grey from the colour, measured Kinect depth):
//    sevenscenes_rpe_cm / _deg are the RMS per-frame relative pose errors (consecutive frames).
//  * The glasses' own case (vo_stereo_*): the helper's 1 500-frame walk of seed 1 at 640×480 with
//    the glasses pipeline's stereo depth (tests/bench/glasses_walk.h, cached on disk); drift as
//    vo_drift_percent (100 m segments) and the end-point error over the distance walked.
// With --dataset DIR other than the default, only that folder is evaluated: rpe_cm and rpe_deg.
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "client/datasets/seven_scenes.h"
#include "client/sim/street_simulator.h"
#include "client/vo/visual_odometry.h"
#include "common/options.h"
#include "tests/bench/glasses_walk.h"
#include "tests/eval/eval_suites.h"
#include "tests/eval/walk_drift.h"

namespace paintbrush::bench {
namespace {

constexpr double kWalkM = 300.0;
constexpr double kSegmentM = 100.0;
constexpr const char* kDefaultDataset = "rgbd/7scenes-chess-50";

double AngleDeg(const Eigen::Matrix3d& R) { return Eigen::AngleAxisd(R).angle() * 180.0 / M_PI; }

cv::Mat Grey(const cv::Mat& bgr) {
  cv::Mat grey;
  cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
  return grey;
}

struct Trajectory {
  std::vector<Eigen::Isometry3d> truth, estimate;
  int lost = 0;
};

// RMS of the consecutive-frame relative pose errors: (cm, deg).
std::pair<double, double> RelativePoseError(const Trajectory& t) {
  double sum_t = 0, sum_r = 0;
  int n = 0;
  for (size_t i = 1; i < t.truth.size(); ++i) {
    const Eigen::Isometry3d gt = t.truth[i - 1].inverse() * t.truth[i];
    const Eigen::Isometry3d est = t.estimate[i - 1].inverse() * t.estimate[i];
    const Eigen::Isometry3d error = gt.inverse() * est;
    sum_t += error.translation().squaredNorm();
    sum_r += std::pow(AngleDeg(error.linear()), 2);
    ++n;
  }
  if (n == 0) return {NAN, NAN};
  return {100.0 * std::sqrt(sum_t / n), std::sqrt(sum_r / n)};
}

Result<Trajectory> RunSevenScenes(const std::string& dir) {
  Result<std::unique_ptr<client::datasets::SevenScenesReader>> source =
      client::datasets::SevenScenesReader::Open(dir);
  if (!source.ok()) return source.status();
  Result<std::unique_ptr<client::vo::VisualOdometry>> vo =
      client::vo::VisualOdometry::Create((*source)->camera());
  if (!vo.ok()) return vo.status();
  Trajectory trajectory;
  bool first = true;
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = (*source)->Next();
    if (!frame.ok()) return frame.status();
    if (first) (*vo)->Reset(frame->T_W_C);
    first = false;
    Result<client::vo::VoEstimate> estimate =
        (*vo)->Track(Grey(frame->colour_bgr), frame->depth_m, frame->stamp_ns);
    if (!estimate.ok()) return estimate.status();
    trajectory.truth.push_back(frame->T_W_C);
    trajectory.estimate.push_back(estimate->T_W_C);
    trajectory.lost += estimate->lost;
  }
  Progress("vo: %s: %zu frames, %d lost\n", dir.c_str(), trajectory.truth.size(), trajectory.lost);
  return trajectory;
}

Result<Metrics> RunVoEval(const SuiteOptions& options) {
  if (!options.dataset_dir.empty() && options.dataset_dir != DataPath(kDefaultDataset)) {
    Result<Trajectory> t = RunSevenScenes(options.dataset_dir);
    if (!t.ok()) return t.status();
    const auto [cm, deg] = RelativePoseError(*t);
    return Metrics{{"rpe_cm", cm},
                   {"rpe_deg", deg},
                   {"frames", static_cast<double>(t->truth.size())},
                   {"lost_frames", static_cast<double>(t->lost)}};
  }

  // The simulated walk.
  client::sim::StreetSimOptions sim_options;
  sim_options.seed = 1;
  sim_options.rig.width = 320;
  sim_options.rig.height = 240;
  sim_options.rig.focal_px = 250;
  Result<std::unique_ptr<client::sim::StreetSimulator>> sim =
      client::sim::StreetSimulator::Create(sim_options);
  if (!sim.ok()) return sim.status();
  Result<std::unique_ptr<client::vo::VisualOdometry>> vo =
      client::vo::VisualOdometry::Create((*sim)->rig().camera());
  if (!vo.ok()) return vo.status();
  Trajectory walk;
  std::vector<double> distance;  // walked up to frame i
  double walked = 0;
  for (uint64_t i = 0; walked < kWalkM; ++i) {
    const RgbdFrame frame = (*sim)->LeftRgbd(i);
    if (i == 0) (*vo)->Reset(frame.T_W_C);
    Result<client::vo::VoEstimate> estimate =
        (*vo)->Track(Grey(frame.colour_bgr), frame.depth_m, frame.stamp_ns);
    if (!estimate.ok()) return estimate.status();
    if (!walk.truth.empty())
      walked += (frame.T_W_C.translation() - walk.truth.back().translation()).norm();
    walk.truth.push_back(frame.T_W_C);
    walk.estimate.push_back(estimate->T_W_C);
    distance.push_back(walked);
    walk.lost += estimate->lost;
    if (i % 500 == 0) Progress("vo: walk frame %lu, %.0f m\n", i, walked);
  }
  const WalkDrift drift = DriftOf(walk.truth, walk.estimate, distance, kSegmentM);
  const double end_error =
      (walk.estimate.back().translation() - walk.truth.back().translation()).norm();
  Progress("vo: walk: %zu frames, %.1f m, %d lost, end error %.2f m\n", walk.truth.size(), walked,
           walk.lost, end_error);

  Result<Trajectory> scenes =
      RunSevenScenes(options.dataset_dir.empty() ? DataPath(kDefaultDataset) : options.dataset_dir);
  if (!scenes.ok()) return scenes.status();
  const auto [cm, deg] = RelativePoseError(*scenes);

  // The glasses' own case: stereo depth at 640×480 on the helper's walk.
  Result<std::unique_ptr<GlassesWalk>> glasses = GlassesWalk::Open();
  if (!glasses.ok()) return glasses.status();
  const WalkDrift stereo = DriftOf((*glasses)->true_poses(), (*glasses)->estimated_poses(),
                                   (*glasses)->walked_m(), kSegmentM);
  const auto stereo_lost = std::count((*glasses)->lost().begin(), (*glasses)->lost().end(), true);
  Progress("vo: glasses walk: %d frames, %.1f m, %ld lost, end drift %.3f %%\n", (*glasses)->size(),
           (*glasses)->walked_m().back(), static_cast<long>(stereo_lost), stereo.end_drift_percent);
  return Metrics{
      {"vo_drift_percent", drift.drift_percent},
      {"vo_rot_deg_per_m", drift.rot_deg_per_m},
      {"vo_end_drift_percent", drift.end_drift_percent},
      {"vo_walk_m", walked},
      {"vo_walk_frames", static_cast<double>(walk.truth.size())},
      {"vo_walk_lost_frames", static_cast<double>(walk.lost)},
      {"sevenscenes_rpe_cm", cm},
      {"sevenscenes_rpe_deg", deg},
      {"sevenscenes_frames", static_cast<double>(scenes->truth.size())},
      {"sevenscenes_lost_frames", static_cast<double>(scenes->lost)},
      {"vo_stereo_drift_percent", stereo.drift_percent},
      {"vo_stereo_rot_deg_per_m", stereo.rot_deg_per_m},
      {"vo_stereo_end_drift_percent", stereo.end_drift_percent},
      {"vo_stereo_walk_m", (*glasses)->walked_m().back()},
      {"vo_stereo_walk_frames", static_cast<double>((*glasses)->size())},
      {"vo_stereo_lost_frames", static_cast<double>(stereo_lost)},
  };
}

}  // namespace

Suite VoEvalSuite() {
  return {"vo",
          "visual odometry: drift on a 300 m simulated walk (320×240, every frame, exact depth), "
          "on the glasses' 1500-frame walk (640×480, stereo depth) and per-frame RPE on 7-Scenes; "
          "--dataset other than the default: RPE of that folder "
          "only",
          {"dataset"},
          RunVoEval};
}

}  // namespace paintbrush::bench
