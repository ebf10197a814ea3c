// Bench suite "sim": how fast the simulators produce data. Stereo: full StreetSimulator::Frame()
// sets (RGB pair, IR pair, ground truth) at the default 640×480 on one core and on all cores, at
// frames spread along the walk. LiDAR: VLP-16 revolutions at 0.2° (28 800 firings) with all
// cores, on a robot driving the office world's path (or, without the office world, a loop along
// the street's walkways).
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "client/sim/lidar_sim.h"
#include "client/sim/street_simulator.h"
#include "client/sim/street_world.h"
#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#if __has_include("client/sim/office_world.h")
#include "client/sim/office_world.h"
#define PAINTBRUSH_SIM_BENCH_OFFICE 1
#endif

namespace paintbrush::bench {
namespace {

using client::sim::LidarSimOptions;
using client::sim::LidarSimulator;
using client::sim::RobotTrajectory;
using client::sim::RobotTrajectoryOptions;
using client::sim::World;

constexpr int kStereoFrames = 20;
constexpr uint32_t kSeed = 1;
// LiDAR scans are timed until both limits are reached (after a warm-up).
constexpr int kMinLidarScans = 100;
constexpr double kMinLidarSeconds = 3.0;

// Sets cv::setNumThreads for a scope and restores the previous count.
class OpenCvThreads {
 public:
  explicit OpenCvThreads(int threads) : previous_(cv::getNumThreads()) {
    if (threads > 0) cv::setNumThreads(threads);
  }
  ~OpenCvThreads() { cv::setNumThreads(previous_); }
  OpenCvThreads(const OpenCvThreads&) = delete;
  OpenCvThreads& operator=(const OpenCvThreads&) = delete;

