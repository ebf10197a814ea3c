// The streaming decision forest of SemanticPaint, on the CPU: trees grown online from per-class
// reservoirs of labelled feature vectors (VOP descriptors), a fixed budget of leaf splits per
// update, candidate splits sampled (feature index + threshold taken from an example), classes
// re-weighted by inverse frequency so that a class painted with few strokes still counts.
//
// Three pieces:
//  - ForestModel: an immutable forest that predicts class posteriors for batches of feature
//    vectors on all cores, saved to and loaded from proto::ForestModel with identical predictions.
//  - StreamingForest: the learner (reservoirs, leaf statistics, Update); Snapshot() makes a model.
//  - ExampleStore + BackgroundTrainer: the frame loop adds labelled examples to the thread-safe
//    store; the trainer's own thread samples it, updates its learner and publishes snapshots that
//    prediction picks up without waiting for training.
// Class ids index the posteriors directly (0 = no class, never trained, posterior 0).
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <random>
#include <span>
#include <string>
#include <thread>
#include <unordered_map>
#include <vector>

#include "common/status.h"
#include "server/semantics/label_store.h"

namespace paintbrush::proto {
class ForestModel;
}

namespace paintbrush::semantics {

struct StreamingForestOptions {
  // Trees in the forest; each sees every example a Poisson(1) number of times (online bagging).
  int num_trees = 8;
  // Depth of the deepest leaf (root = 0).
  int max_depth = 18;
  // Examples kept per class in the learner's bank; when full, a new example replaces a random one.
  int bank_per_class = 2048;
  // Examples per class a leaf keeps (reservoir sampling) to choose its split from.
  int leaf_reservoir_per_class = 64;
  // Leaves split at most per Update(), over all trees: the fixed cost of one update.
  int split_budget = 64;
  // Candidate (feature, threshold) pairs scored per leaf split.
  int candidate_splits = 256;
  // A leaf needs this many reservoir examples (all classes) before it may split.
  int min_examples_to_split = 16;
  // Each child must receive at least this many of the leaf's examples.
  int min_child_examples = 3;
  // Smallest gain in (class-weighted) entropy, in bits, that is worth a split.
  double min_gain_bits = 0.02;
  // Weight examples by the inverse frequency of their class (balanced classes).
  bool reweight_classes = true;
  // Of the candidate splits, this share tests one of the last `tail_features` features rather
  // than a feature drawn from all of them (e.g. the 5 geometric features that end a VOP, which a
  // uniform draw picks for one candidate in ~100, ~2.5 per split of 256). 0 tail features: every
  // feature equally likely. (The mapper leaves this off: on the street, trees that split on
  // height and normal early classify trees worse.)
  int tail_features = 0;
  double tail_share = 0.25;
  uint64_t seed = 1;
};
// INVALID_ARGUMENT naming the first field out of range.
Status Validate(const StreamingForestOptions& options);

// A trained forest. Immutable after construction, so thread safe: any number of threads may call
// its const methods at once.
class ForestModel {
 public:
  ForestModel() = default;  // no trees: predicts nothing (num_classes() == 0)

  int num_classes() const { return num_classes_; }
  int feature_dim() const { return feature_dim_; }
  int num_trees() const { return static_cast<int>(tree_roots_.size()); }
  size_t num_nodes() const { return nodes_.size(); }

  // Posteriors of `rows` feature vectors (row-major, rows × feature_dim()) into `posteriors`
  // (rows × num_classes(), row-major; each row sums to 1, or is all 0 for a model without
  // trees). Parallel over rows on all cores (TBB).
  void Predict(const float* features, size_t rows, float* posteriors) const;
  std::vector<float> Predict(const float* features, size_t rows) const;
  // One row, on the calling thread.
  void PredictOne(const float* features, float* posterior) const;
  // argmax of the posterior (kNoClass for a model without classes).
  ClassId Classify(const float* features) const;
  // The classes some leaf gives mass to, ascending: the only ones a posterior can be non-zero
  // for (a class id below num_classes() without examples never is).
  std::vector<ClassId> PredictableClasses() const;

