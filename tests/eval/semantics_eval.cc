// Eval suite "semantics": the Semantic Paintbrush protocol on the simulated street. Walk the first
// 40 s of the street fusing every 2nd frame (320×240), paint strokes on a few instances of each
// class (simulated from ground truth: brush points on pixels whose whole brush disc is of one
// class and one object), train the forest in the background, then continue the walk in test mode
// (frozen forest + CRF label the map) for 20 s and compare with the exact ground truth:
//  - acc3d_<class>: surface voxels seen in the test frames within the map's range (20 m), ground
//    truth by majority vote of the frames' class images at the voxel's projection (where the
//    voxel is the visible surface);
//    an unlabelled voxel counts as wrong; user-labelled voxels are left out;
//  - acc2d_<class>: label views (raycast + label grid) of the test frames against the class images;
//    an unlabelled surface pixel counts as wrong;
//  - stroke_voxel_percent: user-labelled voxels as a share of all labelled voxels.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "client/sim/street_simulator.h"
#include "client/sim/street_world.h"
#include "common/stage_timer.h"
#include "server/map/label_view.h"
#include "server/semantic_mapper.h"
#include "tests/bench/map_inputs.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

namespace sim = client::sim;

constexpr int kFrameStep = 2;         // every 2nd frame of the 15 Hz walk
constexpr uint64_t kTrainFrames = 600;  // 40 s of walk (~54 m) fused and painted
constexpr uint64_t kTestFrames = 300;   // the next 20 s, in test mode
constexpr int kPaintEvery = 10;        // a paint session every 10 frames of the training walk
constexpr int kInstancesPerClass = 8;  // paint sessions per class (distinct objects where known)
constexpr int kPointsPerInstance = 5;
constexpr float kBrushRadiusM = 0.1f;  // a brush of 0.2 m
constexpr int kGtEvery = 2;            // test frames kept for the 3D ground truth: every 2nd

struct EvalClass {
  uint8_t sim_id;
  const char* name;
};
constexpr std::array<EvalClass, 6> kClasses = {{{sim::kBackground, "background"},
                                                {sim::kBuilding, "building"},
                                                {sim::kRoad, "road"},
                                                {sim::kPavement, "pavement"},
                                                {sim::kTree, "tree"},
                                                {sim::kBin, "bin"}}};
int EvalIndex(uint8_t sim_id) {
  for (size_t i = 0; i < kClasses.size(); ++i) {
    if (kClasses[i].sim_id == sim_id) return static_cast<int>(i);
  }
  return -1;
}

struct GtFrame {
  PinholeCamera camera;
  Eigen::Isometry3d T_W_C;
  cv::Mat depth_m, class_id;
};

// Frame i of the walk, rendered once: the RGB-D frame to fuse and the ground truth.
struct RenderedFrame {
  RgbdFrame rgbd;
  sim::ViewRender truth;
};
RenderedFrame Render(const sim::StreetSimulator& simulator, uint64_t i) {
  RenderedFrame out;
  out.rgbd.frame_index = i;
  out.rgbd.stamp_ns = simulator.FrameStampNs(i);
  out.rgbd.camera = simulator.rig().camera();
  out.rgbd.T_W_C = simulator.rig().LeftPose(simulator.RigPose(i));
  out.truth = simulator.world().Render(out.rgbd.camera, out.rgbd.T_W_C,
                                       {.colour = true, .ir = false});
  out.rgbd.depth_m = out.truth.depth_m;
  out.rgbd.colour_bgr = out.truth.colour_bgr;
  return out;
}

// The object (or, for surfaces of no object, the primitive) seen at a pixel.
int InstanceAt(const sim::World& world, const sim::ViewRender& truth, int u, int v) {
  const int surface = truth.surface_id.at<uint16_t>(v, u);
  if (surface == 0) return -1;
  const int object = world.primitives()[surface - 1].object_id;
  return object != 0 ? object : 100000 + surface;
}

