// Bench suite "semantics": the per-frame and background costs of semantic learning on a synthetic
// street of ~100 k surface voxels at 4 cm (road, kerb and pavement, a facade, trees, bins, a far
// wall as background): VOP features, forest prediction for 8192 voxels, one background forest
// update (add a batch of examples, split within the budget, publish a snapshot), and one
// mean-field update over every voxel. Plain C++ semantics code only; no map, no data files.
#include <time.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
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

constexpr size_t kPredict = 8192, kTrain = 8192;

// Times of repeated runs of one step: wall and process CPU, ms.
struct StepTimes {
  std::vector<double> ms, cpu_ms;
};

// Runs `step` once, adding its wall and CPU time to `times`.
template <typename Step>
void TimeStep(StepTimes* times, Step&& step) {
  const double cpu = ProcessCpuMs();
  Stopwatch watch;
  step();
  times->ms.push_back(watch.ElapsedMs());
  times->cpu_ms.push_back(ProcessCpuMs() - cpu);
}

// VOP features of a random kPredict voxels (the per-frame prediction budget, timed) followed by a
// training sample of kTrain.
struct StreetFeatures {
  size_t dim = 0;
  std::vector<float> features;  // (kPredict + kTrain) × dim
  std::vector<ClassId> labels;
  StepTimes vop;

  const float* train() const { return features.data() + kPredict * dim; }
  const ClassId* train_labels() const { return labels.data() + kPredict; }
};

StreetFeatures ComputeFeatures(const std::vector<StreetVoxel>& street, std::mt19937_64* rng) {
  semantics::VoxelColourSource colours(kVoxel);
  for (const StreetVoxel& v : street) colours.Set(v.key, v.rgb);
  const semantics::VopOptions vop;
  StreetFeatures out;
  out.dim = static_cast<size_t>(semantics::VopFeatureSize(vop));
  std::vector<size_t> order(street.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), *rng);
  std::vector<semantics::SurfacePoint> points;
  for (size_t i = 0; i < kPredict + kTrain; ++i) {
    const StreetVoxel& v = street[order[i]];
    points.push_back({semantics::VoxelCentre(v.key, kVoxel), v.normal});
    out.labels.push_back(v.label);
  }
  out.features.resize(points.size() * out.dim);
  for (int r = 0; r < 3; ++r) {
    TimeStep(&out.vop, [&] {
      semantics::ComputeVops(colours, std::span(points).first(kPredict), vop, out.features.data());
    });
  }
  semantics::ComputeVops(colours, std::span(points).subspan(kPredict), vop,
                         out.features.data() + kPredict * out.dim);
  return out;
}

// Forest updates as the background trainer runs them: a batch, an update, a snapshot.
struct ForestRun {
  StepTimes times;
  size_t nodes = 0;             // after the last update
  int full_budget_updates = 0;  // updates that used the whole split budget
};

// `repeat` updates of `forest` on batches drawn from the training sample; with `noisy`, 20 % of
// the batches' labels are random.
ForestRun TimeForestUpdates(semantics::StreamingForest* forest, const StreetFeatures& street,
                            size_t batch, int split_budget, bool noisy, int repeat,
                            std::mt19937_64* rng) {
  const size_t dim = street.dim;
  const float* train = street.train();
  const ClassId* train_labels = street.train_labels();
  ForestRun run;
  for (int u = 0; u < repeat; ++u) {
    std::vector<float> f;
    std::vector<ClassId> l;
    for (size_t i = 0; i < batch; ++i) {
      const size_t j = (*rng)() % kTrain;
      f.insert(f.end(), train + j * dim, train + (j + 1) * dim);
      if (noisy) {
        l.push_back((*rng)() % 5 == 0 ? static_cast<ClassId>(1 + (*rng)() % 6) : train_labels[j]);
      } else {
        l.push_back(train_labels[j]);
      }
    }
    semantics::StreamingForest::UpdateSummary summary;
    TimeStep(&run.times, [&] {
      forest->AddExamples(f.data(), l.data(), batch);
      summary = forest->Update();
      const semantics::ForestModel snapshot = forest->Snapshot();
    });
    run.nodes = summary.nodes;
    run.full_budget_updates += summary.splits == split_budget;
  }
  return run;
}

