// Eval suite "semantics": the Semantic Paintbrush protocol on the simulated street. Walk the street
// fusing every 2nd frame (320×240) and paint strokes on a few instances of each class as they come
// into view (simulated from ground truth: brush points on pixels whose whole brush disc is of one
// class and one object), training the forest as it goes (kTrainRoundsPerFrame rounds per frame,
// see below); once the walk is 40 s old and every class has been painted on at least 3 instances
// (or after 90 s), switch to test mode (frozen forest + CRF label the map) for the rest of the
// loop (the walk is ~2.2 min) and compare with the exact ground truth:
//  - acc3d_<class>: surface voxels seen in the test frames within the map's range (20 m), ground
//    truth by majority vote of the frames' class images at the voxel's projection (where the
//    voxel is the visible surface);
//    an unlabelled voxel counts as wrong; user-labelled voxels are left out;
//  - acc2d_<class>: label views (raycast + label grid) of the test frames against the class images;
//    an unlabelled surface pixel counts as wrong;
//  - stroke_voxel_percent: user-labelled voxels as a share of all labelled voxels.
// The street is that of seed 1 unless --seed names another (a held-out street: whether a change
// is fitted to seed 1's few painted instances).
#include <time.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "client/sim/street_simulator.h"
#include "client/sim/street_world.h"
#include "common/stage_timer.h"
#include "server/semantic_mapper.h"
#include "server/view_render.h"
#include "tests/bench/map_inputs.h"
#include "tests/eval/eval_suites.h"

