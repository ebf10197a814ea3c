// Bench suite "street": the product's own workload. The helper's 1 500-frame walk of seed 1
// (100 s, 640×480) through the glasses pipeline's stereo depth and VO pose (tests/bench/
// glasses_walk.h, cached on disk) into one map: every Fuse() timed, and a Raycast() at the VO
// pose every kTruthEvery-th frame (the helper's view). Growth compares the late walk with the
// early one; memory is the map's at the end, per 100 m of true distance walked.
#include <cstdint>
#include <memory>
#include <vector>

#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/glasses_walk.h"
#include "tests/bench/map_inputs.h"

namespace paintbrush::bench {
namespace {

// Growth: median over the late frames divided by the median over the early ones.
constexpr int kEarlyFirst = 150, kEarlyLast = 450;
constexpr int kLateFirst = 1200, kLateLast = 1500;
constexpr double kMiB = 1024.0 * 1024.0;

double Percent(uint64_t part, uint64_t whole) {
  return whole == 0 ? 0.0 : 100.0 * static_cast<double>(part) / static_cast<double>(whole);
}

struct Timed {
  std::vector<double> all, early, late;

  void Add(int frame, double ms) {
    all.push_back(ms);
    if (frame >= kEarlyFirst && frame < kEarlyLast) early.push_back(ms);
    if (frame >= kLateFirst && frame < kLateLast) late.push_back(ms);
  }
  double Growth() const {
    const double before = Summarise(early).median_ms;
    return before > 0 ? Summarise(late).median_ms / before : 0.0;
  }
};

Result<Metrics> RunStreetBench(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Result<std::unique_ptr<GlassesWalk>> walk = GlassesWalk::Open();
  if (!walk.ok()) return walk.status();
  Progress("street: %s\n", (*walk)->describe().c_str());
  ConfigureForWalk(**walk, &*map_options);

  map::TsdfMap map(*map_options);
  const map::RaycastOptions raycast_options;
  Timed fuse, raycast;
  int fused = 0, lost = 0;
  for (int i = 0; i < (*walk)->size(); ++i) {
    Result<GlassesWalkFrame> frame = (*walk)->Frame(i);
    if (!frame.ok()) return frame.status();
    if (frame->lost) {
      ++lost;
      continue;
    }
    Stopwatch watch;
    map.Fuse(frame->frame);
    fuse.Add(i, watch.ElapsedMs());
    ++fused;
    if (i % kTruthEvery == 0) {
      watch.Restart();
      map.Raycast(frame->frame.camera, frame->frame.T_W_C, raycast_options);
      raycast.Add(i, watch.ElapsedMs());
    }
    if (i % 100 == 0) {
      Progress("street: frame %d, %.0f m, fuse median %.1f ms, raycast median %.1f ms\n", i,
               frame->walked_m, Summarise(fuse.all).median_ms, Summarise(raycast.all).median_ms);
    }
  }
  const map::MapStats stats = map.Stats();
  const map::MapMemory memory = map.MemoryBreakdown();
  const uint64_t leaf_bytes = memory.tsdf.leaf_bytes + memory.weight.leaf_bytes +
                              memory.colour.leaf_bytes + memory.labels.leaf_bytes;
  const double walked = (*walk)->walked_m().back();
  const double resident_mib = static_cast<double>(stats.memory_bytes) / kMiB;
  const DurationSummary fuse_summary = Summarise(fuse.all);
  const DurationSummary raycast_summary = Summarise(raycast.all);
  return Metrics{
      {"street_fuse_ms_median", fuse_summary.median_ms},
      {"street_fuse_ms_p95", fuse_summary.p95_ms},
      {"street_raycast_ms_median", raycast_summary.median_ms},
      {"street_raycast_ms_p95", raycast_summary.p95_ms},
      {"street_fuse_growth", fuse.Growth()},
      {"street_raycast_growth", raycast.Growth()},
      {"street_resident_mib", resident_mib},
      {"street_mib_per_100m", walked > 0 ? 100.0 * resident_mib / walked : 0.0},
      {"street_active_voxels", static_cast<double>(stats.active_voxels)},
      {"street_bytes_per_voxel", BytesPerVoxel(stats)},
      {"street_walk_m", walked},
      {"street_leaf_nodes", static_cast<double>(stats.leaf_nodes)},
      {"street_tsdf_mib", static_cast<double>(memory.tsdf.bytes()) / kMiB},
      {"street_weight_mib", static_cast<double>(memory.weight.bytes()) / kMiB},
      {"street_colour_mib", static_cast<double>(memory.colour.bytes()) / kMiB},
      {"street_label_mib", static_cast<double>(memory.labels.bytes()) / kMiB},
      {"street_leaf_mib", static_cast<double>(leaf_bytes) / kMiB},
      {"street_node_mib", static_cast<double>(memory.bytes() - leaf_bytes) / kMiB},
      {"street_inactive_voxel_percent",
       Percent(memory.allocated_voxels - memory.active_voxels, memory.allocated_voxels)},
      {"street_low_weight_voxel_percent", Percent(memory.low_weight_voxels, memory.active_voxels)},
      {"street_empty_leaf_percent", Percent(memory.empty_leaves, memory.tsdf.leaves)},
      {"street_free_leaf_percent", Percent(memory.free_leaves, memory.tsdf.leaves)},
      {"street_surface_leaf_percent", Percent(memory.surface_leaves, memory.tsdf.leaves)},
      {"street_frames_fused", static_cast<double>(fused)},
      {"street_lost_frames", static_cast<double>(lost)},
      {"street_raycasts", static_cast<double>(raycast_summary.count)},
      {"threads", static_cast<double>(EffectiveThreads(map_options->num_threads))},
  };
}

}  // namespace

Suite StreetBenchSuite() {
  return {"street",
          "the helper's 1500-frame street walk (glasses stereo depth and VO pose, 640×480, cached "
          "on disk) into one map: Fuse() per frame, Raycast() every 10th, growth and memory",
          {"threads"},
          RunStreetBench};
}

}  // namespace paintbrush::bench
