// Bench suite "objects": all three structural object detectors (common/objects/, the options of
// deploy/objects.pbtxt) on full 360° VLP-16 scans of the simulated office, from poses spread over
// the robot's loop: 0.1° steps (57 600 firings, the resolution of Table 2's Hr).
//   detect_ms_per_scan: mean time from the scan's points to every detector's detections (the
//     level cloud is built inside the timing), the detectors side by side on the pool.
//   detect_ms_sequential: the same with the detectors one after the other on one thread.
#include <opencv2/core.hpp>
#include <vector>

#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "common/objects/detector_options.h"
#include "common/objects/object_detectors.h"
#include "common/options.h"
#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"

namespace paintbrush::bench {
namespace {

namespace sim = client::sim;
constexpr uint32_t kSeed = 1;
constexpr int kScans = 60;
constexpr int kPasses = 5;

// Sets cv::setNumThreads for a scope (0: leave it) and restores the previous count.
class PoolThreads {
 public:
  explicit PoolThreads(int threads) : previous_(cv::getNumThreads()) {
    if (threads > 0) cv::setNumThreads(threads);
  }
  ~PoolThreads() { cv::setNumThreads(previous_); }
  PoolThreads(const PoolThreads&) = delete;
  PoolThreads& operator=(const PoolThreads&) = delete;

 private:
  const int previous_;
};

// Mean and p95 of detecting on every scan, kPasses times.
DurationSummary TimeDetect(const objects::ObjectDetectors& detectors,
                           const std::vector<LidarScan>& scans, float mount, size_t* found) {
  std::vector<double> ms;
  *found = 0;
  for (int pass = 0; pass < kPasses; ++pass) {
    for (const LidarScan& scan : scans) {
      Stopwatch watch;
      const std::vector<objects::Detection> d =
          detectors.Detect(objects::MakeLevelCloud(scan, mount));
      ms.push_back(watch.ElapsedMs());
      if (pass == 0) *found += d.size();
    }
  }
  return Summarise(ms);
}

Result<Metrics> RunObjectsBench(const SuiteOptions& options) {
  Result<proto::ObjectsOptions> detector_options =
      objects::LoadObjectsOptions(ProjectRoot() + "/deploy/objects.pbtxt");
  if (!detector_options.ok()) return detector_options.status();
  sim::LidarSimOptions lidar_options;
  lidar_options.azimuth_step_deg = 0.1;
  lidar_options.rate_hz = 5;
  Result<sim::LidarSimulator> lidar = sim::LidarSimulator::Create(lidar_options);
  if (!lidar.ok()) return lidar.status();
  Result<sim::RobotTrajectory> robot = sim::RobotTrajectory::Create(sim::OfficeRobotPath(kSeed));
  if (!robot.ok()) return robot.status();
  const sim::World world = sim::BuildOfficeWorld(kSeed);
  const double period_scans = robot->LoopPeriodS() * lidar_options.rate_hz;
  std::vector<LidarScan> scans;
  for (int k = 0; k < kScans; ++k) {
    const auto index = static_cast<uint64_t>(k * period_scans / kScans);
    scans.push_back(lidar->Scan(world, *robot, index, kSeed).scan);
  }
  Progress("objects: %d office scans simulated\n", kScans);
  const float mount = static_cast<float>(lidar_options.mount_height_m);
  PoolThreads threads(options.threads);
  const int pool_threads = cv::getNumThreads();
  size_t found = 0;
  Result<objects::ObjectDetectors> parallel = objects::ObjectDetectors::Create(*detector_options);
  if (!parallel.ok()) return parallel.status();
  const DurationSummary side_by_side = TimeDetect(*parallel, scans, mount, &found);
  detector_options->set_parallel(false);
  Result<objects::ObjectDetectors> sequential = objects::ObjectDetectors::Create(*detector_options);
  if (!sequential.ok()) return sequential.status();
  size_t found_sequential = 0;
  const DurationSummary one_thread = TimeDetect(*sequential, scans, mount, &found_sequential);
  if (found != found_sequential) {
    return Status(StatusCode::kInternal, "parallel and sequential detections differ");
  }
  return Metrics{{"detect_ms_per_scan", side_by_side.mean_ms},
                 {"detect_ms_p95", side_by_side.p95_ms},
                 {"detect_ms_sequential", one_thread.mean_ms},
                 {"detect_threads", static_cast<double>(pool_threads)},
                 {"points_per_scan", static_cast<double>(lidar->points_per_scan())},
                 {"detections_per_scan", static_cast<double>(found) / kScans},
                 {"scans", static_cast<double>(side_by_side.count)}};
}

}  // namespace

Suite ObjectsBenchSuite() {
  return {"objects",
          "people, chair and door detectors together on 360° VLP-16 scans of the simulated office",
          {"threads"},
          RunObjectsBench};
}

}  // namespace paintbrush::bench