// Up to kPointsPerInstance brush centres on one instance of `sim_class` in this frame, each with
// its whole brush disc on that class and instance, 1–16 m away. Empty if there is none.
std::vector<Eigen::Vector3f> PickStroke(const sim::World& world, const RenderedFrame& frame,
                                        uint8_t sim_class, const std::vector<int>& painted,
                                        std::mt19937* rng, int* instance_out) {
  const sim::ViewRender& t = frame.truth;
  const PinholeCamera& cam = frame.rgbd.camera;
  std::vector<std::pair<int, int>> candidates;  // (pixel, instance)
  for (int v = 4; v < cam.height - 4; v += 3) {
    for (int u = 4; u < cam.width - 4; u += 3) {
      if (t.class_id.at<uint8_t>(v, u) != sim_class) continue;
      const float d = t.depth_m.at<float>(v, u);
      if (!(d >= 1.0f && d <= 16.0f)) continue;
      const int instance = InstanceAt(world, t, u, v);
      if (instance < 0) continue;
      if (instance < 100000 &&
          std::find(painted.begin(), painted.end(), instance) != painted.end()) {
        continue;
      }
      // The brush disc (radius + a margin) in pixels at this depth, checked on 16 points.
      const double r_px = 1.5 * kBrushRadiusM * cam.fx / d;
      bool uniform = true;
      for (int k = 0; k < 16 && uniform; ++k) {
        const double a = k * 2.0 * M_PI / 16.0;
        for (const double s : {0.5, 1.0}) {
          const int uu = static_cast<int>(std::lround(u + s * r_px * std::cos(a)));
          const int vv = static_cast<int>(std::lround(v + s * r_px * std::sin(a)));
          if (uu < 0 || vv < 0 || uu >= cam.width || vv >= cam.height ||
              t.class_id.at<uint8_t>(vv, uu) != sim_class ||
              InstanceAt(world, t, uu, vv) != instance ||
              std::abs(t.depth_m.at<float>(vv, uu) - d) > 0.5f) {
            uniform = false;
            break;
          }
        }
      }
      if (uniform) candidates.push_back({v * cam.width + u, instance});
    }
  }
  if (candidates.empty()) return {};
  const int instance = candidates[(*rng)() % candidates.size()].second;
  std::vector<int> on_instance;
  for (const auto& [pixel, inst] : candidates) {
    if (inst == instance) on_instance.push_back(pixel);
  }
  std::shuffle(on_instance.begin(), on_instance.end(), *rng);
  std::vector<Eigen::Vector3f> points;
  for (int n = 0; n < kPointsPerInstance && n < static_cast<int>(on_instance.size()); ++n) {
    const int u = on_instance[n] % cam.width, v = on_instance[n] / cam.width;
    const double d = t.depth_m.at<float>(v, u);
    points.push_back((frame.rgbd.T_W_C * cam.Unproject(u, v, d)).cast<float>());
  }
  *instance_out = instance;
  return points;
}