  void ToProto(proto::ForestModel* out) const;
  // Checks every index and length; a damaged message is INVALID_ARGUMENT, never a crash.
  static Result<ForestModel> FromProto(const proto::ForestModel& in);
  // Binary protobuf, written to a temporary file and renamed (a crash leaves the old file).
  Status Save(const std::string& path) const;
  static Result<ForestModel> Load(const std::string& path);

 private:
  friend class StreamingForest;
  // One node of any tree. Split: feature ≥ 0, children `left`/`right` (absolute indices).
  // Leaf: feature = -1, `left` = row in leaf_posteriors_.
  struct Node {
    int32_t feature = -1;
    float threshold = 0;
    int32_t left = 0;
    int32_t right = 0;
  };
  int num_classes_ = 0;
  int feature_dim_ = 0;
  std::vector<int32_t> tree_roots_;     // index in nodes_ of each tree's root
  std::vector<Node> nodes_;             // every tree's nodes, each tree contiguous
  std::vector<float> leaf_posteriors_;  // every leaf's posterior, num_classes_ each
};

// The online learner. NOT thread safe (BackgroundTrainer owns one on its thread).
class StreamingForest {
 public:
  // `options` must pass Validate(); feature_dim ≥ 1.
  StreamingForest(const StreamingForestOptions& options, int feature_dim);

  // Adds one labelled example (feature_dim() floats). Labels must be > kNoClass.
  void AddExample(const float* features, ClassId label);
  // `count` examples, row-major, and their labels.
  void AddExamples(const float* features, const ClassId* labels, size_t count);

  struct UpdateSummary {
    int splits = 0;            // leaves split in this update (≤ split_budget)
    int candidate_leaves = 0;  // leaves that were ready to split
    size_t nodes = 0;          // nodes in all trees afterwards
    int max_depth = 0;
  };
  // Splits up to split_budget of the most promising leaves (most class-weighted examples times
  // impurity), each by the best of candidate_splits sampled splits.
  UpdateSummary Update();

  // The current forest as an immutable model (posteriors from the leaves' class-weighted counts).
  ForestModel Snapshot() const;

  int feature_dim() const { return feature_dim_; }
  const StreamingForestOptions& options() const { return options_; }
  uint64_t examples_seen() const { return examples_seen_; }

 private:
  // An example in the bank: class, slot and the slot's generation when it was stored, so that a
  // leaf's reference to an example that has since been replaced is recognised and dropped.
  struct ExampleRef {
    uint32_t slot = 0;
    uint32_t generation = 0;
  };
  struct ClassBank {
    std::vector<float> features;       // slots × feature_dim
    std::vector<uint32_t> generation;  // per slot
    size_t filled = 0;
    uint64_t seen = 0;  // examples of this class ever added
  };
  struct Leaf {
    int depth = 0;
    std::vector<double> counts;                      // per class: examples routed here (weighted)
    std::vector<std::vector<ExampleRef>> reservoir;  // per class
    std::vector<uint64_t> reservoir_seen;            // per class, for reservoir sampling
    uint64_t arrivals = 0;                           // examples routed here since the last try
    bool tried = false;                              // a split was tried and none was good
  };
  struct TreeNode {
    int32_t feature = -1;  // -1: leaf
    float threshold = 0;
    int32_t left = -1, right = -1;
    int32_t leaf = -1;  // index into Tree::leaves for a leaf
  };
  struct Tree {
    std::vector<TreeNode> nodes;
    std::vector<Leaf> leaves;
    std::mt19937_64 rng;
  };
  struct SplitCandidate {
    int tree = 0;
    int node = 0;
    double priority = 0;
  };

