// Bench suite "street": the product's own workload. The helper's 1 500-frame walk of seed 1
// (100 s, 640×480) through the glasses pipeline's stereo depth and VO pose (tests/bench/
// glasses_walk.h, cached on disk) into one map: every Fuse() timed, and a Raycast() at the VO
// pose every kTruthEvery-th frame (the helper's view). Growth compares the late walk with the
// early one; memory is the map's at the end, per 100 m of true distance walked.
#include <sys/resource.h>

#include <algorithm>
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

// CPU time of the whole process (all threads), ms: under a load from other processes wall time
// says little, CPU time still compares runs.
double ProcessCpuMs() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  const auto ms = [](const timeval& t) { return t.tv_sec * 1e3 + t.tv_usec * 1e-3; };
  return ms(usage.ru_utime) + ms(usage.ru_stime);
}

// The work behind the timings, summed over the walk (printed to stderr with the progress).
struct WalkWork {
  map::FusionSummary fused;
  map::RaycastWork cast;
  double fuse_cpu_ms = 0, raycast_cpu_ms = 0;

  void Add(const map::FusionSummary& s) {
    fused.leaves_touched += s.leaves_touched;
    fused.leaves_allocated += s.leaves_allocated;
    fused.voxels_updated += s.voxels_updated;
    fused.allocate_ms += s.allocate_ms;
    fused.integrate_ms += s.integrate_ms;
  }
  void Add(const map::RaycastWork& w) {
    cast.rays_marched += w.rays_marched;
    cast.rays_refined += w.rays_refined;
    cast.rays_interpolated += w.rays_interpolated;
    cast.march_steps += w.march_steps;
    cast.bounds_ms += w.bounds_ms;
  }
  void Print(int fuses, int raycasts) const {
    const double f = std::max(fuses, 1), r = std::max(raycasts, 1);
    Progress(
        "street:   per fuse: %.0f leaves (%.0f new), %.0f voxels updated, %.1f ms allocate, "
        "%.1f ms integrate, %.1f ms CPU\n",
        fused.leaves_touched / f, fused.leaves_allocated / f, fused.voxels_updated / f,
        fused.allocate_ms / f, fused.integrate_ms / f, fuse_cpu_ms / f);
    Progress(
        "street:   per raycast: %.0f marched, %.0f refined, %.0f interpolated, %.0f steps, "
        "%.1f ms bounds (CPU), %.1f ms CPU\n",
        cast.rays_marched / r, cast.rays_refined / r, cast.rays_interpolated / r,
        cast.march_steps / r, cast.bounds_ms / r, raycast_cpu_ms / r);
  }
};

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
  // A shorter walk has its own cache (keyed by its length): its frames are the long walk's first.
  Result<std::unique_ptr<GlassesWalk>> walk = GlassesWalk::Open(
      1, options.frames > 0 ? std::min(options.frames, kGlassesWalkFrames) : kGlassesWalkFrames);
  if (!walk.ok()) return walk.status();
  Progress("street: %s\n", (*walk)->describe().c_str());
  ConfigureForWalk(**walk, &*map_options);

  map::TsdfMap map(*map_options);
  const map::RaycastOptions raycast_options;
  Timed fuse, raycast;
  Timed fuse_cpu, raycast_cpu;  // the same calls' process CPU time (for growth under load)
  WalkWork work;
  int fused = 0, lost = 0;
  const int frames = (*walk)->size();
  for (int i = 0; i < frames; ++i) {
    Result<GlassesWalkFrame> frame = (*walk)->Frame(i);
    if (!frame.ok()) return frame.status();
    if (frame->lost) {
      ++lost;
      continue;
    }
    double cpu = ProcessCpuMs();
    Stopwatch watch;
    work.Add(map.Fuse(frame->frame));
    fuse.Add(i, watch.ElapsedMs());
    fuse_cpu.Add(i, ProcessCpuMs() - cpu);
    work.fuse_cpu_ms += fuse_cpu.all.back();
    ++fused;
    if (i % kTruthEvery == 0) {
      cpu = ProcessCpuMs();
      watch.Restart();
      work.Add(map.Raycast(frame->frame.camera, frame->frame.T_W_C, raycast_options).work);
      raycast.Add(i, watch.ElapsedMs());
      raycast_cpu.Add(i, ProcessCpuMs() - cpu);
      work.raycast_cpu_ms += raycast_cpu.all.back();
    }
    if (i % 100 == 0) {
      Progress("street: frame %d, %.0f m, fuse median %.1f ms, raycast median %.1f ms\n", i,
               frame->walked_m, Summarise(fuse.all).median_ms, Summarise(raycast.all).median_ms);
      work.Print(fused, static_cast<int>(raycast.all.size()));
    }
  }
  work.Print(fused, static_cast<int>(raycast.all.size()));
  Progress(
      "street: CPU time per call, median: fuse %.1f ms, raycast %.1f ms; growth: fuse %.3f, "
      "raycast %.3f\n",
      Summarise(fuse_cpu.all).median_ms, Summarise(raycast_cpu.all).median_ms, fuse_cpu.Growth(),
      raycast_cpu.Growth());
  const map::MapStats stats = map.Stats();
  const map::MapMemory memory = map.MemoryBreakdown();
  const uint64_t leaf_bytes = memory.tsdf.leaf_bytes + memory.weight.leaf_bytes +
                              memory.colour.leaf_bytes + memory.labels.leaf_bytes;
  const double walked = frames > 0 ? (*walk)->walked_m()[frames - 1] : 0.0;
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
          {"threads", "frames"},
          RunStreetBench};
}

}  // namespace paintbrush::bench