namespace paintbrush::bench {
namespace {

namespace sim = client::sim;

constexpr int kFrameStep = 2;               // every 2nd frame of the 15 Hz walk
constexpr uint64_t kMinTrainFrames = 600;   // at least 40 s of walk (~54 m) fused and painted
constexpr uint64_t kMaxTrainFrames = 1350;  // at most 90 s, even if a class is still missing
constexpr int kPaintEvery = 10;             // frames between two paint sessions of one class
constexpr int kInstancesPerClass = 8;     // paint sessions per class (distinct objects where known)
constexpr int kMinInstancesPerClass = 3;  // training goes on until every class has this many
constexpr int kPointsPerInstance = 5;
constexpr float kBrushRadiusM = 0.1f;  // a brush of 0.2 m
// Where no 0.2 m disc fits on a fresh instance (a strip of grass seen down an alley, a bin from
// afar), the helper paints with a finer brush.
constexpr float kFineBrushRadiusM = 0.05f;
constexpr int kGtEvery = 2;  // test frames kept for the 3D ground truth: every 2nd
// The forest learns in rounds driven by the walk's frames rather than on the trainer's background
// thread: how many rounds that thread gets through depends on the machine's load (the same code
// gave acc3d 3-6 points apart), so the eval would not repeat itself. A measurement fix, not a
// change of protocol: the helper still paints during the walk and the forest still learns from
// those strokes only, then freezes for the test walk. A round idles (costs nothing) when the
// examples have not changed and the last round found no split, as the thread does.
constexpr int kTrainRoundsPerFrame = 1;
// After the walk, rounds until the forest finds no more split (at most this many), standing for
// the few seconds the thread got before the switch to test mode.
constexpr int kMaxFinalRounds = 1000;

// CPU time of the whole process (every thread), ms.
double ProcessCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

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
  cv::Mat surface_id;  // 16-bit primitive index + 1 (0: none), for per-instance figures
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
  out.truth =
      simulator.world().Render(out.rgbd.camera, out.rgbd.T_W_C, {.colour = true, .ir = false});
  out.rgbd.depth_m = out.truth.depth_m;
  out.rgbd.colour_bgr = out.truth.colour_bgr;
  return out;
}

// Walk frame i seen from another pose: the helper turning, or stepping aside, to look at something.
RenderedFrame RenderFrom(const sim::StreetSimulator& simulator, uint64_t i,
                         const Eigen::Isometry3d& T_W_C) {
  RenderedFrame out;
  out.rgbd.frame_index = i;
  out.rgbd.stamp_ns = simulator.FrameStampNs(i);
  out.rgbd.camera = simulator.rig().camera();
  out.rgbd.T_W_C = T_W_C;
  out.truth = simulator.world().Render(out.rgbd.camera, T_W_C, {.colour = true, .ir = false});
  out.rgbd.depth_m = out.truth.depth_m;
  out.rgbd.colour_bgr = out.truth.colour_bgr;
  return out;
}

// The camera at eye_W looking at target_W, level (camera x right, y down, z forward; world z up).
Eigen::Isometry3d LookAt(const Eigen::Vector3d& eye_W, const Eigen::Vector3d& target_W) {
  const Eigen::Vector3d z = (target_W - eye_W).normalized();
  const Eigen::Vector3d x = z.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear().col(0) = x;
  T_W_C.linear().col(1) = y;
  T_W_C.linear().col(2) = z;
  T_W_C.translation() = eye_W;
  return T_W_C;
}

// Where the view glimpses a class: the mean of its surface points 1–16 m away, if it covers at
// least 20 pixels.
std::optional<Eigen::Vector3d> GlimpsedAt(const RenderedFrame& frame, uint8_t sim_class) {
  const sim::ViewRender& t = frame.truth;
  const PinholeCamera& cam = frame.rgbd.camera;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  int count = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      if (t.class_id.at<uint8_t>(v, u) != sim_class) continue;
      const float d = t.depth_m.at<float>(v, u);
      if (!(d >= 1.0f && d <= 16.0f)) continue;
      sum += frame.rgbd.T_W_C * cam.Unproject(u, v, d);
      ++count;
    }
  }
  if (count < 20) return std::nullopt;
  return sum / count;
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
                                        float brush_radius_m, std::mt19937* rng,
                                        int* instance_out) {
  const sim::ViewRender& t = frame.truth;
  const PinholeCamera& cam = frame.rgbd.camera;
  std::vector<std::pair<int, int>> candidates;  // (pixel, instance)
  const int step = brush_radius_m < kBrushRadiusM ? 2 : 3;
  for (int v = 4; v < cam.height - 4; v += step) {
    for (int u = 4; u < cam.width - 4; u += step) {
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
      const double r_px = 1.5 * brush_radius_m * cam.fx / d;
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

// The simulated street, the map and the semantic mapper the eval drives.
struct EvalScene {
  const sim::StreetSimulator& simulator;
  const sim::World& world;
  map::TsdfMap& map;
  SemanticMapper& semantic;
};

// Semantic class id of each evaluated class (kNoClass if never painted).
using ClassIds = std::array<semantics::ClassId, kClasses.size()>;

// What the helper has painted during the training walk.
struct Painting {
  std::array<std::vector<int>, kClasses.size()> painted;  // instances painted per class
  std::array<int, kClasses.size()> sessions{};
  std::array<int64_t, kClasses.size()> last_session;
  std::array<int64_t, kClasses.size()> last_detour;
  uint64_t stroke_id = 0;
  int detours = 0;  // the helper's detours to look at a glimpsed class

  Painting() {
    last_session.fill(-kPaintEvery);
    last_detour.fill(-kPaintEvery);
  }
};

// A stroke on a fresh instance of class c seen in `view`, with the brush or, when `fine`, with
// the finer brush where the brush fits nowhere. No points when neither fits.
void PickBrushStroke(const sim::World& world, const RenderedFrame& view, size_t c,
                     const Painting& painting, bool fine, std::mt19937* rng,
                     semantics::Stroke* stroke, int* instance) {
  for (const float radius : {kBrushRadiusM, kFineBrushRadiusM}) {
    if (radius < kBrushRadiusM && !fine) break;
    stroke->brush_radius_m = radius;
    stroke->points_W =
        PickStroke(world, view, kClasses[c].sim_id, painting.painted[c], radius, rng, instance);
    if (!stroke->points_W.empty()) return;
  }
}

// A class still short of a few instances that the walk only glimpses (the grass down an alley,
// seen edge-on between two facades): the helper walks towards it, looking at it, until 3 m away
// (the line of sight to it is free, and so is the level path above it), and paints from there.
// The views on the way are fused like walk frames.
void DetourTowards(const EvalScene& e, const RenderedFrame& frame, uint64_t i, size_t c,
                   std::mt19937* rng, Painting* painting, semantics::Stroke* stroke,
                   int* instance) {
  const std::optional<Eigen::Vector3d> target = GlimpsedAt(frame, kClasses[c].sim_id);
  if (!target) return;
  painting->last_detour[c] = static_cast<int64_t>(i);
  const Eigen::Vector3d eye = frame.rgbd.T_W_C.translation();
  Eigen::Vector3d flat = *target - eye;
  flat.z() = 0;
  const double walk_m = std::max(0.0, flat.norm() - 3.0);
  for (const double share : {0.5, 1.0}) {
    const Eigen::Vector3d at = eye + share * walk_m * flat.normalized();
    const RenderedFrame look = RenderFrom(e.simulator, i, LookAt(at, *target));
    e.map.Fuse(look.rgbd);
    if (share == 1.0) {
      PickBrushStroke(e.world, look, c, *painting, /*fine=*/true, rng, stroke, instance);
    }
  }
  ++painting->detours;
}

// The paint session of class c at walk frame i, when one is due: a stroke on a fresh instance
// (from the walk's view, after a detour, or with the finer brush), named and counted.
Status PaintSession(const EvalScene& e, const RenderedFrame& frame, uint64_t i, size_t c,
                    std::mt19937* rng, Painting* painting) {
  if (painting->sessions[c] >= kInstancesPerClass) return Status::Ok();
  if (static_cast<int64_t>(i) - painting->last_session[c] < kPaintEvery) return Status::Ok();
  int instance = -1;
  semantics::Stroke stroke;
  stroke.id = ++painting->stroke_id;
  PickBrushStroke(e.world, frame, c, *painting, /*fine=*/false, rng, &stroke, &instance);
  // At most one detour per class every kPaintEvery frames.
  if (stroke.points_W.empty() && painting->sessions[c] < kMinInstancesPerClass &&
      static_cast<int64_t>(i) - painting->last_detour[c] >= kPaintEvery) {
    DetourTowards(e, frame, i, c, rng, painting, &stroke, &instance);
  }
  if (stroke.points_W.empty()) {
    PickBrushStroke(e.world, frame, c, *painting, /*fine=*/true, rng, &stroke, &instance);
  }
  if (stroke.points_W.empty()) return Status::Ok();
  Result<semantics::LabelCommandResult> applied = e.semantic.ApplyStroke(stroke, kClasses[c].name);
  if (!applied.ok()) return applied.status();
  if (applied->voxels.empty()) return Status::Ok();
  painting->painted[c].push_back(instance);
  ++painting->sessions[c];
  painting->last_session[c] = static_cast<int64_t>(i);
  return Status::Ok();
}

// 1. The training walk: fuse, and paint a few instances of each class as they come into view,
// as a helper would: a class whose last session was kPaintEvery frames ago is painted again
// when the view shows a fresh instance of it. Returns the frames walked.
Result<uint64_t> TrainingWalk(const EvalScene& e, std::mt19937* rng, Painting* painting) {
  uint64_t train_frames = 0;
  for (uint64_t i = 0; i < kMaxTrainFrames; i += kFrameStep) {
    const bool every_class = std::all_of(painting->sessions.begin(), painting->sessions.end(),
                                         [](int n) { return n >= kMinInstancesPerClass; });
    if (i >= kMinTrainFrames && every_class) break;
    train_frames = i + kFrameStep;
    const RenderedFrame frame = Render(e.simulator, i);
    e.map.Fuse(frame.rgbd);
    for (size_t c = 0; c < kClasses.size(); ++c) {
      if (Status s = PaintSession(e, frame, i, c, rng, painting); !s.ok()) return s;
    }
    for (int round = 0; round < kTrainRoundsPerFrame; ++round) e.semantic.trainer().TrainRound();
  }
  return train_frames;
}

void PrintPaintedInstances(const SemanticMapper& semantic, const Painting& painting) {
  for (size_t c = 0; c < kClasses.size(); ++c) {
    Progress("semantics: %s painted on %d instances, %zu examples\n", kClasses[c].name,
             painting.sessions[c],
             semantic.classes().Find(kClasses[c].name).ok()
                 ? semantic.examples().size_of_class(*semantic.classes().Find(kClasses[c].name))
                 : size_t{0});
  }
}

// A few more rounds on the examples before freezing the forest (until a round over unchanged
// examples finds no split: TrainRound then returns false), then test mode.
semantics::BackgroundTrainer::Stats FreezeForest(SemanticMapper& semantic) {
  for (int round = 0; round < kMaxFinalRounds; ++round) {
    if (!semantic.trainer().TrainRound()) break;
  }
  semantic.SetMode(semantics::SemanticMode::kTest);
  return semantic.trainer().stats();
}

ClassIds ClassIdsOf(const SemanticMapper& semantic) {
  ClassIds class_ids{};
  for (size_t c = 0; c < kClasses.size(); ++c) {
    const Result<semantics::ClassId> id = semantic.classes().Find(kClasses[c].name);
    class_ids[c] = id.ok() ? *id : semantics::kNoClass;
  }
  return class_ids;
}

// What the test walk measured.
struct TestWalk {
  std::array<uint64_t, kClasses.size()> px_total{}, px_correct{};
  std::vector<GtFrame> gt_frames;
  std::vector<double> update_ms, update_cpu_ms, select_ms, features_ms, predict_ms, crf_ms,
      predicted;
  int test_frames = 0;
};

// SemanticMapper::Update on the view of test frame i, timed.
void UpdateViewLabels(const EvalScene& e, uint64_t i, const RenderedFrame& frame,
                      const map::RenderedView& view, TestWalk* walk) {
  map::ViewFrustum frustum;
  frustum.camera = frame.rgbd.camera;
  frustum.T_W_C = frame.rgbd.T_W_C;
  frustum.depth_m = view.depth_m;
  // Generous: on the grazing facades beside the walkway many voxels share a pixel, and those a
  // little behind the raycast's first crossing are still the visible surface.
  frustum.depth_tolerance_m = 0.3;
  Stopwatch update_watch;
  const double cpu_before = ProcessCpuMs();
  const SemanticUpdateSummary summary = e.semantic.Update(frustum);
  walk->update_ms.push_back(update_watch.ElapsedMs());
  walk->update_cpu_ms.push_back(ProcessCpuMs() - cpu_before);
  walk->select_ms.push_back(summary.select_ms);
  walk->features_ms.push_back(summary.features_ms);
  walk->predict_ms.push_back(summary.predict_ms);
  walk->crf_ms.push_back(summary.crf_ms);
  walk->predicted.push_back(static_cast<double>(summary.predicted));
  if (walk->test_frames % 25 == 0) {
    Progress(
        "semantics: test frame %lu: %zu visible, %zu predicted (%zu changed), %zu written; "
        "select %.0f ms, features %.0f ms, forest %.0f ms, crf %.0f ms, update %.0f ms\n",
        i, summary.visible, summary.predicted, summary.changed, summary.written, summary.select_ms,
        summary.features_ms, summary.predict_ms, summary.crf_ms, walk->update_ms.back());
  }
}

// The label view (raycast + label grid) of a test frame against its class image.
void ScoreLabelView(const EvalScene& e, const RenderedFrame& frame, const map::RenderedView& view,
                    const ClassIds& class_ids, TestWalk* walk) {
  const PinholeCamera& cam = frame.rgbd.camera;
  const map::LabelView labels = map::RenderLabelView(e.map, view, cam, frame.rgbd.T_W_C,
                                                     server::ClassColoursOf(e.semantic.classes()));
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      if (!(view.depth_m.at<float>(v, u) > 0)) continue;
      const int c = EvalIndex(frame.truth.class_id.at<uint8_t>(v, u));
      if (c < 0) continue;
      ++walk->px_total[c];
      walk->px_correct[c] +=
          labels.class_id.at<uint16_t>(v, u) == class_ids[c] && class_ids[c] != semantics::kNoClass;
    }
  }
}

// 2. The test walk, frames [first, end): fuse, update the labels of the view, compare the label
// view with the truth; keep every kGtEvery-th frame's truth for the 3D ground truth.
TestWalk RunTestWalk(const EvalScene& e, uint64_t first, uint64_t end, const ClassIds& class_ids) {
  TestWalk walk;
  for (uint64_t i = first; i < end; i += kFrameStep) {
    const RenderedFrame frame = Render(e.simulator, i);
    e.map.Fuse(frame.rgbd);
    const PinholeCamera& cam = frame.rgbd.camera;
    const map::RenderedView view = e.map.Raycast(cam, frame.rgbd.T_W_C, map::RaycastOptions{});
    UpdateViewLabels(e, i, frame, view, &walk);
    ScoreLabelView(e, frame, view, class_ids, &walk);
    if (walk.test_frames % kGtEvery == 0) {
      walk.gt_frames.push_back({cam, frame.rgbd.T_W_C, frame.truth.depth_m, frame.truth.class_id,
                                frame.truth.surface_id});
    }
    ++walk.test_frames;
  }
  return walk;
}

// The ground truth of the surface voxels the test frames saw.
struct VoxelTruth {
  std::vector<semantics::VoxelKey> keys;
  std::vector<int> gt_class;
  std::vector<int> gt_bin_object;  // the bin object most frames show there (bins only, else -1)
  std::vector<float> gt_min_z;     // the nearest view depth
};

// 3. Ground truth of the surface voxels the test frames saw, by majority vote of the frames'
// class images at each voxel's projection, where the voxel is the visible surface.
VoxelTruth VoteVoxelTruth(const EvalScene& e, const std::vector<map::SurfaceVoxel>& voxels,
                          const std::vector<GtFrame>& gt_frames) {
  VoxelTruth truth;
  std::map<int, int> bin_object_votes;
  for (const map::SurfaceVoxel& voxel : voxels) {
    std::array<int, 16> votes{};
    bin_object_votes.clear();
    float min_z = 1e9f;
    for (const GtFrame& f : gt_frames) {
      const Eigen::Vector3d p_C = f.T_W_C.inverse() * voxel.centre_W.cast<double>();
      // Within the map's range (what it fuses and what its views render).
      if (p_C.z() < 0.1 || p_C.z() > e.map.options().max_depth_m) continue;
      const Eigen::Vector2d px = f.camera.Project(p_C);
      const int u = static_cast<int>(std::lround(px.x())),
                v = static_cast<int>(std::lround(px.y()));
      if (u < 0 || v < 0 || u >= f.camera.width || v >= f.camera.height) continue;
      if (std::abs(f.depth_m.at<float>(v, u) - p_C.z()) > 0.06) continue;
      const uint8_t id = f.class_id.at<uint8_t>(v, u);
      if (id < votes.size()) ++votes[id];
      if (id == sim::kBin) {
        const int surface = f.surface_id.at<uint16_t>(v, u);
        if (surface > 0) ++bin_object_votes[e.world.primitives()[surface - 1].object_id];
      }
      min_z = std::min(min_z, static_cast<float>(p_C.z()));
    }
    const int best = static_cast<int>(std::max_element(votes.begin(), votes.end()) - votes.begin());
    if (votes[best] == 0) continue;
    truth.keys.push_back(voxel.key);
    const auto most =
        std::max_element(bin_object_votes.begin(), bin_object_votes.end(),
                         [](const auto& a, const auto& b) { return a.second < b.second; });
    truth.gt_bin_object.push_back(best == sim::kBin && most != bin_object_votes.end() ? most->first
                                                                                      : -1);
    truth.gt_class.push_back(best);
    truth.gt_min_z.push_back(min_z);
  }
  return truth;
}

// The map's labels of the truth's voxels, counted per class (user-labelled voxels left out).
struct VoxelScores {
  std::array<uint64_t, kClasses.size()> total{}, correct{}, labelled{};
  std::array<std::array<uint64_t, 16>, kClasses.size()> confusion{};  // [truth][label class id]
  std::array<uint64_t, 6> unlabelled_by_z{};  // unlabelled voxels by nearest view depth, 4 m bins
};

VoxelScores ScoreVoxels(const VoxelTruth& truth, const std::vector<semantics::VoxelLabel>& labels,
                        const ClassIds& class_ids) {
  VoxelScores s;
  for (size_t k = 0; k < truth.keys.size(); ++k) {
    const int c = EvalIndex(static_cast<uint8_t>(truth.gt_class[k]));
    if (c < 0 || labels[k].provenance == semantics::Provenance::kUser) continue;
    ++s.total[c];
    ++s.confusion[c][std::min<int>(labels[k].class_id, 15)];
    if (labels[k].class_id == semantics::kNoClass)
      ++s.unlabelled_by_z[std::min(5, static_cast<int>(truth.gt_min_z[k] / 4))];
    s.labelled[c] += labels[k].class_id != semantics::kNoClass;
    s.correct[c] += labels[k].class_id == class_ids[c] && class_ids[c] != semantics::kNoClass;
  }
  return s;
}

// " name=count" for label class ids [0, n) of one row of counts (zeros left out if asked).
std::string LabelCounts(const SemanticMapper& semantic, const std::array<uint64_t, 16>& counts,
                        size_t n, bool skip_zero) {
  std::string row;
  for (size_t l = 0; l < n; ++l) {
    if (skip_zero && counts[l] == 0) continue;
    const auto* info =
        l == 0 ? nullptr : semantic.classes().Get(static_cast<semantics::ClassId>(l));
    row.append(" ").append(l == 0 ? "none" : info ? info->name : "?");
    row.append("=").append(std::to_string(counts[l]));
  }
  return row;
}

// Bins by object: a bin's colour decides much of how the forest sees it, and the few painted
// bins are all it has seen. Each bin test voxel goes to the bin object most test frames show
// at its projection.
void PrintBinsByObject(const EvalScene& e, const VoxelTruth& truth,
                       const std::vector<semantics::VoxelLabel>& labels,
                       const std::vector<int>& painted_bins) {
  std::map<int, std::array<uint64_t, 16>> by_object;  // object id → voxels per label class id
  for (size_t k = 0; k < truth.keys.size(); ++k) {
    if (truth.gt_class[k] != sim::kBin || labels[k].provenance == semantics::Provenance::kUser) {
      continue;
    }
    ++by_object[truth.gt_bin_object[k]][std::min<int>(labels[k].class_id, 15)];
  }
  for (const auto& [object, row] : by_object) {
    cv::Vec3b bgr(0, 0, 0);
    for (const sim::Primitive& p : e.world.primitives()) {
      if (object > 0 && p.object_id == object) {
        bgr = e.world.materials()[p.material].base_bgr;
        break;
      }
    }
    const bool was_painted =
        std::find(painted_bins.begin(), painted_bins.end(), object) != painted_bins.end();
    Progress("semantics: bin object %d (BGR %d %d %d, %s):%s\n", object, bgr[0], bgr[1], bgr[2],
             was_painted ? "painted" : "unpainted",
             LabelCounts(e.semantic, row, row.size(), true).c_str());
  }
}

// Unlabelled voxels next to a labelled one: surfaces that moved by a voxel after their last
// update (fusion shifts the zero crossing), rather than surfaces no update saw.
void PrintUnlabelledNextToLabelled(const EvalScene& e, const VoxelTruth& truth,
                                   const std::vector<semantics::VoxelLabel>& labels) {
  const std::vector<semantics::VoxelKey>& keys = truth.keys;
  std::vector<semantics::VoxelKey> around;
  std::vector<int> owner;
  for (size_t k = 0; k < keys.size(); ++k) {
    if (labels[k].provenance != semantics::Provenance::kNone) continue;
    for (int dz = -1; dz <= 1; ++dz)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          if (dx == 0 && dy == 0 && dz == 0) continue;
          around.push_back({keys[k].x + dx, keys[k].y + dy, keys[k].z + dz});
          owner.push_back(static_cast<int>(k));
        }
  }
  const std::vector<semantics::VoxelLabel> near = e.map.ReadLabels(around);
  std::vector<bool> has_near(keys.size(), false);
  for (size_t n = 0; n < near.size(); ++n) {
    if (near[n].provenance != semantics::Provenance::kNone) has_near[owner[n]] = true;
  }
  std::array<uint64_t, kClasses.size()> none{}, none_near{};
  for (size_t k = 0; k < keys.size(); ++k) {
    const int c = EvalIndex(static_cast<uint8_t>(truth.gt_class[k]));
    if (c < 0 || labels[k].provenance != semantics::Provenance::kNone) continue;
    ++none[c];
    none_near[c] += has_near[k];
  }
  for (size_t c = 0; c < kClasses.size(); ++c) {
    Progress("semantics: %s: %lu unlabelled, %lu of them next to a labelled voxel\n",
             kClasses[c].name, none[c], none_near[c]);
  }
}

