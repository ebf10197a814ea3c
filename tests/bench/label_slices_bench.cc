// Bench suite "label_slices": how long one label holds the map. A stroke at the edge's limit of
// voxel visits (a 0.5 m brush, as many points as admission.max_label_voxel_visits allows) over
// the fused room is labelled twice: whole, under one exclusive hold (as before slicing), and in
// the slices of the default admission options, each slice timed. The figures: the longest
// exclusive and shared holds, the slices, the voxels labelled and the label's total time.
#include <algorithm>
#include <functional>
#include <memory>
#include <vector>

#include "client/sim/room_sequence.h"
#include "common/stage_timer.h"
#include "server/admission.h"
#include "server/semantic_mapper.h"
#include "tests/bench/bench_suites.h"

namespace paintbrush::bench {
namespace {

// Surface voxel centres of the map, evenly spaced through the sorted list, as stroke points.
semantics::Stroke StrokeOverSurface(const map::TsdfMap& map, size_t points, float radius_m) {
  const std::vector<map::SurfaceVoxel> surface = map.SurfaceVoxels(SIZE_MAX);
  semantics::Stroke stroke{1, {}, radius_m};
  for (size_t i = 0; i < points && !surface.empty(); ++i) {
    stroke.points_W.push_back(surface[i * surface.size() / points].centre_W);
  }
  return stroke;
}

Result<Metrics> RunLabelSlicesBench(const SuiteOptions&) {
  client::sim::RoomSequence room(client::sim::RoomCamera(320, 240, 260), 3);
  map::TsdfMap map{map::TsdfMapOptions{}};
  for (int i = 0; i < 45; ++i) {
    Result<RgbdFrame> frame = room.Next();
    if (!frame.ok()) return frame.status();
    map.Fuse(*frame);
  }
  SemanticMapperOptions options;
  options.trainer.run_thread = false;
  Result<std::unique_ptr<SemanticMapper>> mapper = SemanticMapper::Create(&map, options);
  if (!mapper.ok()) return mapper.status();
  const proto::AdmissionOptions limits = server::DefaultAdmissionOptions();
  const float radius = 0.5f;
  const double side = std::floor(2.0 * radius / 0.04) + 1.0;
  const size_t points = static_cast<size_t>(static_cast<double>(limits.max_label_voxel_visits()) /
                                            (side * side * side));
  const semantics::Stroke stroke = StrokeOverSurface(map, points, radius);
  Progress("label_slices: %zu points, brush %.2f m\n", stroke.points_W.size(), radius);

  // Whole: one exclusive hold.
  Stopwatch whole_watch;
  Result<semantics::LabelCommandResult> whole = (*mapper)->ApplyStroke(stroke, "whole");
  const double whole_ms = whole_watch.ElapsedMs();
  if (!whole.ok()) return whole.status();

  // Sliced: every slice timed.
  std::vector<double> exclusive_ms, shared_ms;
  const auto timed = [](std::vector<double>* into) {
    return [into](const std::function<void()>& fn) {
      Stopwatch watch;
      fn();
      into->push_back(watch.ElapsedMs());
    };
  };
  const SlicedMapAccess access{timed(&shared_ms), timed(&exclusive_ms),
                               static_cast<size_t>(limits.label_slice_visits()),
                               static_cast<size_t>(limits.label_slice_labels()),
                               static_cast<size_t>(limits.label_slice_examples())};
  Stopwatch sliced_watch;
  Result<semantics::LabelCommandResult> sliced = (*mapper)->ApplyStroke(stroke, "sliced", access);
  const double sliced_ms = sliced_watch.ElapsedMs();
  if (!sliced.ok()) return sliced.status();
  return Metrics{
      {"stroke_points", static_cast<double>(stroke.points_W.size())},
      {"voxels_labelled", static_cast<double>(sliced->voxels.size())},
      {"whole_exclusive_ms", whole_ms},
      {"sliced_total_ms", sliced_ms},
      {"sliced_exclusive_ms_max", *std::max_element(exclusive_ms.begin(), exclusive_ms.end())},
      {"sliced_shared_ms_max", *std::max_element(shared_ms.begin(), shared_ms.end())},
      {"exclusive_slices", static_cast<double>(exclusive_ms.size())},
      {"shared_slices", static_cast<double>(shared_ms.size())},
  };
}

}  // namespace

Suite LabelSlicesBenchSuite() {
  return {"label_slices",
          "one label at the edge's voxel-visit limit on the fused room: whole vs in slices, the "
          "longest exclusive and shared holds",
          {},
          RunLabelSlicesBench};
}

}  // namespace paintbrush::bench