// Prediction for the per-frame budget, timed, and its accuracy on those (held-out) voxels.
struct PredictRun {
  StepTimes times;
  double accuracy = 0;
};

PredictRun TimePrediction(const semantics::ForestModel& model, const StreetFeatures& street,
                          int repeat) {
  PredictRun run;
  std::vector<float> posteriors(kPredict * model.num_classes());
  for (int r = 0; r < std::max(repeat, 50); ++r) {
    TimeStep(&run.times,
             [&] { model.Predict(street.features.data(), kPredict, posteriors.data()); });
  }
  size_t correct = 0;
  for (size_t i = 0; i < kPredict; ++i) {
    const float* p = &posteriors[i * model.num_classes()];
    correct +=
        static_cast<ClassId>(std::max_element(p, p + model.num_classes()) - p) == street.labels[i];
  }
  run.accuracy = static_cast<double>(correct) / kPredict;
  return run;
}

// Mean-field over every voxel: unaries as a forest gives them (right class on top for 75 % of
// voxels, with a modest margin), 1 % user-painted. `unary_correct`: voxels whose top unary is
// their class.
semantics::MeanFieldProblem StreetProblem(const std::vector<StreetVoxel>& street,
                                          std::mt19937_64* rng, size_t* unary_correct) {
  semantics::MeanFieldProblem problem;
  problem.num_classes = kClasses;
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  *unary_correct = 0;
  for (const StreetVoxel& v : street) {
    problem.keys.push_back(v.key);
    problem.positions_W.push_back(semantics::VoxelCentre(v.key, kVoxel));
    problem.colours.push_back(semantics::RgbToLab(v.rgb));
    problem.normals_W.push_back(v.normal);
    problem.fixed_labels.push_back(uniform(*rng) < 0.01f ? v.label : semantics::kNoClass);
    const ClassId top = uniform(*rng) < 0.75f ? v.label : static_cast<ClassId>(1 + (*rng)() % 6);
    *unary_correct += top == v.label;
    problem.unaries.push_back(0);  // class 0: never
    for (int c = 1; c < kClasses; ++c) {
      problem.unaries.push_back(c == top ? 0.35f + 0.1f * uniform(*rng)
                                         : 0.1f * uniform(*rng) + 0.05f);
    }
  }
  return problem;
}

struct MeanFieldRun {
  StepTimes build, iterate;
  size_t edges = 0;
  size_t correct = 0;  // voxels labelled with their class after the updates
};

Result<MeanFieldRun> TimeMeanField(const semantics::MeanFieldProblem& problem,
                                   const std::vector<StreetVoxel>& street, int repeat) {
  MeanFieldRun run;
  semantics::MeanFieldCrf crf;
  for (int r = 0; r < 3; ++r) {
    Status status;
    TimeStep(&run.build, [&] { status = crf.SetProblem(problem); });
    if (!status.ok()) return status;
  }
  for (int r = 0; r < repeat; ++r) TimeStep(&run.iterate, [&] { crf.Iterate(1); });
  const std::vector<ClassId> crf_labels = crf.Labels();
  for (size_t i = 0; i < street.size(); ++i) run.correct += crf_labels[i] == street[i].label;
  run.edges = crf.num_edges();
  return run;
}

// Median, fastest, CPU median and p95 of a step, under `prefix` + _ms, _ms_min, _cpu_ms, _ms_p95.
void AddStepMetrics(const std::string& prefix, const StepTimes& t, Metrics* metrics) {
  metrics->push_back({prefix + "_ms", Median(t.ms)});
  metrics->push_back({prefix + "_ms_min", Fastest(t.ms)});
  metrics->push_back({prefix + "_cpu_ms", Median(t.cpu_ms)});
  metrics->push_back({prefix + "_ms_p95", Summarise(t.ms).p95_ms});
}