// The diagnostics on stderr: per class the labels of its 3D truth, bins by object, and where
// the unlabelled voxels are.
void PrintDiagnostics(const EvalScene& e, const VoxelTruth& truth,
                      const std::vector<semantics::VoxelLabel>& labels, const VoxelScores& scores,
                      const Painting& painting) {
  for (size_t c = 0; c < kClasses.size(); ++c) {
    Progress("semantics: 3D truth %s:%s\n", kClasses[c].name,
             LabelCounts(e.semantic, scores.confusion[c], kClasses.size() + 1, false).c_str());
  }
  PrintBinsByObject(e, truth, labels, painting.painted[EvalIndex(sim::kBin)]);
  PrintUnlabelledNextToLabelled(e, truth, labels);
  const std::array<uint64_t, 6>& by_z = scores.unlabelled_by_z;
  Progress(
      "semantics: unlabelled voxels by nearest GT view depth (4 m bins): %lu %lu %lu %lu %lu %lu\n",
      by_z[0], by_z[1], by_z[2], by_z[3], by_z[4], by_z[5]);
}

// acc3d_*, acc3d_labelled_*, acc2d_*, voxels3d_* and labelled_percent_3d.
void AddAccuracyMetrics(const VoxelScores& s, const TestWalk& walk, Metrics* metrics) {
  double acc3d_sum = 0;
  int acc3d_n = 0;
  for (size_t c = 0; c < kClasses.size(); ++c) {
    const double acc = s.total[c] ? 100.0 * s.correct[c] / s.total[c] : NAN;
    metrics->push_back({std::string("acc3d_") + kClasses[c].name, acc});
    if (s.total[c]) acc3d_sum += acc, ++acc3d_n;
  }
  metrics->push_back({"acc3d_mean", acc3d_n ? acc3d_sum / acc3d_n : NAN});
  // The same over labelled voxels only: how often a label, where there is one, is right.
  for (size_t c = 0; c < kClasses.size(); ++c) {
    metrics->push_back({std::string("acc3d_labelled_") + kClasses[c].name,
                        s.labelled[c] ? 100.0 * s.correct[c] / s.labelled[c] : NAN});
  }
  for (size_t c = 0; c < kClasses.size(); ++c) {
    metrics->push_back({std::string("acc2d_") + kClasses[c].name,
                        walk.px_total[c] ? 100.0 * walk.px_correct[c] / walk.px_total[c] : NAN});
  }
  uint64_t all_total = 0, all_labelled = 0;
  for (size_t c = 0; c < kClasses.size(); ++c) {
    all_total += s.total[c];
    all_labelled += s.labelled[c];
    metrics->push_back(
        {std::string("voxels3d_") + kClasses[c].name, static_cast<double>(s.total[c])});
  }
  metrics->push_back({"labelled_percent_3d", all_total ? 100.0 * all_labelled / all_total : NAN});
}

