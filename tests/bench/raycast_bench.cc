// Bench suite "raycast": TsdfMap::Raycast() from every frame's pose of a fused 7-Scenes sequence.
#include <algorithm>
#include <cstdio>
#include <memory>

#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/map_inputs.h"
#include "tests/bench/view_hashes.h"

namespace paintbrush::bench {
namespace {

// Passes over the poses until at least this many raycasts are timed.
constexpr size_t kMinTimedRaycasts = 150;

Result<Metrics> RunRaycastBench(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Progress("raycast: loading %s\n", options.dataset_dir.c_str());
  Result<std::vector<RgbdFrame>> frames = LoadSevenScenesFrames(options.dataset_dir);
  if (!frames.ok()) return frames.status();
  map::TsdfMap map(*map_options);
  for (const RgbdFrame& frame : *frames) map.Fuse(frame);
  const map::MapStats stats = map.Stats();
  Progress("raycast: fused %zu frames, %llu active voxels\n", frames->size(),
           static_cast<unsigned long long>(stats.active_voxels));

  const int passes = PassesFor(options.repeat, frames->size(), kMinTimedRaycasts);
  const map::RaycastOptions raycast_options;
  std::vector<double> raycast_ms;
  raycast_ms.reserve(passes * frames->size());
  double hit_fraction_sum = 0;
  // Rays by how their crossing was found, over the timed raycasts.
  double rays_marched = 0, rays_refined = 0, rays_interpolated = 0;
  // What the marched and refined rays cost: nearest-voxel steps, trilinear samples and the
  // samples that had to read their cell's voxels.
  double march_steps = 0, trilinear_samples = 0, cell_fetches = 0;
  const std::unique_ptr<ViewHashLog> hashes = ViewHashLog::FromEnvironment("raycast");
  for (int pass = 0; pass < passes; ++pass) {
    for (size_t i = 0; i < frames->size(); ++i) {
      const RgbdFrame& frame = (*frames)[i];
      // The frame's own camera: 640×480 for 7-Scenes.
      Stopwatch watch;
      const map::RenderedView view = map.Raycast(frame.camera, frame.T_W_C, raycast_options);
      raycast_ms.push_back(watch.ElapsedMs());
      if (hashes != nullptr && pass == 0) {
        hashes->Add(static_cast<int>(i), map, frame.camera, frame.T_W_C, view);
      }
      hit_fraction_sum += view.hit_fraction;
      const map::RaycastWork& work = view.work;
      rays_marched += static_cast<double>(work.rays_marched);
      rays_refined += static_cast<double>(work.rays_refined);
      rays_interpolated += static_cast<double>(work.rays_interpolated);
      march_steps += static_cast<double>(work.march_steps);
      trilinear_samples += static_cast<double>(work.trilinear_samples);
      cell_fetches += static_cast<double>(work.cell_fetches);
    }
    Progress("raycast: pass %d/%d, %zu poses, median so far %.2f ms\n", pass + 1, passes,
             frames->size(), Summarise(raycast_ms).median_ms);
  }

  const DurationSummary raycast = Summarise(raycast_ms);
  const PinholeCamera& camera = frames->front().camera;
  const double pixels = static_cast<double>(raycast.count) * camera.width * camera.height;
  return Metrics{
      {"raycast_ms_median", raycast.median_ms},
      {"raycast_ms_p95", raycast.p95_ms},
      {"raycast_ms_mean", raycast.mean_ms},
      {"active_voxels", static_cast<double>(stats.active_voxels)},
      {"bytes_per_voxel", BytesPerVoxel(stats)},
      {"hit_fraction_mean", hit_fraction_sum / static_cast<double>(raycast.count)},
      {"marched_ray_fraction", rays_marched / pixels},
      {"refined_ray_fraction", rays_refined / pixels},
      {"interpolated_ray_fraction", rays_interpolated / pixels},
      {"steps_per_marched_ray", march_steps / std::max(1.0, rays_marched)},
      {"trilinear_samples_per_ray", trilinear_samples / pixels},
      {"cell_fetch_fraction", cell_fetches / std::max(1.0, trilinear_samples)},
      {"frames", static_cast<double>(frames->size())},
      {"raycasts", static_cast<double>(raycast.count)},
      {"width", static_cast<double>(camera.width)},
      {"height", static_cast<double>(camera.height)},
      {"threads", static_cast<double>(EffectiveThreads(map_options->num_threads))},
  };
}

}  // namespace

Suite RaycastBenchSuite() {
  return {"raycast",
          "fuse a 7-Scenes folder, then time Raycast() at every frame's pose (≥150, 640×480)",
          {"dataset", "threads", "repeat"},
          RunRaycastBench};
}

}  // namespace paintbrush::bench