Result<Metrics> RunSemanticsBench(const SuiteOptions& options) {
  const int repeat = options.repeat > 0 ? options.repeat : 30;
  const std::vector<StreetVoxel> street = SyntheticStreet();
  Progress("semantics: synthetic street of %zu surface voxels\n", street.size());
  std::mt19937_64 rng(5);
  const StreetFeatures features = ComputeFeatures(street, &rng);

  const semantics::StreamingForestOptions forest_options;
  semantics::StreamingForest forest(forest_options, static_cast<int>(features.dim));
  const size_t batch = semantics::BackgroundTrainerOptions().examples_per_update;
  // Single-threaded: cpu ≈ idle wall time.
  const ForestRun updates = TimeForestUpdates(&forest, features, batch, forest_options.split_budget,
                                              /*noisy=*/false, repeat, &rng);
  const semantics::ForestModel model = forest.Snapshot();
  Progress("semantics: %d forest updates, %zu nodes, median %.1f ms\n", repeat, updates.nodes,
           Median(updates.times.ms));
  // The worst case: 20 % of the labels wrong, so leaves stay impure and every update spends its
  // whole split budget (this street is easy enough that the forest above soon stops splitting).
  semantics::StreamingForest noisy(forest_options, static_cast<int>(features.dim));
  const ForestRun full_budget = TimeForestUpdates(
      &noisy, features, batch, forest_options.split_budget, /*noisy=*/true, repeat, &rng);
  Progress("semantics: noisy labels: %d of %d updates used the whole budget, median %.1f ms\n",
           full_budget.full_budget_updates, repeat, Median(full_budget.times.ms));

  const PredictRun predict = TimePrediction(model, features, repeat);
  Progress("semantics: predict %zu voxels median %.2f ms, held-out accuracy %.3f\n", kPredict,
           Median(predict.times.ms), predict.accuracy);

  size_t unary_correct = 0;
  const semantics::MeanFieldProblem problem = StreetProblem(street, &rng, &unary_correct);
  const Result<MeanFieldRun> meanfield = TimeMeanField(problem, street, repeat);
  if (!meanfield.ok()) return meanfield.status();
  const double n = static_cast<double>(street.size());
  Progress(
      "semantics: mean-field over %zu voxels (%zu edges): update median %.2f ms, "
      "accuracy %.3f (unaries %.3f)\n",
      street.size(), meanfield->edges, Median(meanfield->iterate.ms), meanfield->correct / n,
      unary_correct / n);

  Metrics metrics;
  AddStepMetrics("forest_predict", predict.times, &metrics);
  metrics.push_back({"forest_predict_voxels", static_cast<double>(kPredict)});
  AddStepMetrics("forest_update", updates.times, &metrics);
  metrics.push_back({"forest_update_examples", static_cast<double>(batch)});
  AddStepMetrics("forest_update_full_budget", full_budget.times, &metrics);
  metrics.push_back({"forest_split_budget", static_cast<double>(forest_options.split_budget)});
  metrics.push_back({"forest_nodes", static_cast<double>(updates.nodes)});
  metrics.push_back({"forest_heldout_accuracy", predict.accuracy});
  metrics.push_back({"vop_ms_8192", Median(features.vop.ms)});
  metrics.push_back({"vop_cpu_ms_8192", Median(features.vop.cpu_ms)});
  metrics.push_back({"feature_dim", static_cast<double>(features.dim)});
  AddStepMetrics("meanfield", meanfield->iterate, &metrics);
  metrics.push_back({"meanfield_build_ms", Median(meanfield->build.ms)});
  metrics.push_back({"meanfield_build_cpu_ms", Median(meanfield->build.cpu_ms)});
  metrics.push_back({"meanfield_voxels", n});
  metrics.push_back({"meanfield_edges", static_cast<double>(meanfield->edges)});
  metrics.push_back({"meanfield_accuracy", meanfield->correct / n});
  metrics.push_back({"unary_accuracy", unary_correct / n});
  return metrics;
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