Result<Metrics> RunSemanticsEval(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  sim::StreetSimOptions sim_options;
  sim_options.seed = 1;
  sim_options.rig.width = 320;
  sim_options.rig.height = 240;
  sim_options.rig.focal_px = 250;
  Result<std::unique_ptr<sim::StreetSimulator>> simulator =
      sim::StreetSimulator::Create(sim_options);
  if (!simulator.ok()) return simulator.status();
  const sim::World& world = (*simulator)->world();

  map::TsdfMap map(*map_options);
  SemanticMapperOptions mapper_options;
  mapper_options.predict_budget = 16000;  // a walk's view brings ~5–10 k new voxels per frame
  Result<std::unique_ptr<SemanticMapper>> mapper = SemanticMapper::Create(&map, mapper_options);
  if (!mapper.ok()) return mapper.status();
  SemanticMapper& semantic = **mapper;
  semantic.SetMode(semantics::SemanticMode::kTrain);

  // 1. The training walk: fuse, and paint a few instances of each class.
  Stopwatch watch;
  std::mt19937 rng(5);
  std::array<std::vector<int>, kClasses.size()> painted;  // instances painted per class
  std::array<int, kClasses.size()> sessions{};
  uint64_t stroke_id = 0;
  for (uint64_t i = 0; i < kTrainFrames; i += kFrameStep) {
    const RenderedFrame frame = Render(**simulator, i);
    map.Fuse(frame.rgbd);
    if (i % kPaintEvery != 0) continue;
    for (size_t c = 0; c < kClasses.size(); ++c) {
      if (sessions[c] >= kInstancesPerClass) continue;
      int instance = -1;
      semantics::Stroke stroke;
      stroke.id = ++stroke_id;
      stroke.brush_radius_m = kBrushRadiusM;
      stroke.points_W = PickStroke(world, frame, kClasses[c].sim_id, painted[c], &rng, &instance);
      if (stroke.points_W.empty()) continue;
      Result<semantics::LabelCommandResult> applied =
          semantic.ApplyStroke(stroke, kClasses[c].name);
      if (!applied.ok()) return applied.status();
      if (applied->voxels.empty()) continue;
      painted[c].push_back(instance);
      ++sessions[c];
    }
  }
  const double train_walk_s = watch.ElapsedMs() / 1000.0;
  for (size_t c = 0; c < kClasses.size(); ++c) {
    Progress("semantics: %s painted on %d instances, %zu examples\n", kClasses[c].name,
             sessions[c],
             semantic.classes().Find(kClasses[c].name).ok()
                 ? semantic.examples().size_of_class(*semantic.classes().Find(kClasses[c].name))
                 : size_t{0});
  }
  // Let the background trainer finish a few more rounds on the examples before freezing it.
  // (The trainer idles once an update over unchanged examples finds no split: stop waiting when
  // no update comes for a second, or after 30 s.)
  for (Stopwatch wait; wait.ElapsedMs() < 30000;) {
    if (!semantic.trainer().WaitForUpdates(semantic.trainer().stats().updates + 1, 1000)) break;
  }
  semantic.SetMode(semantics::SemanticMode::kTest);
  const semantics::BackgroundTrainer::Stats trainer_stats = semantic.trainer().stats();
  Progress("semantics: training walk %.1f s, trainer %lu updates, %zu nodes\n", train_walk_s,
           trainer_stats.updates, trainer_stats.nodes);

  // Semantic class id of each evaluated class (kNoClass if never painted).
  std::array<semantics::ClassId, kClasses.size()> class_ids{};
  for (size_t c = 0; c < kClasses.size(); ++c) {
    const Result<semantics::ClassId> id = semantic.classes().Find(kClasses[c].name);
    class_ids[c] = id.ok() ? *id : semantics::kNoClass;
  }

  // 2. The test walk: fuse, update the labels of the view, compare the label view with the truth.
  watch.Restart();
  std::array<uint64_t, kClasses.size()> px_total{}, px_correct{};
  std::vector<GtFrame> gt_frames;
  std::vector<double> update_ms;
  int test_frames = 0;
  for (uint64_t i = kTrainFrames; i < kTrainFrames + kTestFrames; i += kFrameStep) {
    const RenderedFrame frame = Render(**simulator, i);
    map.Fuse(frame.rgbd);
    const PinholeCamera& cam = frame.rgbd.camera;
    const map::RenderedView view = map.Raycast(cam, frame.rgbd.T_W_C, map::RaycastOptions{});
    map::ViewFrustum frustum;
    frustum.camera = cam;
    frustum.T_W_C = frame.rgbd.T_W_C;
    frustum.depth_m = view.depth_m;
    // Generous: on the grazing facades beside the walkway many voxels share a pixel, and those a
    // little behind the raycast's first crossing are still the visible surface.
    frustum.depth_tolerance_m = 0.3;
    Stopwatch update_watch;
    const SemanticUpdateSummary summary = semantic.Update(frustum);
    update_ms.push_back(update_watch.ElapsedMs());
    if (test_frames % 25 == 0) {
      Progress("semantics: test frame %lu: %zu visible, %zu predicted, %zu written; features %.0f "
               "ms, forest %.0f ms, crf %.0f ms, update %.0f ms\n",
               i, summary.visible, summary.predicted, summary.written, summary.features_ms,
               summary.predict_ms, summary.crf_ms, update_ms.back());
    }
    const map::LabelView labels =
        map::RenderLabelView(map, view, cam, frame.rgbd.T_W_C, semantic.classes());
    for (int v = 0; v < cam.height; ++v) {
      for (int u = 0; u < cam.width; ++u) {
        if (!(view.depth_m.at<float>(v, u) > 0)) continue;
        const int c = EvalIndex(frame.truth.class_id.at<uint8_t>(v, u));
        if (c < 0) continue;
        ++px_total[c];
        px_correct[c] += labels.class_id.at<uint16_t>(v, u) == class_ids[c] &&
                         class_ids[c] != semantics::kNoClass;
      }
    }
    if (test_frames % kGtEvery == 0) {
      gt_frames.push_back({cam, frame.rgbd.T_W_C, frame.truth.depth_m, frame.truth.class_id});
    }
    ++test_frames;
  }
  const double test_walk_s = watch.ElapsedMs() / 1000.0;

  // 3. Ground truth of the surface voxels the test frames saw, by majority vote.
  const std::vector<map::SurfaceVoxel> voxels =
      map.SurfaceVoxels(std::numeric_limits<size_t>::max());
  std::vector<semantics::VoxelKey> keys;
  std::vector<int> gt_class;
  std::vector<float> gt_min_z;
  for (const map::SurfaceVoxel& voxel : voxels) {
    std::array<int, 16> votes{};
    float min_z = 1e9f;
    for (const GtFrame& f : gt_frames) {
      const Eigen::Vector3d p_C = f.T_W_C.inverse() * voxel.centre_W.cast<double>();
      // Within the map's range (what it fuses and what its views render).
      if (p_C.z() < 0.1 || p_C.z() > map.options().max_depth_m) continue;
      const Eigen::Vector2d px = f.camera.Project(p_C);
      const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
      if (u < 0 || v < 0 || u >= f.camera.width || v >= f.camera.height) continue;
      if (std::abs(f.depth_m.at<float>(v, u) - p_C.z()) > 0.06) continue;
      const uint8_t id = f.class_id.at<uint8_t>(v, u);
      if (id < votes.size()) ++votes[id];
      min_z = std::min(min_z, static_cast<float>(p_C.z()));
    }
    const int best = static_cast<int>(std::max_element(votes.begin(), votes.end()) - votes.begin());
    if (votes[best] == 0) continue;
    keys.push_back(voxel.key);
    gt_class.push_back(best);
    gt_min_z.push_back(min_z);
  }
  const std::vector<semantics::VoxelLabel> labels = map.ReadLabels(keys);
  std::array<uint64_t, kClasses.size()> vx_total{}, vx_correct{}, vx_labelled{};
  std::array<std::array<uint64_t, 16>, kClasses.size()> confusion{};  // [truth][label class id]
  std::array<uint64_t, 6> unlabelled_by_z{};  // unlabelled voxels by nearest view depth, 4 m bins
  for (size_t k = 0; k < keys.size(); ++k) {
    const int c = EvalIndex(static_cast<uint8_t>(gt_class[k]));
    if (c < 0 || labels[k].provenance == semantics::Provenance::kUser) continue;
    ++vx_total[c];
    ++confusion[c][std::min<int>(labels[k].class_id, 15)];
    if (labels[k].class_id == semantics::kNoClass) ++unlabelled_by_z[std::min(5, static_cast<int>(gt_min_z[k] / 4))];
    vx_labelled[c] += labels[k].class_id != semantics::kNoClass;
    vx_correct[c] += labels[k].class_id == class_ids[c] && class_ids[c] != semantics::kNoClass;
  }

  for (size_t c = 0; c < kClasses.size(); ++c) {
    std::string row;
    for (size_t l = 0; l < kClasses.size() + 1; ++l) {
      const auto* info = l == 0 ? nullptr : semantic.classes().Get(static_cast<semantics::ClassId>(l));
      row.append(" ").append(l == 0 ? "none" : info ? info->name : "?");
      row.append("=").append(std::to_string(confusion[c][l]));
    }
    Progress("semantics: 3D truth %s:%s\n", kClasses[c].name, row.c_str());
  }
  Progress("semantics: unlabelled voxels by nearest GT view depth (4 m bins): %lu %lu %lu %lu %lu %lu\n",
           unlabelled_by_z[0], unlabelled_by_z[1], unlabelled_by_z[2], unlabelled_by_z[3],
           unlabelled_by_z[4], unlabelled_by_z[5]);
  const map::LabelCounts counts = map.CountLabels();
  Metrics metrics;
  double acc3d_sum = 0;
  int acc3d_n = 0;
  for (size_t c = 0; c < kClasses.size(); ++c) {
    const double acc = vx_total[c] ? 100.0 * vx_correct[c] / vx_total[c] : NAN;
    metrics.push_back({std::string("acc3d_") + kClasses[c].name, acc});
    if (vx_total[c]) acc3d_sum += acc, ++acc3d_n;
  }
  metrics.push_back({"acc3d_mean", acc3d_n ? acc3d_sum / acc3d_n : NAN});
  // The same over labelled voxels only: how often a label, where there is one, is right.
  for (size_t c = 0; c < kClasses.size(); ++c) {
    metrics.push_back({std::string("acc3d_labelled_") + kClasses[c].name,
                       vx_labelled[c] ? 100.0 * vx_correct[c] / vx_labelled[c] : NAN});
  }
  for (size_t c = 0; c < kClasses.size(); ++c) {
    metrics.push_back({std::string("acc2d_") + kClasses[c].name,
                       px_total[c] ? 100.0 * px_correct[c] / px_total[c] : NAN});
  }
  uint64_t all_total = 0, all_labelled = 0;
  for (size_t c = 0; c < kClasses.size(); ++c) {
    all_total += vx_total[c];
    all_labelled += vx_labelled[c];
    metrics.push_back({std::string("voxels3d_") + kClasses[c].name,
                       static_cast<double>(vx_total[c])});
  }
  metrics.push_back({"labelled_percent_3d",
                     all_total ? 100.0 * all_labelled / all_total : NAN});
  metrics.push_back({"stroke_voxel_percent",
                     counts.labelled() ? 100.0 * counts.by_provenance[1] / counts.labelled() : NAN});
  metrics.push_back({"user_voxels", static_cast<double>(counts.by_provenance[1])});
  metrics.push_back({"labelled_voxels", static_cast<double>(counts.labelled())});
  metrics.push_back({"trainer_updates", static_cast<double>(trainer_stats.updates)});
  std::sort(update_ms.begin(), update_ms.end());
  metrics.push_back({"update_ms_median", update_ms.empty() ? NAN : update_ms[update_ms.size() / 2]});
  metrics.push_back({"train_walk_s", train_walk_s});
  metrics.push_back({"test_walk_s", test_walk_s});
  return metrics;
}

}  // namespace

Suite SemanticsEvalSuite() {
  return {"semantics",
          "street sim (320x240, every 2nd frame): paint strokes, train, test; per-class 3D/2D "
          "accuracy vs ground truth",
          {"threads"}, RunSemanticsEval};
}

}  // namespace paintbrush::bench
