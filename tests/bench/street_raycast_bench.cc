// Bench suite "raycast_street": TsdfMap::Raycast() on a big outdoor map. Fuses every second frame
// of the simulated street walk (client::sim::StreetSimulator, left camera, ground-truth depth,
// 640×480) into one map, then times raycasts from 30 of those poses spread along the walk.
#include <cstdio>
#include <memory>
#include <vector>

#include "client/sim/street_simulator.h"
#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/map_inputs.h"
#include "tests/bench/view_hashes.h"

namespace paintbrush::bench {
namespace {

constexpr int kFusedFrames = 100;  // frames 0, 2, 4, ...
constexpr int kFrameStride = 2;
constexpr int kRaycastPoses = 30;  // every kFusedFrames / kRaycastPoses-th fused frame's pose
constexpr size_t kMinTimedRaycasts = 90;

Result<Metrics> RunStreetRaycastBench(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Result<std::unique_ptr<client::sim::StreetSimulator>> sim =
      client::sim::StreetSimulator::Create(client::sim::StreetSimOptions{});
  if (!sim.ok()) return sim.status();
  map::TsdfMap map(*map_options);
  std::vector<RgbdFrame> posed;  // the frames whose poses are raycast (images kept for shape)
  for (int k = 0; k < kFusedFrames; ++k) {
    RgbdFrame frame = (*sim)->LeftRgbd(static_cast<uint64_t>(k) * kFrameStride);
    if (Status s = ValidateFrame(frame); !s.ok()) {
      return Status(StatusCode::kUnparsablePayload, "street frame: " + s.message());
    }
    map.Fuse(frame);
    if (k % (kFusedFrames / kRaycastPoses) == 0 &&
        posed.size() < static_cast<size_t>(kRaycastPoses)) {
      posed.push_back(std::move(frame));
    }
  }
  const map::MapStats stats = map.Stats();
  Progress("raycast_street: fused %d frames, %llu leaves, %llu active voxels\n", kFusedFrames,
           static_cast<unsigned long long>(stats.leaf_nodes),
           static_cast<unsigned long long>(stats.active_voxels));

  const int passes = PassesFor(options.repeat, posed.size(), kMinTimedRaycasts);
  const map::RaycastOptions raycast_options;
  std::vector<double> raycast_ms;
  double hit_fraction_sum = 0;
  const std::unique_ptr<ViewHashLog> hashes = ViewHashLog::FromEnvironment("raycast_street");
  for (int pass = 0; pass < passes; ++pass) {
    for (size_t i = 0; i < posed.size(); ++i) {
      const RgbdFrame& frame = posed[i];
      Stopwatch watch;
      const map::RenderedView view = map.Raycast(frame.camera, frame.T_W_C, raycast_options);
      raycast_ms.push_back(watch.ElapsedMs());
      if (hashes != nullptr && pass == 0) {
        hashes->Add(static_cast<int>(i), map, frame.camera, frame.T_W_C, view);
      }
      hit_fraction_sum += view.hit_fraction;
    }
    Progress("raycast_street: pass %d/%d, %zu poses, median so far %.2f ms\n", pass + 1, passes,
             posed.size(), Summarise(raycast_ms).median_ms);
  }
  const DurationSummary raycast = Summarise(raycast_ms);
  const PinholeCamera& camera = posed.front().camera;
  return Metrics{
      {"raycast_street_ms_median", raycast.median_ms},
      {"raycast_street_ms_p95", raycast.p95_ms},
      {"raycast_street_ms_mean", raycast.mean_ms},
      {"leaf_nodes", static_cast<double>(stats.leaf_nodes)},
      {"active_voxels", static_cast<double>(stats.active_voxels)},
      {"hit_fraction_mean", hit_fraction_sum / static_cast<double>(raycast.count)},
      {"frames_fused", static_cast<double>(kFusedFrames)},
      {"raycasts", static_cast<double>(raycast.count)},
      {"width", static_cast<double>(camera.width)},
      {"height", static_cast<double>(camera.height)},
      {"threads", static_cast<double>(EffectiveThreads(map_options->num_threads))},
  };
}

}  // namespace

Suite StreetRaycastBenchSuite() {
  return {"raycast_street",
          "fuse 100 simulated street frames (every 2nd, 640×480), then time Raycast() at 30 poses",
          {"threads", "repeat"},
          RunStreetRaycastBench};
}

}  // namespace paintbrush::bench
