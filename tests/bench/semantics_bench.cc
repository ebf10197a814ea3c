// Bench suite "semantics": the per-frame and background costs of semantic learning on a synthetic
// street of ~100 k surface voxels at 4 cm (road, kerb and pavement, a facade, trees, bins, a far
// wall as background): VOP features, forest prediction for 8192 voxels, one background forest
// update (add a batch of examples, split within the budget, publish a snapshot), and one
// mean-field update over every voxel. Plain C++ semantics code only; no map, no data files.
#include <time.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "common/stage_timer.h"
#include "server/semantics/mean_field.h"
#include "server/semantics/streaming_forest.h"
#include "server/semantics/vop_features.h"
#include "tests/bench/bench_suites.h"

namespace paintbrush::bench {
namespace {

using semantics::ClassId;
using semantics::VoxelKey;

constexpr float kVoxel = 0.04f;
constexpr int kClasses = 7;  // ids 1..6: background, building, road, pavement, tree, bin

struct StreetVoxel {
  VoxelKey key;
  Eigen::Vector3f rgb;
  Eigen::Vector3f normal;
  ClassId label;
};

// The street: x along it (10 m), road y in [0, 6) m, kerb and pavement (12 cm up) to y = 8 m, the
// facade at y = 8 m, three trees and two bins on the pavement, a far wall at y = -3 m.
std::vector<StreetVoxel> SyntheticStreet() {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> noise(-1.0f, 1.0f);
  std::vector<StreetVoxel> voxels;
  const auto add = [&](int x, int y, int z, Eigen::Vector3f rgb, Eigen::Vector3f normal,
                       ClassId label) {
    rgb += Eigen::Vector3f::Constant(0.04f * noise(rng));
    voxels.push_back({{x, y, z}, rgb.cwiseMax(0.0f).cwiseMin(1.0f), normal, label});
  };
  const Eigen::Vector3f up = Eigen::Vector3f::UnitZ(), toward_road = -Eigen::Vector3f::UnitY();
  for (int x = 0; x < 250; ++x) {
    for (int y = 0; y < 150; ++y) {  // road, with a dashed centre line
      const bool line = y >= 74 && y < 77 && (x / 25) % 2 == 0;
      add(x, y, 0,
          line ? Eigen::Vector3f(0.85f, 0.85f, 0.8f) : Eigen::Vector3f(0.25f, 0.25f, 0.27f), up, 3);
    }
    for (int z = 0; z < 3; ++z) add(x, 150, z, {0.6f, 0.6f, 0.58f}, toward_road, 4);  // kerb
    for (int y = 151; y < 200; ++y) {  // pavement slabs
      const bool joint = y % 15 == 0 || x % 15 == 0;
      add(x, y, 3,
          joint ? Eigen::Vector3f(0.4f, 0.38f, 0.35f) : Eigen::Vector3f(0.62f, 0.58f, 0.52f), up,
          4);
    }
    for (int z = 3; z < 120; ++z) {  // brick facade with windows
      const bool window = (x % 50) >= 15 && (x % 50) < 35 && (z % 40) >= 12 && (z % 40) < 32;
      const bool mortar = z % 3 == 0 || (x + 3 * (z / 3)) % 6 == 0;
      const Eigen::Vector3f rgb = window   ? Eigen::Vector3f(0.15f, 0.2f, 0.3f)
                                  : mortar ? Eigen::Vector3f(0.75f, 0.72f, 0.68f)
                                           : Eigen::Vector3f(0.62f, 0.3f, 0.22f);
      add(x, 200, z, rgb, toward_road, 2);
    }
    for (int z = 0; z < 40; ++z) add(x, -75, z, {0.45f, 0.5f, 0.55f}, Eigen::Vector3f::UnitY(), 1);
  }
  // Shells one voxel thick: tree crowns (spheres) and bins (cylinders), normals outward.
  const auto sphere = [&](Eigen::Vector3f c, float r, ClassId label) {
    const int n = static_cast<int>(std::ceil(r / kVoxel)) + 1;
    const VoxelKey o = semantics::VoxelKeyAt(c, kVoxel);
    for (int dz = -n; dz <= n; ++dz)
      for (int dy = -n; dy <= n; ++dy)
        for (int dx = -n; dx <= n; ++dx) {
          const VoxelKey k{o.x + dx, o.y + dy, o.z + dz};
          const Eigen::Vector3f d = semantics::VoxelCentre(k, kVoxel) - c;
          if (std::abs(d.norm() - r) > 0.5f * kVoxel) continue;
          const float g = 0.35f + 0.15f * noise(rng);
          add(k.x, k.y, k.z, {0.2f, g, 0.12f}, d.normalized(), label);
        }
  };
  const auto cylinder = [&](Eigen::Vector3f base, float r, float h, ClassId label) {
    const int n = static_cast<int>(std::ceil(r / kVoxel)) + 1;
    const VoxelKey o = semantics::VoxelKeyAt(base, kVoxel);
    const int height = static_cast<int>(h / kVoxel);
    for (int dz = 0; dz < height; ++dz)
      for (int dy = -n; dy <= n; ++dy)
        for (int dx = -n; dx <= n; ++dx) {
          const VoxelKey k{o.x + dx, o.y + dy, o.z + dz};
          Eigen::Vector3f d = semantics::VoxelCentre(k, kVoxel) - base;
          d.z() = 0;
          const bool side = std::abs(d.norm() - r) <= 0.5f * kVoxel;
          const bool top = dz == height - 1 && d.norm() < r;
          if (!side && !top) continue;
          add(k.x, k.y, k.z, {0.1f, 0.3f, 0.15f}, top ? Eigen::Vector3f::UnitZ() : d.normalized(),
              label);
        }
  };
  for (const float x : {1.5f, 5.0f, 8.5f}) sphere({x, 7.0f, 3.0f}, 0.8f, 5);
  for (const float x : {3.2f, 6.8f}) cylinder({x, 6.6f, 0.14f}, 0.3f, 1.0f, 6);
  return voxels;
}

// CPU time of the whole process (every thread), ms: unlike wall time, hardly affected by other
// programs on the same cores. For a parallel step, an idle machine's wall time ≈ cpu / cores.
double ProcessCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return static_cast<double>(t.tv_sec) * 1e3 + static_cast<double>(t.tv_nsec) * 1e-6;
}

double Median(std::vector<double> values) { return Summarise(std::move(values)).median_ms; }
// The fastest run: the best estimate of the cost on an idle machine (others share these cores).
double Fastest(const std::vector<double>& values) {
  return values.empty() ? 0.0 : *std::min_element(values.begin(), values.end());
}

Result<Metrics> RunSemanticsBench(const SuiteOptions& options) {
  const int repeat = options.repeat > 0 ? options.repeat : 30;
  const std::vector<StreetVoxel> street = SyntheticStreet();
  Progress("semantics: synthetic street of %zu surface voxels\n", street.size());

  // --- VOP features of a random 8192 (the per-frame prediction budget) and a training sample.
  semantics::VoxelColourSource colours(kVoxel);
  for (const StreetVoxel& v : street) colours.Set(v.key, v.rgb);
  const semantics::VopOptions vop;
  const size_t dim = static_cast<size_t>(semantics::VopFeatureSize(vop));
  std::mt19937_64 rng(5);
  std::vector<size_t> order(street.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  constexpr size_t kPredict = 8192, kTrain = 8192;
  std::vector<semantics::SurfacePoint> points;
  std::vector<ClassId> labels;
  for (size_t i = 0; i < kPredict + kTrain; ++i) {
    const StreetVoxel& v = street[order[i]];
    points.push_back({semantics::VoxelCentre(v.key, kVoxel), v.normal});
    labels.push_back(v.label);
  }
  std::vector<float> features(points.size() * dim);
  std::vector<double> vop_ms, vop_cpu_ms;
  for (int r = 0; r < 3; ++r) {
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    semantics::ComputeVops(colours, std::span(points).first(kPredict), vop, features.data());
    vop_ms.push_back(watch.ElapsedMs());
    vop_cpu_ms.push_back(ProcessCpuMs() - cpu);
  }
  semantics::ComputeVops(colours, std::span(points).subspan(kPredict), vop,
                         features.data() + kPredict * dim);
  const float* train = features.data() + kPredict * dim;
  const ClassId* train_labels = labels.data() + kPredict;

  // --- Forest updates as the background trainer runs them: a batch, an update, a snapshot.
  const semantics::StreamingForestOptions forest_options;
  semantics::StreamingForest forest(forest_options, static_cast<int>(dim));
  const semantics::BackgroundTrainerOptions trainer_options;
  const size_t batch = trainer_options.examples_per_update;
  std::vector<double> update_ms, update_cpu_ms;  // single-threaded: cpu ≈ idle wall time
  size_t nodes = 0;
  for (int u = 0; u < repeat; ++u) {
    std::vector<float> f;
    std::vector<ClassId> l;
    for (size_t i = 0; i < batch; ++i) {
      const size_t j = rng() % kTrain;
      f.insert(f.end(), train + j * dim, train + (j + 1) * dim);
      l.push_back(train_labels[j]);
    }
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    forest.AddExamples(f.data(), l.data(), batch);
    nodes = forest.Update().nodes;
    const semantics::ForestModel snapshot = forest.Snapshot();
    update_ms.push_back(watch.ElapsedMs());
    update_cpu_ms.push_back(ProcessCpuMs() - cpu);
  }
  const semantics::ForestModel model = forest.Snapshot();
  Progress("semantics: %d forest updates, %zu nodes, median %.1f ms\n", repeat, nodes,
           Median(update_ms));
  // The worst case: 20 % of the labels wrong, so leaves stay impure and every update spends its
  // whole split budget (this street is easy enough that the forest above soon stops splitting).
  semantics::StreamingForest noisy(forest_options, static_cast<int>(dim));
  std::vector<double> full_budget_ms, full_budget_cpu_ms;
  int full_budget_updates = 0;
  for (int u = 0; u < repeat; ++u) {
    std::vector<float> f;
    std::vector<ClassId> l;
    for (size_t i = 0; i < batch; ++i) {
      const size_t j = rng() % kTrain;
      f.insert(f.end(), train + j * dim, train + (j + 1) * dim);
      l.push_back(rng() % 5 == 0 ? static_cast<ClassId>(1 + rng() % 6) : train_labels[j]);
    }
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    noisy.AddExamples(f.data(), l.data(), batch);
    const semantics::StreamingForest::UpdateSummary summary = noisy.Update();
    const semantics::ForestModel snapshot = noisy.Snapshot();
    full_budget_ms.push_back(watch.ElapsedMs());
    full_budget_cpu_ms.push_back(ProcessCpuMs() - cpu);
    full_budget_updates += summary.splits == forest_options.split_budget;
  }
  Progress("semantics: noisy labels: %d of %d updates used the whole budget, median %.1f ms\n",
           full_budget_updates, repeat, Median(full_budget_ms));

  // --- Prediction for the per-frame budget.
  std::vector<float> posteriors(kPredict * model.num_classes());
  std::vector<double> predict_ms, predict_cpu_ms;
  for (int r = 0; r < std::max(repeat, 50); ++r) {
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    model.Predict(features.data(), kPredict, posteriors.data());
    predict_ms.push_back(watch.ElapsedMs());
    predict_cpu_ms.push_back(ProcessCpuMs() - cpu);
  }
  size_t correct = 0;
  for (size_t i = 0; i < kPredict; ++i) {
    const float* p = &posteriors[i * model.num_classes()];
    correct += static_cast<ClassId>(std::max_element(p, p + model.num_classes()) - p) == labels[i];
  }
  const double forest_accuracy = static_cast<double>(correct) / kPredict;
  Progress("semantics: predict %zu voxels median %.2f ms, held-out accuracy %.3f\n", kPredict,
           Median(predict_ms), forest_accuracy);

  // --- Mean-field over every voxel: unaries as a forest gives them (right class on top for 75 %
  // of voxels, with a modest margin), 1 % user-painted.
  semantics::MeanFieldProblem problem;
  problem.num_classes = kClasses;
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  size_t unary_correct = 0;
  for (const StreetVoxel& v : street) {
    problem.keys.push_back(v.key);
    problem.positions_W.push_back(semantics::VoxelCentre(v.key, kVoxel));
    problem.colours.push_back(semantics::RgbToLab(v.rgb));
    problem.normals_W.push_back(v.normal);
    problem.fixed_labels.push_back(uniform(rng) < 0.01f ? v.label : semantics::kNoClass);
    const ClassId top = uniform(rng) < 0.75f ? v.label : static_cast<ClassId>(1 + rng() % 6);
    unary_correct += top == v.label;
    problem.unaries.push_back(0);  // class 0: never
    for (int c = 1; c < kClasses; ++c) {
      problem.unaries.push_back(c == top ? 0.35f + 0.1f * uniform(rng)
                                         : 0.1f * uniform(rng) + 0.05f);
    }
  }
  semantics::MeanFieldCrf crf;
  std::vector<double> build_ms, build_cpu_ms, meanfield_ms;
  for (int r = 0; r < 3; ++r) {
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    if (Status s = crf.SetProblem(problem); !s.ok()) return s;
    build_ms.push_back(watch.ElapsedMs());
    build_cpu_ms.push_back(ProcessCpuMs() - cpu);
  }
  std::vector<double> meanfield_cpu_ms;
  for (int r = 0; r < repeat; ++r) {
    const double cpu = ProcessCpuMs();
    Stopwatch watch;
    crf.Iterate(1);
    meanfield_ms.push_back(watch.ElapsedMs());
    meanfield_cpu_ms.push_back(ProcessCpuMs() - cpu);
  }
  const std::vector<ClassId> crf_labels = crf.Labels();
  size_t crf_correct = 0;
  for (size_t i = 0; i < street.size(); ++i) crf_correct += crf_labels[i] == street[i].label;
  Progress(
      "semantics: mean-field over %zu voxels (%zu edges): update median %.2f ms, "
      "accuracy %.3f (unaries %.3f)\n",
      street.size(), crf.num_edges(), Median(meanfield_ms),
      static_cast<double>(crf_correct) / street.size(),
      static_cast<double>(unary_correct) / street.size());

  return Metrics{
      {"forest_predict_ms", Median(predict_ms)},
      {"forest_predict_ms_min", Fastest(predict_ms)},
      {"forest_predict_cpu_ms", Median(predict_cpu_ms)},
      {"forest_predict_ms_p95", Summarise(predict_ms).p95_ms},
      {"forest_predict_voxels", static_cast<double>(kPredict)},
      {"forest_update_ms", Median(update_ms)},
      {"forest_update_ms_min", Fastest(update_ms)},
      {"forest_update_cpu_ms", Median(update_cpu_ms)},
      {"forest_update_ms_p95", Summarise(update_ms).p95_ms},
      {"forest_update_examples", static_cast<double>(batch)},
      {"forest_update_full_budget_ms", Median(full_budget_ms)},
      {"forest_update_full_budget_ms_min", Fastest(full_budget_ms)},
      {"forest_update_full_budget_cpu_ms", Median(full_budget_cpu_ms)},
      {"forest_update_full_budget_ms_p95", Summarise(full_budget_ms).p95_ms},
      {"forest_split_budget", static_cast<double>(forest_options.split_budget)},
      {"forest_nodes", static_cast<double>(nodes)},
      {"forest_heldout_accuracy", forest_accuracy},
      {"vop_ms_8192", Median(vop_ms)},
      {"vop_cpu_ms_8192", Median(vop_cpu_ms)},
      {"feature_dim", static_cast<double>(dim)},
      {"meanfield_ms", Median(meanfield_ms)},
      {"meanfield_ms_min", Fastest(meanfield_ms)},
      {"meanfield_cpu_ms", Median(meanfield_cpu_ms)},
      {"meanfield_ms_p95", Summarise(meanfield_ms).p95_ms},
      {"meanfield_build_ms", Median(build_ms)},
      {"meanfield_build_cpu_ms", Median(build_cpu_ms)},
      {"meanfield_voxels", static_cast<double>(street.size())},
      {"meanfield_edges", static_cast<double>(crf.num_edges())},
      {"meanfield_accuracy", static_cast<double>(crf_correct) / street.size()},
      {"unary_accuracy", static_cast<double>(unary_correct) / street.size()},
  };
}

}  // namespace

Suite SemanticsBenchSuite() {
  return {"semantics",
          "synthetic street (~100 k voxels): VOP features, forest predict (8192) and update, "
          "one mean-field update",
          {"repeat"},
          RunSemanticsBench};
}

}  // namespace paintbrush::bench
