// Bench suite "street_paged": the helper's street walk three times as long, under a resident-memory
// cap. The cached 1 500-frame walk is walked there, back and there again (4 500 frames) into one
// map with max_resident_mib = kCapMiB: after every Fuse() the blocks farthest from the walker go
// to disk (EnforceResidentCap), and before every view the blocks within the useful range come
// back (PageInNear). Reports the resident memory after every frame against the cap, paging
// counts, times, and the view at the start of the walk once the walker is back there, against
// the same view of a map that never paged (fused from the first pass alone, as the paged map is
// at that moment).
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <unistd.h>

#include <opencv2/core.hpp>

#include "common/stage_timer.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/glasses_walk.h"
#include "tests/bench/map_inputs.h"

namespace paintbrush::bench {
namespace {

constexpr double kCapMiB = 128;
constexpr int kPasses = 3;  // there, back, there
constexpr double kMiB = 1024.0 * 1024.0;

// Frame index of step s of the walk there and back: forward on even passes, backward on odd ones.
int FrameOfStep(int step, int frames) {
  const int pass = step / frames, i = step % frames;
  return pass % 2 == 0 ? i : frames - 1 - i;
}

// Pixels of two depth images that agree to the voxel (both empty, or both within one voxel).
double AgreeingPercent(const cv::Mat& a, const cv::Mat& b, double voxel, double* max_diff_m) {
  size_t agree = 0, total = 0;
  *max_diff_m = 0;
  for (int v = 0; v < a.rows; ++v) {
    for (int u = 0; u < a.cols; ++u) {
      const float da = a.at<float>(v, u), db = b.at<float>(v, u);
      if (da == 0 && db == 0) continue;
      ++total;
      const double diff = (da == 0 || db == 0) ? 1e9 : std::abs(da - db);
      if (diff <= voxel) ++agree;
      if (da != 0 && db != 0) *max_diff_m = std::max(*max_diff_m, diff);
    }
  }
  return total == 0 ? 0.0 : 100.0 * static_cast<double>(agree) / static_cast<double>(total);
}

struct PagedRun {
  std::vector<double> fuse_ms, raycast_ms;
  double max_resident_mib = 0, max_before_cap_mib = 0;
  double start_agree_percent = 0, start_max_diff_m = 0, start_hit = 0;
  double start_disk_leaves = 0;  // leaves on disk when the start's view was taken
  double walked_m = 0;
};

// The first pass into a map that never pages: the reference view at the start of the walk.
Result<map::RenderedView> ReferenceStartView(const GlassesWalk& walk,
                                             const map::TsdfMapOptions& options) {
  map::TsdfMap reference(options);
  for (int i = 0; i < walk.size(); ++i) {
    Result<GlassesWalkFrame> frame = walk.Frame(i);
    if (!frame.ok()) return frame.status();
    if (!frame->lost) reference.Fuse(frame->frame);
  }
  Result<GlassesWalkFrame> start = walk.Frame(0);
  if (!start.ok()) return start.status();
  return reference.Raycast(start->frame.camera, start->frame.T_W_C, map::RaycastOptions{});
}

// One step of the paged walk: fuse, hold the cap, and every kTruthEvery-th step a view with the
// blocks around the walker brought back first.
Status PagedStep(map::TsdfMap& map, const GlassesWalkFrame& frame, bool view, PagedRun* run) {
  Stopwatch watch;
  map.Fuse(frame.frame);
  run->max_before_cap_mib =
      std::max(run->max_before_cap_mib, static_cast<double>(map.Paging().resident_bytes) / kMiB);
  const Eigen::Vector3d keep[] = {frame.frame.T_W_C.translation()};
  if (Status s = map.EnforceResidentCap(keep, 0.0); !s.ok()) return s;
  run->fuse_ms.push_back(watch.ElapsedMs());
  run->max_resident_mib =
      std::max(run->max_resident_mib, static_cast<double>(map.Paging().resident_bytes) / kMiB);
  if (!view) return Status::Ok();
  watch.Restart();
  if (Status s = map.PageInNear(keep[0], map.options().useful_depth_m()); !s.ok()) return s;
  map.Raycast(frame.frame.camera, frame.frame.T_W_C, map::RaycastOptions{});
  run->raycast_ms.push_back(watch.ElapsedMs());
  return Status::Ok();
}

// Back at the start after the walk back: the start's blocks come back and render as the
// reference (the walk back fuses the start's frames again, so the view is taken before that:
// at the end of the first pass).
Status CompareStartView(map::TsdfMap& map, const GlassesWalk& walk,
                        const map::RenderedView& reference, PagedRun* run) {
  Result<GlassesWalkFrame> start = walk.Frame(0);
  if (!start.ok()) return start.status();
  const Eigen::Vector3d p = start->frame.T_W_C.translation();
  run->start_disk_leaves = static_cast<double>(map.Paging().paged_leaves);
  if (Status s = map.PageInNear(p, map.options().max_depth_m); !s.ok()) return s;
  const map::RenderedView view =
      map.Raycast(start->frame.camera, start->frame.T_W_C, map::RaycastOptions{});
  run->start_agree_percent = AgreeingPercent(view.depth_m, reference.depth_m,
                                             map.options().voxel_size_m, &run->start_max_diff_m);
  run->start_hit = view.hit_fraction;
  return Status::Ok();
}

Result<Metrics> RunStreetPagedBench(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Result<std::unique_ptr<GlassesWalk>> walk = GlassesWalk::Open();
  if (!walk.ok()) return walk.status();
  ConfigureForWalk(**walk, &*map_options);
  Progress("street_paged: reference pass without a cap\n");
  Result<map::RenderedView> reference = ReferenceStartView(**walk, *map_options);
  if (!reference.ok()) return reference.status();

  map_options->max_resident_mib = kCapMiB;
  map_options->page_dir = (std::filesystem::temp_directory_path() /
                           ("paintbrush-street-pages-" + std::to_string(::getpid())))
                              .string();
  map::TsdfMap map(*map_options);
  PagedRun run;
  const int frames = (*walk)->size();
  for (int step = 0; step < kPasses * frames; ++step) {
    const int i = FrameOfStep(step, frames);
    Result<GlassesWalkFrame> frame = (*walk)->Frame(i);
    if (!frame.ok()) return frame.status();
    if (!frame->lost) {
      if (Status s = PagedStep(map, *frame, i % kTruthEvery == 0, &run); !s.ok()) return s;
    }
    if (step == frames - 1) {
      if (Status s = CompareStartView(map, **walk, *reference, &run); !s.ok()) return s;
    }
    if (step % 300 == 0) {
      Progress("street_paged: step %d, resident %.0f MiB (max %.0f), %llu leaves on disk\n", step,
               static_cast<double>(map.Paging().resident_bytes) / kMiB, run.max_resident_mib,
               static_cast<unsigned long long>(map.Paging().paged_leaves));
    }
  }
  run.walked_m = kPasses * (*walk)->walked_m().back();
  const map::PagingStats paging = map.Paging();
  std::error_code error;
  std::filesystem::remove_all(map_options->page_dir, error);
  return Metrics{
      {"street_paged_cap_mib", kCapMiB},
      {"street_paged_max_resident_mib", run.max_resident_mib},
      {"street_paged_max_before_cap_mib", run.max_before_cap_mib},
      {"street_paged_resident_mib", static_cast<double>(paging.resident_bytes) / kMiB},
      {"street_paged_resident_leaves", static_cast<double>(paging.resident_leaves)},
      {"street_paged_disk_leaves", static_cast<double>(paging.paged_leaves)},
      {"street_paged_page_outs", static_cast<double>(paging.page_outs)},
      {"street_paged_page_ins", static_cast<double>(paging.page_ins)},
      {"street_paged_fuse_ms_median", Summarise(run.fuse_ms).median_ms},
      {"street_paged_fuse_ms_p95", Summarise(run.fuse_ms).p95_ms},
      {"street_paged_raycast_ms_median", Summarise(run.raycast_ms).median_ms},
      {"street_paged_raycast_ms_p95", Summarise(run.raycast_ms).p95_ms},
      {"street_paged_start_view_agree_percent", run.start_agree_percent},
      {"street_paged_start_view_max_diff_m", run.start_max_diff_m},
      {"street_paged_start_view_hit", run.start_hit},
      {"street_paged_start_disk_leaves", run.start_disk_leaves},
      {"street_paged_walk_m", run.walked_m},
      {"street_paged_frames", static_cast<double>(kPasses * frames)},
      {"threads", static_cast<double>(EffectiveThreads(map_options->num_threads))},
  };
}

}  // namespace

Suite StreetPagedBenchSuite() {
  return {"street_paged",
          "the street walk there, back and there again (4500 frames) under a 128 MiB resident "
          "cap: blocks paged to disk and back, the cap held, the start's view against a map "
          "never paged",
          {"threads"},
          RunStreetPagedBench};
}

}  // namespace paintbrush::bench
