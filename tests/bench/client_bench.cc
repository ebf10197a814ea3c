// Bench suite "client": per-stage time of the glasses pipeline per 640×480 frame, on 60
// consecutive frames of the simulated street walk (seed 1, the scripted laser pointer on) that
// are rendered before timing. vo_ms: VisualOdometry::Track on the left grey image with the
// simulator's exact depth; laser_ms: StereoLaserTracker::Track on the IR pair. client_total_ms is
// vo_ms + laser_ms for now: the stereo depth stage belongs to another module and is not included.
// Medians over all frames of all passes (--repeat, default 3; each pass starts fresh).
#include <memory>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "client/laser/stereo_laser_tracker.h"
#include "client/sim/street_simulator.h"
#include "client/vo/visual_odometry.h"
#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"

namespace paintbrush::bench {
namespace {

constexpr uint64_t kFirstFrame = 60;  // the first stroke of the script is under way
constexpr int kFrames = 60;

Result<Metrics> RunClientBench(const SuiteOptions& options) {
  client::sim::StreetSimOptions sim_options;
  sim_options.seed = 1;
  Result<std::unique_ptr<client::sim::StreetSimulator>> sim =
      client::sim::StreetSimulator::Create(sim_options);
  if (!sim.ok()) return sim.status();
  struct Input {
    cv::Mat grey, depth_m, ir_left, ir_right;
    Eigen::Isometry3d T_W_C;
    int64_t stamp_ns;
  };
  std::vector<Input> inputs;
  Progress("client: rendering %d frames\n", kFrames);
  for (int n = 0; n < kFrames; ++n) {
    const client::sim::SimFrame frame = (*sim)->Frame(kFirstFrame + n);
    Input input;
    cv::cvtColor(frame.left_bgr, input.grey, cv::COLOR_BGR2GRAY);
    input.depth_m = frame.depth_m;
    input.ir_left = frame.ir_left;
    input.ir_right = frame.ir_right;
    input.T_W_C = frame.T_W_C;
    input.stamp_ns = frame.stamp_ns;
    inputs.push_back(input);
  }
  const PinholeCamera camera = (*sim)->rig().camera();
  const int passes = options.repeat > 0 ? options.repeat : 3;
  std::vector<double> vo_ms, laser_ms, total_ms;
  int lost = 0, dots = 0;
  for (int pass = 0; pass < passes; ++pass) {
    Result<std::unique_ptr<client::vo::VisualOdometry>> vo =
        client::vo::VisualOdometry::Create(camera);
    if (!vo.ok()) return vo.status();
    Result<client::laser::StereoLaserTracker> laser = client::laser::StereoLaserTracker::Create(
        client::laser::StereoGeometry::Rectified(camera, sim_options.rig.baseline_m));
    if (!laser.ok()) return laser.status();
    (*vo)->Reset(inputs.front().T_W_C);
    for (const Input& input : inputs) {
      Stopwatch watch;
      Result<client::vo::VoEstimate> estimate =
          (*vo)->Track(input.grey, input.depth_m, input.stamp_ns);
      const double vo_time = watch.ElapsedMs();
      if (!estimate.ok()) return estimate.status();
      watch.Restart();
      const client::laser::LaserMeasurement m =
          laser->Track(input.ir_left, input.ir_right, estimate->T_W_C, input.stamp_ns);
      const double laser_time = watch.ElapsedMs();
      vo_ms.push_back(vo_time);
      laser_ms.push_back(laser_time);
      total_ms.push_back(vo_time + laser_time);
      lost += estimate->lost;
      dots += m.has_point;
    }
  }
  const DurationSummary vo = Summarise(vo_ms), las = Summarise(laser_ms), total = Summarise(total_ms);
  Progress("client: %d passes × %d frames; %d lost VO frames, %d triangulated dots\n", passes,
           kFrames, lost, dots);
  return Metrics{
      {"vo_ms", vo.median_ms},          {"vo_ms_p95", vo.p95_ms},
      {"laser_ms", las.median_ms},      {"laser_ms_p95", las.p95_ms},
      {"client_total_ms", total.median_ms}, {"frames", static_cast<double>(vo_ms.size())},
  };
}

}  // namespace

Suite ClientBenchSuite() {
  return {"client",
          "glasses pipeline per 640×480 frame: vo_ms, laser_ms, client_total_ms = vo + laser "
          "(the stereo stage is another engineer's and not included yet)",
          {"repeat"},
          RunClientBench};
}

}  // namespace paintbrush::bench