// stroke_voxel_percent, stroke_surface_voxel_percent, user_voxels and labelled_voxels.
void AddStrokeShareMetrics(const EvalScene& e, const std::vector<map::SurfaceVoxel>& voxels,
                           Metrics* metrics) {
  const map::LabelCounts counts = e.map.CountLabels();
  metrics->push_back(
      {"stroke_voxel_percent",
       counts.labelled() ? 100.0 * counts.by_provenance[1] / counts.labelled() : NAN});
  // The same share among labelled surface voxels only (labels also sit on voxels next to the
  // surface, see SemanticMapperOptions::label_normal_neighbours).
  std::vector<semantics::VoxelKey> all_keys;
  all_keys.reserve(voxels.size());
  for (const map::SurfaceVoxel& voxel : voxels) all_keys.push_back(voxel.key);
  uint64_t labelled_surface = 0, user_surface = 0;
  for (const semantics::VoxelLabel& label : e.map.ReadLabels(all_keys)) {
    labelled_surface += label.provenance != semantics::Provenance::kNone;
    user_surface += label.provenance == semantics::Provenance::kUser;
  }
  metrics->push_back({"stroke_surface_voxel_percent",
                      labelled_surface ? 100.0 * user_surface / labelled_surface : NAN});
  metrics->push_back({"user_voxels", static_cast<double>(counts.by_provenance[1])});
  metrics->push_back({"labelled_voxels", static_cast<double>(counts.labelled())});
}

