// Eval suite "room": the built-in analytic room (client/sim/room_scene.h), whose depth is exact.
// Frames along the trajectory of seed 1 are fused; the map is then raycast at poses the source
// never produced (RoomTrajectory::HeldOutPose) and compared with the scene's exact depth there.
#include <cmath>
#include <cstdio>

#include "client/sim/room_sequence.h"
#include "tests/bench/map_inputs.h"
#include "tests/bench/percentile.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

constexpr uint32_t kSeed = 1;
constexpr uint64_t kFusedFrames = 150;  // 10 s of the walk at 15 Hz
constexpr int kHeldOutViews = 20;

Result<Metrics> RunRoomEval(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  const PinholeCamera camera = client::sim::RoomCamera();
  client::sim::RoomSequence source(camera, kSeed);
  map::TsdfMap map(*map_options);
  Progress("room: fusing %llu frames of the room, seed %u\n",
           static_cast<unsigned long long>(kFusedFrames), kSeed);
  for (uint64_t n = 0; n < kFusedFrames; ++n) {
    Result<RgbdFrame> frame = source.Next();
    if (!frame.ok()) return Status(StatusCode::kInternal, frame.status().ToString());
    map.Fuse(*frame);
  }

  const float voxel = static_cast<float>(map_options->voxel_size_m);
  std::vector<float> error_mm;  // |raycast − exact| of every pixel with a hit, all views
  uint64_t pixels = 0, within_voxel = 0;
  for (int k = 0; k < kHeldOutViews; ++k) {
    // Spread over the fused stretch of the walk: between frames i and i + 1.
    const int64_t i = static_cast<int64_t>((k + 0.5) * kFusedFrames / kHeldOutViews);
    const Eigen::Isometry3d T_W_C =
        source.trajectory().HeldOutPose(i, client::sim::RoomSequence::kRateHz);
    const cv::Mat truth = source.scene().RenderDepth(camera, T_W_C);
    const map::RenderedView view = map.Raycast(camera, T_W_C, map::RaycastOptions{});
    pixels += static_cast<uint64_t>(camera.width) * camera.height;
    for (int v = 0; v < camera.height; ++v) {
      const float* exact = truth.ptr<float>(v);
      const float* rendered = view.depth_m.ptr<float>(v);
      for (int u = 0; u < camera.width; ++u) {
        if (!(rendered[u] > 0)) continue;
        const float error = std::abs(rendered[u] - exact[u]);
        within_voxel += error <= voxel;
        error_mm.push_back(1000.0f * error);
      }
    }
  }
  Progress("room: %d held-out views compared with the exact depth\n", kHeldOutViews);
  const double hits = static_cast<double>(error_mm.size());
  return Metrics{
      {"room_within_voxel_percent", hits > 0 ? 100.0 * within_voxel / hits : 0.0},
      {"room_hit_percent", 100.0 * hits / static_cast<double>(pixels)},
      {"room_depth_err_mm_median", Percentile(&error_mm, 0.5)},
      {"room_depth_err_mm_p90", Percentile(&error_mm, 0.9)},
      {"frames", static_cast<double>(kFusedFrames)},
      {"held_out_views", static_cast<double>(kHeldOutViews)},
  };
}

}  // namespace

Suite RoomEvalSuite() {
  return {"room",
          "fuse 150 frames of the built-in room (seed 1), compare raycasts at 20 held-out poses "
          "with exact depth",
          {"threads"},
          RunRoomEval};
}

}  // namespace paintbrush::bench