 private:
  const int previous_;
};

// Seconds per Frame() over `frames` (after one untimed warm-up frame).
DurationSummary TimeStereo(const client::sim::StreetSimulator& sim,
                           const std::vector<uint64_t>& frames, const char* label) {
  (void)sim.Frame(frames.front());
  std::vector<double> ms;
  for (const uint64_t i : frames) {
    Stopwatch watch;
    const client::sim::SimFrame frame = sim.Frame(i);
    ms.push_back(watch.ElapsedMs());
  }
  const DurationSummary summary = Summarise(ms);
  Progress("sim: stereo (%s, %d threads): %zu frames, median %.1f ms, mean %.1f ms\n", label,
           cv::getNumThreads(), summary.count, summary.median_ms, summary.mean_ms);
  return summary;
}

struct LidarSetting {
  World world;
  RobotTrajectory robot;
  bool office = false;
};

Result<LidarSetting> MakeLidarSetting() {
#ifdef PAINTBRUSH_SIM_BENCH_OFFICE
  {
    Result<RobotTrajectory> robot =
        RobotTrajectory::Create(client::sim::OfficeRobotPath(kSeed), RobotTrajectoryOptions{});
    if (robot.ok()) {
      return LidarSetting{client::sim::BuildOfficeWorld(kSeed), std::move(robot).value(), true};
    }
    Progress("sim: office robot path unusable (%s); using the street\n",
             robot.status().ToString().c_str());
  }
#endif
  RobotTrajectoryOptions drive;
  drive.floor_height_m = client::sim::StreetLayout::kPavementHeightM;
  const double y = client::sim::StreetLayout::kWalkY;
  Result<RobotTrajectory> robot =
      RobotTrajectory::Create({{-40, y}, {40, y}, {40, -y}, {-40, -y}}, drive);
  if (!robot.ok()) return robot.status();
  return LidarSetting{client::sim::BuildStreetWorld(kSeed), std::move(robot).value(), false};
}

Result<Metrics> RunSimBench(const SuiteOptions& options) {
  // Stereo.
  Progress("sim: building the street simulation\n");
  Result<std::unique_ptr<client::sim::StreetSimulator>> stereo =
      client::sim::StreetSimulator::Create(client::sim::StreetSimOptions{});
  if (!stereo.ok()) return stereo.status();
  const client::sim::StreetSimulator& sim = **stereo;
  const double loop_frames =
      sim.walk().LoopLengthM() / client::sim::StreetWalk::kMeanSpeedMps * sim.options().rate_hz;
  std::vector<uint64_t> frames;
  for (int k = 0; k < kStereoFrames; ++k) {
    frames.push_back(static_cast<uint64_t>(k * loop_frames / kStereoFrames));
  }
  DurationSummary one_core, all_cores;
  int stereo_threads = 0;
  {
    OpenCvThreads threads(1);
    one_core = TimeStereo(sim, frames, "one core");
  }
  {
    OpenCvThreads threads(options.threads);
    stereo_threads = cv::getNumThreads();
    all_cores = TimeStereo(sim, frames, "all cores");
  }

  // LiDAR.
  Result<LidarSetting> setting = MakeLidarSetting();
  if (!setting.ok()) return setting.status();
  Result<LidarSimulator> lidar = LidarSimulator::Create(LidarSimOptions{});  // 0.2°, 10 Hz
  if (!lidar.ok()) return lidar.status();
  OpenCvThreads threads(options.threads);
  const int lidar_threads = cv::getNumThreads();
  // Scans every 0.7 s of the drive, so that the timing covers the whole loop's variety.
  const uint64_t stride = 7;
  for (uint64_t i = 0; i < 3; ++i) (void)lidar->Scan(setting->world, setting->robot, i, kSeed);
  std::vector<double> lidar_ms;
  double returns = 0, total_ms = 0;
  for (uint64_t n = 0; static_cast<int>(n) < kMinLidarScans || total_ms < kMinLidarSeconds * 1e3;
       ++n) {
    Stopwatch watch;
    const client::sim::SimLidarScan scan =
        lidar->Scan(setting->world, setting->robot, n * stride, kSeed);
    lidar_ms.push_back(watch.ElapsedMs());
    total_ms += lidar_ms.back();
    for (const LidarPoint& p : scan.scan.points) returns += p.range_m > 0;
  }
  const DurationSummary scans = Summarise(lidar_ms);
  Progress("sim: lidar (%s world, %d threads): %zu scans, median %.2f ms, mean %.2f ms\n",
           setting->office ? "office" : "street", lidar_threads, scans.count, scans.median_ms,
           scans.mean_ms);

  return Metrics{
      {"sim_stereo_fps", 1e3 / one_core.mean_ms},
      {"sim_stereo_ms_median", one_core.median_ms},
      {"sim_stereo_fps_all_cores", 1e3 / all_cores.mean_ms},
      {"sim_stereo_threads_all_cores", static_cast<double>(stereo_threads)},
      {"sim_stereo_frames", static_cast<double>(one_core.count)},
      {"sim_stereo_width", static_cast<double>(sim.options().rig.width)},
      {"sim_stereo_height", static_cast<double>(sim.options().rig.height)},
      {"sim_lidar_scans_per_s", 1e3 / scans.mean_ms},
      {"sim_lidar_ms_median", scans.median_ms},
      {"sim_lidar_ms_p95", scans.p95_ms},
      {"sim_lidar_threads", static_cast<double>(lidar_threads)},
      {"sim_lidar_points_per_scan", static_cast<double>(lidar->points_per_scan())},
      {"sim_lidar_returns_per_scan", returns / static_cast<double>(scans.count)},
      {"sim_lidar_scans", static_cast<double>(scans.count)},
      {"sim_lidar_office_world", setting->office ? 1.0 : 0.0},
  };
}

}  // namespace

Suite SimBenchSuite() {
  return {"sim",
          "simulator speed: street stereo sets (640×480), 1 and --threads cores; VLP-16 scans",
          {"threads"},
          RunSimBench};
}

}  // namespace paintbrush::bench