// SemanticMapper::Update per test frame (what the server runs per view): median, p95, and the
// median of each stage.
void AddUpdateTimeMetrics(const TestWalk& walk, Metrics* metrics) {
  const auto quantile = [](std::vector<double> v, double q) {
    if (v.empty()) return static_cast<double>(NAN);
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
  };
  metrics->push_back({"update_ms_median", quantile(walk.update_ms, 0.5)});
  metrics->push_back({"semantic_update_ms", quantile(walk.update_ms, 0.5)});
  metrics->push_back({"semantic_update_ms_p95", quantile(walk.update_ms, 0.95)});
  // CPU time of the process during Update (the trainer sleeps in test mode): on an idle machine
  // the wall time is about this over the cores, whatever else shares them now.
  metrics->push_back({"semantic_update_cpu_ms", quantile(walk.update_cpu_ms, 0.5)});
  metrics->push_back({"semantic_select_ms", quantile(walk.select_ms, 0.5)});
  metrics->push_back({"semantic_features_ms", quantile(walk.features_ms, 0.5)});
  metrics->push_back({"semantic_predict_ms", quantile(walk.predict_ms, 0.5)});
  metrics->push_back({"semantic_crf_ms", quantile(walk.crf_ms, 0.5)});
  metrics->push_back({"semantic_predicted_voxels", quantile(walk.predicted, 0.5)});
}