  void EnsureClass(ClassId label);
  const float* BankFeatures(ClassId label, uint32_t slot) const;
  bool IsValid(ClassId label, const ExampleRef& ref) const;
  std::vector<double> ClassWeights() const;
  int LeafOf(const Tree& tree, const float* features) const;
  void AddToLeaf(Tree* tree, Leaf* leaf, ClassId label, ExampleRef ref, int copies);
  // The examples of a leaf that are still in the bank, row by row.
  struct LeafExamples {
    std::vector<const float*> rows;
    std::vector<ClassId> labels;
    std::vector<ExampleRef> refs;
  };
  struct SplitChoice {
    int feature = -1;  // -1: none
    float threshold = 0;
    double gain = -1;  // information gain in bits
  };
  // Splits the leaf at `node_index` by the best sampled split, if it is good enough.
  bool TrySplit(int tree_index, int node_index, const std::vector<double>& class_weights);
  // The stages of TrySplit: the leaf's examples (and the leaf marked as tried), the best of
  // candidate_splits sampled splits, the gain of one, and the split itself.
  LeafExamples TakeLeafExamples(Leaf* leaf) const;
  SplitChoice BestSplit(const LeafExamples& examples, const std::vector<double>& class_weights,
                        std::mt19937_64* rng) const;
  // -infinity when a child would have fewer than min_child_examples; `left` and `right` are
  // scratch.
  double SplitGain(const LeafExamples& examples, const std::vector<double>& class_weights,
                   int feature, float threshold, const std::vector<double>& parent,
                   double parent_sum, double parent_entropy, std::vector<double>* left,
                   std::vector<double>* right) const;
  void SplitLeaf(Tree* tree, int node_index, const LeafExamples& examples,
                 const SplitChoice& split);
  Leaf NewLeaf(int depth) const;

  const StreamingForestOptions options_;
  const int feature_dim_;
  int num_classes_ = 0;  // max label + 1
  std::vector<ClassBank> banks_;
  std::vector<Tree> trees_;
  std::mt19937_64 rng_;
  uint64_t examples_seen_ = 0;
};

// Labelled examples for training, one per voxel key, in per-class reservoirs: written by the frame
// loop (examples from the current view's user-labelled voxels), sampled by the trainer. Re-adding
// a key replaces its example (new features, or a corrected class). Thread safe.
class ExampleStore {
 public:
  // When a class holds `capacity_per_class` examples, a new one replaces a random one of them.
  ExampleStore(int feature_dim, size_t capacity_per_class, uint64_t seed = 7);

  // `features` has feature_dim() floats; label > kNoClass.
  void Add(const VoxelKey& key, const float* features, ClassId label);
  // Removes the example of a voxel (its label was erased); false if there was none.
  bool Remove(const VoxelKey& key);
  // Every example of class `from` becomes `into` (a merged class).
  void ReplaceClass(ClassId from, ClassId into);
  // Appends up to `count` examples drawn with replacement, classes in turn (balanced), to
  // `features` (row-major) and `labels`; returns how many were drawn (0 when empty).
  size_t Sample(size_t count, std::mt19937_64* rng, std::vector<float>* features,
                std::vector<ClassId>* labels) const;
  // For every example, features[dims[0]], features[dims[1]], ... appended to `values` (row-major)
  // and its class to `labels`.
  void Columns(std::span<const int> dims, std::vector<float>* values,
               std::vector<ClassId>* labels) const;
  // Every example (class by class): its key, features (appended row-major) and class; for a
  // snapshot (server/semantics/forest_serial.h).
  void Export(std::vector<VoxelKey>* keys, std::vector<float>* features,
              std::vector<ClassId>* labels) const;
  size_t size() const;
  size_t size_of_class(ClassId label) const;
  int feature_dim() const { return feature_dim_; }
  // Increases with every change, so a trainer can tell whether there is anything new.
  uint64_t version() const { return version_.load(); }

 private:
  struct Entry {
    VoxelKey key;
    std::vector<float> features;
  };
  struct Location {
    ClassId label = kNoClass;
    size_t index = 0;
  };
  void RemoveLocked(const Location& location);

