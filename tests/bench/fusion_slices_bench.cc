// Bench suite "fusion_slices": how long one frame's fusion holds the map. The analytic room at
// the edge's frame-size limit (1600x1200, under admission.max_frame_pixels; fused at the map's
// default max_fusion_pixels, as the server does) is fused frame by frame in the slices the server
// uses (TsdfMap::AllocateSlice / IntegrateSlice with the default
// admission.fusion_slice_ms, then FinishFusion), each slice timed as the exclusive hold it is in
// the server; a second map fuses the same frames whole, as one hold. The figures: the slices'
// median, p95 and longest hold against the budget, slices per frame, and the whole frame's time.
#include <algorithm>
#include <vector>

#include "client/sim/room_sequence.h"
#include "common/stage_timer.h"
#include "server/admission.h"
#include "server/map/tsdf_map.h"
#include "tests/bench/bench_suites.h"
#include "tests/bench/percentile.h"

namespace paintbrush::bench {
namespace {

constexpr int kFrames = 24;

Result<Metrics> RunFusionSlicesBench(const SuiteOptions& suite) {
  const int frames = suite.frames > 0 ? std::min(suite.frames, kFrames) : kFrames;
  client::sim::RoomSequence room(client::sim::RoomCamera(1600, 1200, 1250), 3);
  const double budget_ms = server::DefaultAdmissionOptions().fusion_slice_ms();
  map::TsdfMapOptions options;
  options.num_threads = suite.threads;
  map::TsdfMap sliced(options), whole(options);
  std::vector<double> slice_ms, whole_ms;
  size_t slices = 0;
  for (int i = 0; i < frames; ++i) {
    Result<RgbdFrame> frame = room.Next();
    if (!frame.ok()) return frame.status();
    map::FusionJobPtr job = sliced.PlanFusion(*frame);
    const auto timed = [&](const auto& step) {
      Stopwatch hold;
      const bool done = step();
      slice_ms.push_back(hold.ElapsedMs());
      ++slices;
      return done;
    };
    while (!timed([&] { return sliced.AllocateSlice(job.get(), budget_ms); })) {
    }
    while (!timed([&] { return sliced.IntegrateSlice(job.get(), budget_ms); })) {
    }
    timed([&] {
      sliced.FinishFusion(job.get());
      return true;
    });
    Stopwatch watch;
    whole.Fuse(*frame);
    whole_ms.push_back(watch.ElapsedMs());
  }
  const double slice_max = *std::max_element(slice_ms.begin(), slice_ms.end());
  return Metrics{
      {"frame_pixels", 1600.0 * 1200.0},
      {"frames", static_cast<double>(frames)},
      {"slice_budget_ms", budget_ms},
      {"slice_ms_median", Percentile(&slice_ms, 0.5)},
      {"slice_ms_p95", Percentile(&slice_ms, 0.95)},
      {"slice_ms_max", slice_max},
      {"slices_per_frame", static_cast<double>(slices) / frames},
      {"whole_frame_ms_median", Percentile(&whole_ms, 0.5)},
      {"whole_frame_ms_max", *std::max_element(whole_ms.begin(), whole_ms.end())},
  };
}

}  // namespace

Suite FusionSlicesBenchSuite() {
  return {"fusion_slices",
          "2 MPix frames of the analytic room fused in the server's slices: each slice's hold "
          "against admission.fusion_slice_ms, and the whole frame's",
          {},
          RunFusionSlicesBench};
}

}  // namespace paintbrush::bench
