// Bench suite "fusion": every TsdfMap::Fuse() of a 7-Scenes sequence, over a fresh map per pass.
#include <cstdio>

#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/map_inputs.h"

namespace paintbrush::bench {
namespace {

// A 50-frame recording is replayed until at least this many fusions are timed.
constexpr size_t kMinTimedFusions = 150;

Result<Metrics> RunFusionBench(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Progress("fusion: loading %s\n", options.dataset_dir.c_str());
  Result<std::vector<RgbdFrame>> frames = LoadSevenScenesFrames(options.dataset_dir);
  if (!frames.ok()) return frames.status();
  const int passes = PassesFor(options.repeat, frames->size(), kMinTimedFusions);

  std::vector<double> fuse_ms, allocate_ms, integrate_ms;
  fuse_ms.reserve(passes * frames->size());
  map::MapStats stats;
  for (int pass = 0; pass < passes; ++pass) {
    // A fresh map each pass, so that every pass times the same work (allocation included).
    map::TsdfMap map(*map_options);
    for (const RgbdFrame& frame : *frames) {
      Stopwatch watch;
      const map::FusionSummary summary = map.Fuse(frame);
      fuse_ms.push_back(watch.ElapsedMs());
      allocate_ms.push_back(summary.allocate_ms);
      integrate_ms.push_back(summary.integrate_ms);
    }
    stats = map.Stats();
    Progress("fusion: pass %d/%d, %zu frames, median so far %.2f ms\n", pass + 1, passes,
             frames->size(), Summarise(fuse_ms).median_ms);
  }

  const DurationSummary fuse = Summarise(fuse_ms);
  return Metrics{
      {"fusion_ms_median", fuse.median_ms},
      {"fusion_ms_p95", fuse.p95_ms},
      {"fusion_ms_mean", fuse.mean_ms},
      {"fusion_allocate_ms_median", Summarise(allocate_ms).median_ms},
      {"fusion_integrate_ms_median", Summarise(integrate_ms).median_ms},
      {"active_voxels", static_cast<double>(stats.active_voxels)},
      {"leaf_nodes", static_cast<double>(stats.leaf_nodes)},
      {"bytes_per_voxel", BytesPerVoxel(stats)},
      {"frames", static_cast<double>(frames->size())},
      {"fusions", static_cast<double>(fuse.count)},
      {"threads", static_cast<double>(EffectiveThreads(map_options->num_threads))},
  };
}

}  // namespace

Suite FusionBenchSuite() {
  return {"fusion",
          "time every Fuse() of a 7-Scenes folder (4 cm voxels), ≥150 over fresh maps",
          {"dataset", "threads", "repeat"},
          RunFusionBench};
}

}  // namespace paintbrush::bench