  const int feature_dim_;
  const size_t capacity_per_class_;
  mutable std::mutex mutex_;
  // Guarded by mutex_: entries per class (index = class id), where each key lives, the rng.
  std::vector<std::vector<Entry>> classes_;
  std::unordered_map<VoxelKey, Location, VoxelKeyHash> where_;
  std::mt19937_64 rng_;
  std::atomic<uint64_t> version_{0};
};

struct BackgroundTrainerOptions {
  // Examples drawn from the store and added to the learner before each update.
  size_t examples_per_update = 1024;
  // Sleep when the store is empty or training is paused.
  int idle_sleep_ms = 10;
  uint64_t seed = 3;
  // false: no thread; the owner drives training with TrainRound() on its own thread. How many
  // rounds the thread gets through depends on the machine's load, so an evaluation that must give
  // the same numbers twice trains a fixed number of rounds per frame instead.
  bool run_thread = true;
};

// Owns the training thread: repeatedly samples the store, adds to its StreamingForest, updates
// it and publishes a snapshot. Stops and joins in its destructor. Thread safe (but TrainRound(),
// for a trainer without a thread, must be called by one thread at a time).
class BackgroundTrainer {
 public:
  // `store` is not owned and must outlive the trainer; `forest_options` must pass Validate().
  // Training starts enabled.
  BackgroundTrainer(const StreamingForestOptions& forest_options, const ExampleStore* store,
                    const BackgroundTrainerOptions& options = {});
  ~BackgroundTrainer();
  BackgroundTrainer(const BackgroundTrainer&) = delete;
  BackgroundTrainer& operator=(const BackgroundTrainer&) = delete;

  // The latest published forest (never null; empty before the first update).
  std::shared_ptr<const ForestModel> Model() const;
  // Pauses (test mode: a frozen forest) or resumes training.
  void SetTraining(bool enabled);
  // Publishes a forest saved earlier (a restored snapshot) as the latest model; training, when
  // on, goes on from the store's examples and replaces it with its next update.
  void Restore(std::shared_ptr<const ForestModel> model);

  struct Stats {
    uint64_t updates = 0;
    uint64_t examples_added = 0;
    double last_update_ms = 0;  // Update() + Snapshot() of the last round
    size_t nodes = 0;
  };
  Stats stats() const;
  // Blocks until at least `updates` updates have been published or `timeout_ms` passed; true if
  // they have.
  bool WaitForUpdates(uint64_t updates, int timeout_ms) const;

  // One round on the calling thread, for a trainer made with run_thread = false (false at once
  // for one with a thread, which owns the learner): what the thread does in one pass. Returns
  // whether it updated; false when there is nothing to learn (paused, no examples, or the same
  // examples as the last round and that round found no split).
  bool TrainRound();

 private:
  void Run();
  bool Round();  // one round (the thread's, or TrainRound's); false when idle

  const BackgroundTrainerOptions options_;
  const ExampleStore* const store_;
  StreamingForest forest_;  // touched only by the thread (or TrainRound's caller)
  // What one round carries to the next; touched only where forest_ is.
  std::mt19937_64 rng_;
  std::vector<float> features_;
  std::vector<ClassId> labels_;
  uint64_t last_version_ = ~0ULL;
  bool last_split_ = true;
  std::atomic<bool> stop_{false};
  std::atomic<bool> training_{true};
  // Wakes the idle thread at once when the trainer stops (its owner's destructor waits for it).
  std::mutex stop_mutex_;
  std::condition_variable stop_cv_;
  mutable std::mutex mutex_;
  mutable std::condition_variable published_;
  // Guarded by mutex_: the latest model and the stats.
  std::shared_ptr<const ForestModel> model_;
  Stats stats_;
  std::thread thread_;  // last: started (when run_thread) after everything above is built
};

}  // namespace paintbrush::semantics