// test_frames, train_walk_frames, helper_detours and painted_instances_*.
void AddWalkMetrics(const TestWalk& walk, uint64_t train_frames, const Painting& painting,
                    Metrics* metrics) {
  metrics->push_back({"test_frames", static_cast<double>(walk.test_frames)});
  metrics->push_back({"train_walk_frames", static_cast<double>(train_frames)});
  metrics->push_back({"helper_detours", static_cast<double>(painting.detours)});
  for (size_t c = 0; c < kClasses.size(); ++c) {
    metrics->push_back({std::string("painted_instances_") + kClasses[c].name,
                        static_cast<double>(painting.sessions[c])});
  }
}

Result<Metrics> RunSemanticsEval(const SuiteOptions& options) {
  Result<map::TsdfMapOptions> map_options = MapOptionsFor(options);
  if (!map_options.ok()) return map_options.status();
  sim::StreetSimOptions sim_options;
  sim_options.seed = options.seed > 0 ? static_cast<uint32_t>(options.seed) : 1;
  sim_options.rig.width = 320;
  sim_options.rig.height = 240;
  sim_options.rig.focal_px = 250;
  Result<std::unique_ptr<sim::StreetSimulator>> simulator =
      sim::StreetSimulator::Create(sim_options);
  if (!simulator.ok()) return simulator.status();

  map::TsdfMap map(*map_options);
  SemanticMapperOptions mapper_options;
  mapper_options.predict_budget = 16000;      // a walk's view brings ~5–10 k new voxels per frame
  mapper_options.trainer.run_thread = false;  // rounds per frame (kTrainRoundsPerFrame)
  Result<std::unique_ptr<SemanticMapper>> mapper = SemanticMapper::Create(&map, mapper_options);
  if (!mapper.ok()) return mapper.status();
  SemanticMapper& semantic = **mapper;
  semantic.SetMode(semantics::SemanticMode::kTrain);
  const EvalScene e{**simulator, (*simulator)->world(), map, semantic};

  Stopwatch watch;
  std::mt19937 rng(5);
  Painting painting;
  const Result<uint64_t> trained = TrainingWalk(e, &rng, &painting);
  if (!trained.ok()) return trained.status();
  const uint64_t train_frames = *trained;
  const double train_walk_s = watch.ElapsedMs() / 1000.0;
  PrintPaintedInstances(semantic, painting);
  const semantics::BackgroundTrainer::Stats trainer_stats = FreezeForest(semantic);
  Progress(
      "semantics: training walk of %lu frames (%.1f s of walk) in %.1f s, trainer %lu "
      "updates, %zu nodes\n",
      train_frames, (**simulator).FrameTimeS(train_frames), train_walk_s, trainer_stats.updates,
      trainer_stats.nodes);

  // The test walk: the rest of one loop.
  const uint64_t loop_frames = static_cast<uint64_t>(
      (**simulator).walk().LoopLengthM() / sim::StreetWalk::kMeanSpeedMps * sim_options.rate_hz);
  const ClassIds class_ids = ClassIdsOf(semantic);
  watch.Restart();
  const TestWalk walk =
      RunTestWalk(e, train_frames, std::max(loop_frames, train_frames + 300), class_ids);
  const double test_walk_s = watch.ElapsedMs() / 1000.0;

  const std::vector<map::SurfaceVoxel> voxels =
      map.SurfaceVoxels(std::numeric_limits<size_t>::max());
  const VoxelTruth truth = VoteVoxelTruth(e, voxels, walk.gt_frames);
  const std::vector<semantics::VoxelLabel> labels = map.ReadLabels(truth.keys);
  const VoxelScores scores = ScoreVoxels(truth, labels, class_ids);
  PrintDiagnostics(e, truth, labels, scores, painting);

  Metrics metrics;
  AddAccuracyMetrics(scores, walk, &metrics);
  AddStrokeShareMetrics(e, voxels, &metrics);
  metrics.push_back({"trainer_updates", static_cast<double>(trainer_stats.updates)});
  AddUpdateTimeMetrics(walk, &metrics);
  AddWalkMetrics(walk, train_frames, painting, &metrics);
  metrics.push_back({"street_seed", static_cast<double>(sim_options.seed)});
  metrics.push_back({"train_walk_s", train_walk_s});
  metrics.push_back({"test_walk_s", test_walk_s});
  return metrics;
}

}  // namespace

Suite SemanticsEvalSuite() {
  return {"semantics",
          "street sim (320x240, every 2nd frame): paint strokes, train, test; per-class 3D/2D "
          "accuracy vs ground truth",
          {"threads", "seed"},
          RunSemanticsEval};
}

}  // namespace paintbrush::bench
