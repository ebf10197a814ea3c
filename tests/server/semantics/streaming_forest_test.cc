// The streaming forest: held-out accuracy on separable classes (also when one class is rare),
// identical predictions after save and load, damaged files rejected, the split budget, the example
// store, and the background trainer learning from the store on its own thread.
#include "server/semantics/streaming_forest.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <fstream>
#include <memory>
#include <random>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "proto/semantics.pb.h"
#include "tests/temp_dir.h"

namespace paintbrush::semantics {
namespace {

constexpr int kDim = 24;

// Two classes (ids 1 and 2) separable along feature 5 (class 1 below 0.45, class 2 above 0.55),
// every other feature noise of the same law for both classes.
struct Examples {
  std::vector<float> features;
  std::vector<ClassId> labels;
  size_t size() const { return labels.size(); }
  const float* row(size_t i) const { return features.data() + i * kDim; }
};

Examples TwoClasses(size_t count, double fraction_of_class_2, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
  Examples out;
  for (size_t i = 0; i < count; ++i) {
    const ClassId label = uniform(rng) < fraction_of_class_2 ? 2 : 1;
    for (int f = 0; f < kDim; ++f) out.features.push_back(noise(rng));
    out.features[i * kDim + 5] =
        label == 1 ? -1.5f + 1.95f * uniform(rng) : 0.55f + 2 * uniform(rng);
    out.labels.push_back(label);
  }
  return out;
}

double Accuracy(const ForestModel& model, const Examples& test) {
  const std::vector<float> posteriors = model.Predict(test.features.data(), test.size());
  const int k = model.num_classes();
  size_t correct = 0;
  for (size_t i = 0; i < test.size(); ++i) {
    const float* p = &posteriors[i * k];
    correct += static_cast<ClassId>(std::max_element(p, p + k) - p) == test.labels[i];
  }
  return static_cast<double>(correct) / static_cast<double>(test.size());
}

ForestModel Train(const Examples& train, const StreamingForestOptions& options, int updates) {
  StreamingForest forest(options, kDim);
  // Streamed in batches, an update after each, as the trainer does.
  const size_t batch = train.size() / updates;
  for (int u = 0; u < updates; ++u) {
    forest.AddExamples(train.row(u * batch), &train.labels[u * batch], batch);
    const StreamingForest::UpdateSummary summary = forest.Update();
    EXPECT_LE(summary.splits, options.split_budget);
  }
  return forest.Snapshot();
}

TEST(StreamingForestTest, TwoSeparableClassesHeldOutAtLeast99Percent) {
  const Examples train = TwoClasses(4000, 0.5, 1), test = TwoClasses(4000, 0.5, 2);
  const ForestModel model = Train(train, StreamingForestOptions{}, 20);
  EXPECT_EQ(model.num_classes(), 3);
  EXPECT_EQ(model.num_trees(), 8);
  const double accuracy = Accuracy(model, test);
  EXPECT_GE(accuracy, 0.99) << accuracy;
}

TEST(StreamingForestTest, TailFeaturesAreTestedByTheirShareOfCandidates) {
  // 400 noise features, then the one that separates the classes. With every candidate drawn from
  // the last 4 features, each split tests the informative one a quarter of the time, so a
  // single-candidate forest learns the classes; drawing the feature from all 401 it cannot.
  constexpr int kWide = 401;
  std::mt19937_64 rng(6);
  std::normal_distribution<float> noise(0.0f, 1.0f);
  const auto make = [&](size_t count, std::vector<float>* features, std::vector<ClassId>* labels) {
    for (size_t i = 0; i < count; ++i) {
      const ClassId label = i % 2 ? 2 : 1;
      for (int f = 0; f + 1 < kWide; ++f) features->push_back(noise(rng));
      features->push_back(label == 1 ? -1.0f + 0.1f * noise(rng) : 1.0f + 0.1f * noise(rng));
      labels->push_back(label);
    }
  };
  std::vector<float> train, test;
  std::vector<ClassId> train_labels, test_labels;
  make(2000, &train, &train_labels);
  make(2000, &test, &test_labels);
  const auto accuracy = [&](const StreamingForestOptions& options) {
    StreamingForest forest(options, kWide);
    for (int u = 0; u < 10; ++u) {
      forest.AddExamples(&train[u * 200 * kWide], &train_labels[u * 200], 200);
      forest.Update();
    }
    const ForestModel model = forest.Snapshot();
    size_t correct = 0;
    for (size_t i = 0; i < test_labels.size(); ++i) {
      correct += model.Classify(&test[i * kWide]) == test_labels[i];
    }
    return static_cast<double>(correct) / static_cast<double>(test_labels.size());
  };
  StreamingForestOptions options;
  options.candidate_splits = 4;
  options.max_depth = 4;
  options.tail_features = 4;
  options.tail_share = 1.0;
  EXPECT_GE(accuracy(options), 0.99);
  options.tail_features = 0;
  EXPECT_LT(accuracy(options), 0.9);
  options.tail_share = 1.5;
  EXPECT_FALSE(Validate(options).ok());
}

TEST(StreamingForestTest, RareClassStillLearnedWithReweighting) {
  // Class 2 is 3 % of the stream (a class painted with a short stroke).
  const Examples train = TwoClasses(6000, 0.03, 3), test = TwoClasses(4000, 0.5, 4);
  const ForestModel model = Train(train, StreamingForestOptions{}, 20);
  const double accuracy = Accuracy(model, test);  // balanced test set
  EXPECT_GE(accuracy, 0.99) << accuracy;
}

TEST(StreamingForestTest, SplitBudgetBoundsEachUpdate) {
  const Examples train = TwoClasses(4000, 0.5, 5);
  StreamingForestOptions options;
  options.split_budget = 3;
  StreamingForest forest(options, kDim);
  forest.AddExamples(train.features.data(), train.labels.data(), train.size());
  size_t nodes = options.num_trees;
  for (int u = 0; u < 5; ++u) {
    const StreamingForest::UpdateSummary summary = forest.Update();
    EXPECT_LE(summary.splits, 3);
    EXPECT_EQ(summary.nodes, nodes + 2 * summary.splits);
    nodes = summary.nodes;
  }
  EXPECT_GT(nodes, static_cast<size_t>(options.num_trees));
}

TEST(ForestModelTest, SaveAndLoadGiveIdenticalPredictions) {
  const Examples train = TwoClasses(3000, 0.4, 6), test = TwoClasses(2000, 0.5, 7);
  const ForestModel model = Train(train, StreamingForestOptions{}, 10);
  ASSERT_GT(model.num_nodes(), 8u * 3);
  const std::vector<float> before = model.Predict(test.features.data(), test.size());
  // The batch walk and the one-row walk agree bit for bit.
  std::vector<float> one(model.num_classes());
  for (size_t i = 0; i < test.size(); i += 97) {
    model.PredictOne(test.row(i), one.data());
    ASSERT_EQ(std::memcmp(one.data(), &before[i * one.size()], one.size() * sizeof(float)), 0);
  }

  proto::ForestModel message;
  model.ToProto(&message);
  std::string bytes;
  ASSERT_TRUE(message.SerializeToString(&bytes));
  proto::ForestModel parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  Result<ForestModel> from_proto = ForestModel::FromProto(parsed);
  ASSERT_TRUE(from_proto.ok()) << from_proto.status().ToString();

  testing::TempDir dir("forest_save");
  ASSERT_TRUE(model.Save(dir.File("forest.pb")).ok());
  Result<ForestModel> loaded = ForestModel::Load(dir.File("forest.pb"));
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();

  for (const ForestModel* copy : {&*from_proto, &*loaded}) {
    EXPECT_EQ(copy->num_nodes(), model.num_nodes());
    const std::vector<float> after = copy->Predict(test.features.data(), test.size());
    ASSERT_EQ(after.size(), before.size());
    EXPECT_EQ(std::memcmp(after.data(), before.data(), before.size() * sizeof(float)), 0);
  }
  EXPECT_EQ(ForestModel::Load(dir.File("missing.pb")).status().code(), StatusCode::kNotFound);
}

TEST(ForestModelTest, DamagedModelsAreRejected) {
  const ForestModel model = Train(TwoClasses(2000, 0.5, 8), StreamingForestOptions{}, 5);
  proto::ForestModel good;
  model.ToProto(&good);
  ASSERT_TRUE(ForestModel::FromProto(good).ok());
  int split = 0;
  while (good.trees(0).feature(split) < 0) ++split;

  proto::ForestModel cycle = good;
  cycle.mutable_trees(0)->set_left(split, 0);  // points back at the root
  EXPECT_EQ(ForestModel::FromProto(cycle).status().code(), StatusCode::kInvalidArgument);
  proto::ForestModel feature = good;
  feature.mutable_trees(0)->set_feature(split, kDim);
  EXPECT_FALSE(ForestModel::FromProto(feature).ok());
  proto::ForestModel rows = good;
  rows.mutable_trees(0)->mutable_leaf_posteriors()->RemoveLast();
  EXPECT_FALSE(ForestModel::FromProto(rows).ok());
  proto::ForestModel lengths = good;
  lengths.mutable_trees(0)->mutable_threshold()->RemoveLast();
  EXPECT_FALSE(ForestModel::FromProto(lengths).ok());
  testing::TempDir dir("forest_damaged");
  { std::ofstream(dir.File("junk.pb")) << "not a forest at all"; }
  EXPECT_FALSE(ForestModel::Load(dir.File("junk.pb")).ok());
}

TEST(ForestModelTest, EmptyModelPredictsNothing) {
  const ForestModel empty = StreamingForest(StreamingForestOptions{}, kDim).Snapshot();
  EXPECT_EQ(empty.num_classes(), 0);
  EXPECT_EQ(empty.Classify(TwoClasses(1, 0.5, 9).row(0)), kNoClass);
}

TEST(ExampleStoreTest, OneExamplePerVoxelCorrectionsMoveItAndCapacityHolds) {
  ExampleStore store(kDim, 10);
  const Examples data = TwoClasses(100, 0.5, 10);
  for (int i = 0; i < 30; ++i) store.Add({i, 0, 0}, data.row(i), 1);
  EXPECT_EQ(store.size_of_class(1), 10u);  // reservoir of 10
  store.Add({100, 0, 0}, data.row(0), 2);
  store.Add({100, 0, 0}, data.row(1), 2);  // same voxel again: replaced, not added
  EXPECT_EQ(store.size_of_class(2), 1u);
  store.Add({100, 0, 0}, data.row(1), 3);  // corrected class
  EXPECT_EQ(store.size_of_class(2), 0u);
  EXPECT_EQ(store.size_of_class(3), 1u);
  store.ReplaceClass(3, 2);
  EXPECT_EQ(store.size_of_class(2), 1u);
  EXPECT_TRUE(store.Remove({100, 0, 0}));
  EXPECT_FALSE(store.Remove({100, 0, 0}));
  EXPECT_EQ(store.size(), 10u);

  std::mt19937_64 rng(1);
  std::vector<float> features;
  std::vector<ClassId> labels;
  store.Add({200, 0, 0}, data.row(2), 2);
  EXPECT_EQ(store.Sample(40, &rng, &features, &labels), 40u);
  EXPECT_EQ(std::count(labels.begin(), labels.end(), 2), 20);  // classes in turn
  EXPECT_EQ(features.size(), 40u * kDim);
}

TEST(BackgroundTrainerTest, LearnsFromTheStoreOnItsThreadAndStopsInItsDestructor) {
  ExampleStore store(kDim, 4096);
  const Examples train = TwoClasses(3000, 0.5, 11), test = TwoClasses(2000, 0.5, 12);
  for (size_t i = 0; i < train.size(); ++i) {
    store.Add({static_cast<int32_t>(i), 0, 0}, train.row(i), train.labels[i]);
  }
  BackgroundTrainerOptions options;
  options.examples_per_update = 500;
  auto trainer = std::make_unique<BackgroundTrainer>(StreamingForestOptions{}, &store, options);
  ASSERT_TRUE(trainer->WaitForUpdates(10, 60000));
  const std::shared_ptr<const ForestModel> model = trainer->Model();
  EXPECT_GE(Accuracy(*model, test), 0.99);
  const BackgroundTrainer::Stats stats = trainer->stats();
  EXPECT_GE(stats.updates, 10u);
  EXPECT_GE(stats.examples_added, 10u * 500);
  trainer.reset();  // joins
  // The published model outlives the trainer.
  EXPECT_EQ(model->num_classes(), 3);
}

// An idle trainer (empty store) waits between rounds; stopping it wakes it instead of waiting out
// the idle period, so destroying its owner (every MapServer) costs no idle sleep.
TEST(BackgroundTrainerTest, StopsAtOnceWhileIdle) {
  ExampleStore store(kDim, 16);
  BackgroundTrainerOptions options;
  options.idle_sleep_ms = 600000;  // ten minutes: the destructor must not wait for it
  auto trainer = std::make_unique<BackgroundTrainer>(StreamingForestOptions{}, &store, options);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the thread is in its idle wait
  const auto start = std::chrono::steady_clock::now();
  trainer.reset();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(5));
}

// Without a thread the owner trains round by round, and two trainers fed the same store publish
// the same forest after the same rounds (what the eval relies on to repeat its numbers).
TEST(BackgroundTrainerTest, WithoutAThreadTrainsOnlyInTrainRoundAndRepeatsItself) {
  ExampleStore store(kDim, 4096);
  const Examples train = TwoClasses(3000, 0.5, 11), test = TwoClasses(2000, 0.5, 12);
  BackgroundTrainerOptions options;
  options.examples_per_update = 500;
  options.run_thread = false;
  BackgroundTrainer a(StreamingForestOptions{}, &store, options);
  BackgroundTrainer b(StreamingForestOptions{}, &store, options);
  EXPECT_FALSE(a.TrainRound());  // an empty store: nothing to learn
  for (size_t i = 0; i < train.size(); ++i) {
    store.Add({static_cast<int32_t>(i), 0, 0}, train.row(i), train.labels[i]);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(a.stats().updates, 0u);  // no thread trained meanwhile
  a.SetTraining(false);
  EXPECT_FALSE(a.TrainRound());  // paused
  a.SetTraining(true);
  for (int round = 0; round < 10; ++round) {
    EXPECT_TRUE(a.TrainRound());
    EXPECT_TRUE(b.TrainRound());
  }
  EXPECT_EQ(a.stats().updates, 10u);
  EXPECT_GE(Accuracy(*a.Model(), test), 0.99);
  const std::vector<float> pa = a.Model()->Predict(test.features.data(), test.size());
  const std::vector<float> pb = b.Model()->Predict(test.features.data(), test.size());
  EXPECT_EQ(pa, pb);
  // The same examples again: rounds go on while they split, then stop.
  int rounds = 0;
  while (a.TrainRound() && rounds < 1000) ++rounds;
  EXPECT_LT(rounds, 1000);
  EXPECT_FALSE(a.TrainRound());

  // A trainer with its thread leaves the learner to it.
  options.run_thread = true;
  BackgroundTrainer threaded(StreamingForestOptions{}, &store, options);
  EXPECT_FALSE(threaded.TrainRound());
}

}  // namespace
}  // namespace paintbrush::semantics
