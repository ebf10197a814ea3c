// Eval suite "fusion": how well the fused map reproduces the measurements it was fused from.
// Every frame of a 7-Scenes folder is fused, then the map is raycast at each frame's pose and the
// rendered depth compared with that frame's measured depth, pixel by pixel.
#include <cmath>
#include <cstdio>

#include "tests/bench/map_inputs.h"
#include "tests/bench/percentile.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

Result<Metrics> RunFusionEval(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  Progress("fusion: loading %s\n", options.dataset_dir.c_str());
  Result<std::vector<RgbdFrame>> frames = LoadSevenScenesFrames(options.dataset_dir);
  if (!frames.ok()) return frames.status();
  map::TsdfMap map(*map_options);
  for (const RgbdFrame& frame : *frames) map.Fuse(frame);
  Progress("fusion: fused %zu frames, comparing raycasts with the measurements\n", frames->size());

  std::vector<float> error_cm;  // |raycast − measured| of every pixel valid in both, all frames
  uint64_t measured_pixels = 0;
  for (const RgbdFrame& frame : *frames) {
    const map::RenderedView view = map.Raycast(frame.camera, frame.T_W_C, map::RaycastOptions{});
    for (int v = 0; v < frame.depth_m.rows; ++v) {
      const float* measured = frame.depth_m.ptr<float>(v);
      const float* rendered = view.depth_m.ptr<float>(v);
      for (int u = 0; u < frame.depth_m.cols; ++u) {
        if (!(std::isfinite(measured[u]) && measured[u] > 0)) continue;
        ++measured_pixels;
        if (rendered[u] > 0) error_cm.push_back(100.0f * std::abs(rendered[u] - measured[u]));
      }
    }
  }
  if (measured_pixels == 0) {
    return Status(StatusCode::kUnparsablePayload,
                  options.dataset_dir + ": no frame has a valid depth pixel");
  }
  const double both = static_cast<double>(error_cm.size());
  return Metrics{
      {"raycast_depth_err_cm_median", Percentile(&error_cm, 0.5)},
      {"raycast_depth_err_cm_p90", Percentile(&error_cm, 0.9)},
      {"valid_pixel_fraction", both / static_cast<double>(measured_pixels)},
      {"frames", static_cast<double>(frames->size())},
      {"compared_pixels", both},
  };
}

}  // namespace

Suite FusionEvalSuite() {
  return {
      "fusion",
      "fuse a 7-Scenes folder, compare raycast depth at each frame's pose with its measured depth",
      {"dataset", "threads"},
      RunFusionEval};
}

}  // namespace paintbrush::bench
