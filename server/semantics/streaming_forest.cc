#include "server/semantics/streaming_forest.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "common/stage_timer.h"
#include "proto/semantics.pb.h"

namespace paintbrush::semantics {
namespace {

// Entropy in bits of a histogram with total `sum`.
double Entropy(const double* h, int n, double sum) {
  if (sum <= 0) return 0;
  double e = 0;
  for (int c = 0; c < n; ++c) {
    if (h[c] > 0) {
      const double p = h[c] / sum;
      e -= p * std::log2(p);
    }
  }
  return e;
}

Status OutOfRange(const std::string& field, const std::string& rule) {
  return {StatusCode::kInvalidArgument, "StreamingForestOptions." + field + " must be " + rule};
}

}  // namespace

Status Validate(const StreamingForestOptions& o) {
  if (o.num_trees < 1 || o.num_trees > 256) return OutOfRange("num_trees", "in [1, 256]");
  if (o.max_depth < 1 || o.max_depth > 40) return OutOfRange("max_depth", "in [1, 40]");
  if (o.bank_per_class < 1) return OutOfRange("bank_per_class", "≥ 1");
  if (o.leaf_reservoir_per_class < 2) return OutOfRange("leaf_reservoir_per_class", "≥ 2");
  if (o.split_budget < 1) return OutOfRange("split_budget", "≥ 1");
  if (o.candidate_splits < 1) return OutOfRange("candidate_splits", "≥ 1");
  if (o.min_examples_to_split < 2) return OutOfRange("min_examples_to_split", "≥ 2");
  if (o.min_child_examples < 1) return OutOfRange("min_child_examples", "≥ 1");
  if (!(o.min_gain_bits >= 0)) return OutOfRange("min_gain_bits", "≥ 0");
  if (o.tail_features < 0) return OutOfRange("tail_features", "≥ 0");
  if (!(o.tail_share >= 0 && o.tail_share <= 1)) return OutOfRange("tail_share", "in [0, 1]");
  return Status::Ok();
}

// ---------------------------------------------------------------------------------------------
// ForestModel

void ForestModel::PredictOne(const float* features, float* posterior) const {
  const int k = num_classes_;
  std::fill(posterior, posterior + k, 0.0f);
  if (tree_roots_.empty()) return;
  for (const int32_t root : tree_roots_) {
    const Node* node = &nodes_[root];
    while (node->feature >= 0) {
      node = &nodes_[features[node->feature] < node->threshold ? node->left : node->right];
    }
    const float* leaf = &leaf_posteriors_[static_cast<size_t>(node->left) * k];
    for (int c = 0; c < k; ++c) posterior[c] += leaf[c];
  }
  const float scale = 1.0f / static_cast<float>(tree_roots_.size());
  for (int c = 0; c < k; ++c) posterior[c] *= scale;
}

void ForestModel::Predict(const float* features, size_t rows, float* posteriors) const {
  // One row at a time through every tree. (Walking blocks of rows level by level, to overlap
  // their cache misses, is slower: rows wait at early leaves for the deepest one.)
  const size_t dim = static_cast<size_t>(feature_dim_), k = static_cast<size_t>(num_classes_);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, rows, 256), [&](const auto& range) {
    for (size_t i = range.begin(); i != range.end(); ++i) {
      PredictOne(features + i * dim, posteriors + i * k);
    }
  });
}

std::vector<float> ForestModel::Predict(const float* features, size_t rows) const {
  std::vector<float> posteriors(rows * static_cast<size_t>(num_classes_));
  Predict(features, rows, posteriors.data());
  return posteriors;
}

ClassId ForestModel::Classify(const float* features) const {
  if (num_classes_ == 0) return kNoClass;
  std::vector<float> posterior(num_classes_);
  PredictOne(features, posterior.data());
  return static_cast<ClassId>(std::max_element(posterior.begin(), posterior.end()) -
                              posterior.begin());
}

std::vector<ClassId> ForestModel::PredictableClasses() const {
  std::vector<bool> has_mass(static_cast<size_t>(num_classes_), false);
  const size_t k = static_cast<size_t>(num_classes_);
  for (size_t i = 0; i < leaf_posteriors_.size(); ++i) {
    if (leaf_posteriors_[i] > 0) has_mass[i % k] = true;
  }
  std::vector<ClassId> classes;
  for (size_t c = 0; c < k; ++c) {
    if (has_mass[c]) classes.push_back(static_cast<ClassId>(c));
  }
  return classes;
}

void ForestModel::ToProto(proto::ForestModel* out) const {
  out->Clear();
  out->set_num_classes(num_classes_);
  out->set_feature_dim(feature_dim_);
  for (size_t t = 0; t < tree_roots_.size(); ++t) {
    const int32_t begin = tree_roots_[t];
    const int32_t end =
        t + 1 < tree_roots_.size() ? tree_roots_[t + 1] : static_cast<int32_t>(nodes_.size());
    proto::ForestTree* tree = out->add_trees();
    int32_t first_leaf = -1, leaves = 0;
    for (int32_t n = begin; n < end; ++n) {
      const Node& node = nodes_[n];
      tree->add_feature(node.feature);
      tree->add_threshold(node.threshold);
      if (node.feature >= 0) {
        tree->add_left(node.left - begin);
        tree->add_right(node.right - begin);
      } else {
        if (first_leaf < 0) first_leaf = node.left;
        tree->add_left(node.left - first_leaf);
        tree->add_right(0);
        ++leaves;
      }
    }
    // Leaves of a tree are numbered contiguously by Snapshot() and FromProto().
    const size_t k = static_cast<size_t>(num_classes_);
    const float* rows = leaf_posteriors_.data() + static_cast<size_t>(std::max(first_leaf, 0)) * k;
    tree->mutable_leaf_posteriors()->Add(rows, rows + static_cast<size_t>(leaves) * k);
  }
}

Result<ForestModel> ForestModel::FromProto(const proto::ForestModel& in) {
  const auto bad = [](const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "forest model: " + why);
  };
  if (in.num_classes() < 0 || in.num_classes() > 65536) return bad("num_classes out of range");
  if (in.feature_dim() < 1 || in.feature_dim() > (1 << 20)) return bad("feature_dim out of range");
  ForestModel model;
  model.num_classes_ = in.num_classes();
  model.feature_dim_ = in.feature_dim();
  const size_t k = static_cast<size_t>(in.num_classes());
  for (int t = 0; t < in.trees_size(); ++t) {
    const proto::ForestTree& tree = in.trees(t);
    const int n = tree.feature_size();
    const std::string which = "tree " + std::to_string(t) + ": ";
    if (n < 1 || tree.threshold_size() != n || tree.left_size() != n || tree.right_size() != n) {
      return bad(which + "node arrays empty or of different lengths");
    }
    if (k == 0 || tree.leaf_posteriors_size() % k != 0) {
      return bad(which + "leaf posteriors are not whole rows");
    }
    const int32_t leaves = static_cast<int32_t>(tree.leaf_posteriors_size() / k);
    const int32_t base = static_cast<int32_t>(model.nodes_.size());
    const int32_t leaf_base = static_cast<int32_t>(model.leaf_posteriors_.size() / k);
    for (int i = 0; i < n; ++i) {
      Node node;
      node.feature = tree.feature(i);
      node.threshold = tree.threshold(i);
      if (node.feature >= 0) {
        if (node.feature >= in.feature_dim()) return bad(which + "feature index out of range");
        if (!std::isfinite(node.threshold)) return bad(which + "non-finite threshold");
        // Children after their parent: no cycles, every path ends at a leaf.
        if (tree.left(i) <= i || tree.left(i) >= n || tree.right(i) <= i || tree.right(i) >= n) {
          return bad(which + "child index out of range");
        }
        node.left = base + tree.left(i);
        node.right = base + tree.right(i);
      } else {
        if (node.feature != -1) return bad(which + "feature index out of range");
        if (tree.left(i) < 0 || tree.left(i) >= leaves)
          return bad(which + "leaf index out of range");
        node.left = leaf_base + tree.left(i);
      }
      model.nodes_.push_back(node);
    }
    for (const float p : tree.leaf_posteriors()) {
      if (!(p >= 0 && p <= 1)) return bad(which + "posterior not in [0, 1]");
      model.leaf_posteriors_.push_back(p);
    }
    model.tree_roots_.push_back(base);
  }
  return model;
}

Status ForestModel::Save(const std::string& path) const {
  proto::ForestModel message;
  ToProto(&message);
  std::string bytes;
  if (!message.SerializeToString(&bytes)) return {StatusCode::kInternal, "cannot encode forest"};
  const std::string temporary = path + ".tmp";
  {
    std::ofstream file(temporary, std::ios::binary | std::ios::trunc);
    file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    file.flush();
    if (!file) return {StatusCode::kInternal, "cannot write " + temporary};
  }
  std::error_code error;
  std::filesystem::rename(temporary, path, error);
  if (error) return {StatusCode::kInternal, "cannot rename to " + path + ": " + error.message()};
  return Status::Ok();
}

Result<ForestModel> ForestModel::Load(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return {StatusCode::kNotFound, "cannot open forest file " + path};
  std::ostringstream bytes;
  bytes << file.rdbuf();
  proto::ForestModel message;
  if (!message.ParseFromString(bytes.str())) {
    return {StatusCode::kInvalidArgument, path + " is not a forest model"};
  }
  return FromProto(message);
}

// ---------------------------------------------------------------------------------------------
// StreamingForest

StreamingForest::StreamingForest(const StreamingForestOptions& options, int feature_dim)
    : options_(options), feature_dim_(feature_dim), rng_(options.seed) {
  trees_.resize(options_.num_trees);
  for (int t = 0; t < options_.num_trees; ++t) {
    Tree& tree = trees_[t];
    tree.rng.seed(options_.seed * 0x9E3779B97F4A7C15ULL + static_cast<uint64_t>(t) + 1);
    tree.nodes.push_back(TreeNode{-1, 0, -1, -1, 0});
    tree.leaves.push_back(NewLeaf(0));
  }
}

StreamingForest::Leaf StreamingForest::NewLeaf(int depth) const {
  Leaf leaf;
  leaf.depth = depth;
  leaf.counts.assign(num_classes_, 0.0);
  leaf.reservoir.resize(num_classes_);
  leaf.reservoir_seen.assign(num_classes_, 0);
  return leaf;
}

void StreamingForest::EnsureClass(ClassId label) {
  if (label < num_classes_) return;
  num_classes_ = label + 1;
  banks_.resize(num_classes_);
  for (Tree& tree : trees_) {
    for (Leaf& leaf : tree.leaves) {
      leaf.counts.resize(num_classes_, 0.0);
      leaf.reservoir.resize(num_classes_);
      leaf.reservoir_seen.resize(num_classes_, 0);
    }
  }
}

const float* StreamingForest::BankFeatures(ClassId label, uint32_t slot) const {
  return banks_[label].features.data() + static_cast<size_t>(slot) * feature_dim_;
}

bool StreamingForest::IsValid(ClassId label, const ExampleRef& ref) const {
  const ClassBank& bank = banks_[label];
  return ref.slot < bank.filled && bank.generation[ref.slot] == ref.generation;
}

std::vector<double> StreamingForest::ClassWeights() const {
  std::vector<double> weights(num_classes_, options_.reweight_classes ? 0.0 : 1.0);
  if (!options_.reweight_classes) return weights;
  double total = 0;
  int present = 0;
  for (const ClassBank& bank : banks_) {
    total += static_cast<double>(bank.seen);
    present += bank.seen > 0;
  }
  for (int c = 0; c < num_classes_; ++c) {
    if (banks_[c].seen > 0) weights[c] = total / (present * static_cast<double>(banks_[c].seen));
  }
  return weights;
}

int StreamingForest::LeafOf(const Tree& tree, const float* features) const {
  int n = 0;
  while (tree.nodes[n].feature >= 0) {
    const TreeNode& node = tree.nodes[n];
    n = features[node.feature] < node.threshold ? node.left : node.right;
  }
  return n;
}

void StreamingForest::AddToLeaf(Tree* tree, Leaf* leaf, ClassId label, ExampleRef ref, int copies) {
  leaf->counts[label] += copies;
  leaf->arrivals += static_cast<uint64_t>(copies);
  std::vector<ExampleRef>& reservoir = leaf->reservoir[label];
  const uint64_t seen = ++leaf->reservoir_seen[label];
  if (reservoir.size() < static_cast<size_t>(options_.leaf_reservoir_per_class)) {
    reservoir.push_back(ref);
  } else {
    const uint64_t j = tree->rng() % seen;
    if (j < reservoir.size()) reservoir[j] = ref;
  }
}

void StreamingForest::AddExample(const float* features, ClassId label) {
  if (label == kNoClass) return;
  EnsureClass(label);
  ++examples_seen_;
  ClassBank& bank = banks_[label];
  ++bank.seen;
  uint32_t slot;
  const size_t capacity = static_cast<size_t>(options_.bank_per_class);
  const size_t dim = static_cast<size_t>(feature_dim_);
  if (bank.filled < capacity) {
    slot = static_cast<uint32_t>(bank.filled++);
    bank.features.resize(bank.filled * dim);
    bank.generation.push_back(0);
  } else {
    slot = static_cast<uint32_t>(rng_() % capacity);
    ++bank.generation[slot];
  }
  std::copy(features, features + dim, bank.features.begin() + slot * dim);
  const ExampleRef ref{slot, bank.generation[slot]};
  const float* stored = BankFeatures(label, slot);
  std::poisson_distribution<int> bagging(1.0);
  for (Tree& tree : trees_) {
    const int copies = bagging(tree.rng);
    if (copies == 0) continue;
    Leaf& leaf = tree.leaves[tree.nodes[LeafOf(tree, stored)].leaf];
    AddToLeaf(&tree, &leaf, label, ref, copies);
  }
}

void StreamingForest::AddExamples(const float* features, const ClassId* labels, size_t count) {
  for (size_t i = 0; i < count; ++i) AddExample(features + i * feature_dim_, labels[i]);
}

StreamingForest::UpdateSummary StreamingForest::Update() {
  UpdateSummary summary;
  const std::vector<double> weights = ClassWeights();
  std::vector<SplitCandidate> candidates;
  std::vector<double> h(num_classes_);
  for (int t = 0; t < static_cast<int>(trees_.size()); ++t) {
    const Tree& tree = trees_[t];
    for (int n = 0; n < static_cast<int>(tree.nodes.size()); ++n) {
      if (tree.nodes[n].feature >= 0) continue;
      const Leaf& leaf = tree.leaves[tree.nodes[n].leaf];
      if (leaf.depth >= options_.max_depth) continue;
      if (leaf.tried && leaf.arrivals < static_cast<uint64_t>(options_.min_examples_to_split)) {
        continue;
      }
      size_t stored = 0;
      for (const auto& r : leaf.reservoir) stored += r.size();
      if (stored < static_cast<size_t>(options_.min_examples_to_split)) continue;
      double sum = 0;
      for (int c = 0; c < num_classes_; ++c) sum += h[c] = leaf.counts[c] * weights[c];
      const double entropy = Entropy(h.data(), num_classes_, sum);
      if (entropy <= 0) continue;
      candidates.push_back({t, n, sum * entropy});
    }
  }
  summary.candidate_leaves = static_cast<int>(candidates.size());
  const size_t budget = std::min(candidates.size(), static_cast<size_t>(options_.split_budget));
  std::partial_sort(candidates.begin(), candidates.begin() + budget, candidates.end(),
                    [](const auto& a, const auto& b) { return a.priority > b.priority; });
  for (size_t i = 0; i < budget; ++i) {
    summary.splits += TrySplit(candidates[i].tree, candidates[i].node, weights);
  }
  for (const Tree& tree : trees_) {
    summary.nodes += tree.nodes.size();
    for (const Leaf& leaf : tree.leaves)
      summary.max_depth = std::max(summary.max_depth, leaf.depth);
  }
  return summary;
}

bool StreamingForest::TrySplit(int tree_index, int node_index, const std::vector<double>& weights) {
  Tree& tree = trees_[tree_index];
  const int leaf_index = tree.nodes[node_index].leaf;
  const LeafExamples examples = TakeLeafExamples(&tree.leaves[leaf_index]);
  if (examples.rows.size() < static_cast<size_t>(options_.min_examples_to_split)) return false;
  const SplitChoice best = BestSplit(examples, weights, &tree.rng);
  if (best.feature < 0 || best.gain < options_.min_gain_bits) return false;
  SplitLeaf(&tree, node_index, examples, best);
  return true;
}

StreamingForest::LeafExamples StreamingForest::TakeLeafExamples(Leaf* leaf) const {
  // Stale references (to bank slots since reused) are dropped here.
  LeafExamples examples;
  for (int c = 0; c < num_classes_; ++c) {
    std::erase_if(leaf->reservoir[c],
                  [&](const ExampleRef& r) { return !IsValid(static_cast<ClassId>(c), r); });
    for (const ExampleRef& r : leaf->reservoir[c]) {
      examples.rows.push_back(BankFeatures(static_cast<ClassId>(c), r.slot));
      examples.labels.push_back(static_cast<ClassId>(c));
      examples.refs.push_back(r);
    }
  }
  leaf->tried = true;
  leaf->arrivals = 0;
  return examples;
}

StreamingForest::SplitChoice StreamingForest::BestSplit(const LeafExamples& examples,
                                                        const std::vector<double>& weights,
                                                        std::mt19937_64* rng) const {
  const int k = num_classes_;
  const size_t n = examples.rows.size();
  std::vector<double> parent(k, 0.0);
  for (size_t i = 0; i < n; ++i) parent[examples.labels[i]] += weights[examples.labels[i]];
  double parent_sum = 0;
  for (int c = 0; c < k; ++c) parent_sum += parent[c];
  const double parent_entropy = Entropy(parent.data(), k, parent_sum);
  SplitChoice best;
  if (parent_entropy <= 0) return best;

  // Candidate features: a share of them from the last tail_features (e.g. a VOP's geometric
  // numbers), the rest from all; each threshold halfway between two examples' values.
  const int tail = std::min(options_.tail_features, feature_dim_);
  const int tail_candidates =
      tail > 0 ? static_cast<int>(std::lround(options_.tail_share * options_.candidate_splits)) : 0;
  std::vector<double> left(k), right(k);
  for (int s = 0; s < options_.candidate_splits; ++s) {
    const bool from_tail = s < tail_candidates;
    const int feature =
        from_tail ? feature_dim_ - tail + static_cast<int>((*rng)() % static_cast<uint64_t>(tail))
                  : static_cast<int>((*rng)() % static_cast<uint64_t>(feature_dim_));
    const float a = examples.rows[(*rng)() % n][feature];
    const float b = examples.rows[(*rng)() % n][feature];
    if (a == b) continue;
    const float threshold = 0.5f * (a + b);
    const double gain = SplitGain(examples, weights, feature, threshold, parent, parent_sum,
                                  parent_entropy, &left, &right);
    if (gain > best.gain) best = {feature, threshold, gain};
  }
  return best;
}

double StreamingForest::SplitGain(const LeafExamples& examples, const std::vector<double>& weights,
                                  int feature, float threshold, const std::vector<double>& parent,
                                  double parent_sum, double parent_entropy,
                                  std::vector<double>* left, std::vector<double>* right) const {
  const int k = num_classes_;
  const size_t n = examples.rows.size();
  const size_t min_child = static_cast<size_t>(options_.min_child_examples);
  std::fill(left->begin(), left->end(), 0.0);
  size_t n_left = 0;
  for (size_t i = 0; i < n; ++i) {
    if (examples.rows[i][feature] < threshold) {
      (*left)[examples.labels[i]] += weights[examples.labels[i]];
      ++n_left;
    }
  }
  if (n_left < min_child || n - n_left < min_child) return -std::numeric_limits<double>::infinity();
  double left_sum = 0, right_sum = 0;
  for (int c = 0; c < k; ++c) {
    (*right)[c] = parent[c] - (*left)[c];
    left_sum += (*left)[c];
    right_sum += (*right)[c];
  }
  return parent_entropy - (left_sum * Entropy(left->data(), k, left_sum) +
                           right_sum * Entropy(right->data(), k, right_sum)) /
                              parent_sum;
}

void StreamingForest::SplitLeaf(Tree* tree, int node_index, const LeafExamples& examples,
                                const SplitChoice& split) {
  const int k = num_classes_;
  const int leaf_index = tree->nodes[node_index].leaf;
  // The leaf becomes a split; its slot in `leaves` goes to the left child, a new one to the right.
  Leaf parent_leaf = std::move(tree->leaves[leaf_index]);
  Leaf left_leaf = NewLeaf(parent_leaf.depth + 1), right_leaf = NewLeaf(parent_leaf.depth + 1);
  std::vector<double> n_left(k, 0.0), n_right(k, 0.0);
  for (size_t i = 0; i < examples.rows.size(); ++i) {
    const bool goes_left = examples.rows[i][split.feature] < split.threshold;
    const ClassId label = examples.labels[i];
    Leaf& child = goes_left ? left_leaf : right_leaf;
    child.reservoir[label].push_back(examples.refs[i]);
    ++child.reservoir_seen[label];
    (goes_left ? n_left : n_right)[label] += 1;
  }
  // The streamed counts (which include examples no longer in the reservoir) split in the
  // proportion of the reservoir.
  for (int c = 0; c < k; ++c) {
    const double total = n_left[c] + n_right[c];
    if (total > 0) {
      left_leaf.counts[c] = parent_leaf.counts[c] * n_left[c] / total;
      right_leaf.counts[c] = parent_leaf.counts[c] * n_right[c] / total;
    }
  }
  tree->leaves[leaf_index] = std::move(left_leaf);
  tree->leaves.push_back(std::move(right_leaf));
  const int32_t left_node = static_cast<int32_t>(tree->nodes.size());
  tree->nodes.push_back(TreeNode{-1, 0, -1, -1, leaf_index});
  tree->nodes.push_back(TreeNode{-1, 0, -1, -1, static_cast<int32_t>(tree->leaves.size() - 1)});
  TreeNode& node = tree->nodes[node_index];
  node.feature = split.feature;
  node.threshold = split.threshold;
  node.left = left_node;
  node.right = left_node + 1;
  node.leaf = -1;
}

ForestModel StreamingForest::Snapshot() const {
  ForestModel model;
  model.feature_dim_ = feature_dim_;
  if (num_classes_ == 0) return model;
  model.num_classes_ = num_classes_;
  const std::vector<double> weights = ClassWeights();
  // Prior for a leaf that has seen nothing: the class weights' share of all examples.
  std::vector<double> prior(num_classes_, 0.0);
  double prior_sum = 0;
  for (int c = 0; c < num_classes_; ++c) {
    prior_sum += prior[c] = weights[c] * static_cast<double>(banks_[c].seen);
  }
  std::vector<double> h(num_classes_);
  for (const Tree& tree : trees_) {
    const int32_t base = static_cast<int32_t>(model.nodes_.size());
    model.tree_roots_.push_back(base);
    for (const TreeNode& node : tree.nodes) {
      ForestModel::Node out;
      if (node.feature >= 0) {
        out.feature = node.feature;
        out.threshold = node.threshold;
        out.left = base + node.left;
        out.right = base + node.right;
      } else {
        out.feature = -1;
        out.left = static_cast<int32_t>(model.leaf_posteriors_.size() / num_classes_);
        const Leaf& leaf = tree.leaves[node.leaf];
        double sum = 0;
        for (int c = 0; c < num_classes_; ++c) sum += h[c] = leaf.counts[c] * weights[c];
        if (sum <= 0) {
          h = prior;
          sum = prior_sum;
        }
        for (int c = 0; c < num_classes_; ++c) {
          model.leaf_posteriors_.push_back(static_cast<float>(h[c] / sum));
        }
      }
      model.nodes_.push_back(out);
    }
  }
  return model;
}

// ---------------------------------------------------------------------------------------------
// ExampleStore

ExampleStore::ExampleStore(int feature_dim, size_t capacity_per_class, uint64_t seed)
    : feature_dim_(feature_dim),
      capacity_per_class_(std::max<size_t>(capacity_per_class, 1)),
      rng_(seed) {}

void ExampleStore::RemoveLocked(const Location& location) {
  std::vector<Entry>& entries = classes_[location.label];
  if (location.index + 1 != entries.size()) {
    entries[location.index] = std::move(entries.back());
    where_[entries[location.index].key] = location;
  }
  entries.pop_back();
}

void ExampleStore::Add(const VoxelKey& key, const float* features, ClassId label) {
  if (label == kNoClass) return;
  std::lock_guard lock(mutex_);
  if (label >= classes_.size()) classes_.resize(label + 1);
  if (const auto it = where_.find(key); it != where_.end()) {
    if (it->second.label == label) {
      std::copy(features, features + feature_dim_,
                classes_[label][it->second.index].features.begin());
      ++version_;
      return;
    }
    RemoveLocked(it->second);
    where_.erase(key);
  }
  std::vector<Entry>& entries = classes_[label];
  Entry entry{key, std::vector<float>(features, features + feature_dim_)};
  if (entries.size() < capacity_per_class_) {
    where_[key] = {label, entries.size()};
    entries.push_back(std::move(entry));
  } else {
    const size_t j = rng_() % entries.size();
    where_.erase(entries[j].key);
    where_[key] = {label, j};
    entries[j] = std::move(entry);
  }
  ++version_;
}

bool ExampleStore::Remove(const VoxelKey& key) {
  std::lock_guard lock(mutex_);
  const auto it = where_.find(key);
  if (it == where_.end()) return false;
  RemoveLocked(it->second);
  where_.erase(key);
  ++version_;
  return true;
}

void ExampleStore::ReplaceClass(ClassId from, ClassId into) {
  std::vector<Entry> moving;
  {
    std::lock_guard lock(mutex_);
    if (from >= classes_.size() || from == into) return;
    moving = std::move(classes_[from]);
    classes_[from].clear();
    for (const Entry& e : moving) where_.erase(e.key);
  }
  for (const Entry& e : moving) Add(e.key, e.features.data(), into);
}

size_t ExampleStore::Sample(size_t count, std::mt19937_64* rng, std::vector<float>* features,
                            std::vector<ClassId>* labels) const {
  std::lock_guard lock(mutex_);
  std::vector<ClassId> present;
  for (size_t c = 0; c < classes_.size(); ++c) {
    if (!classes_[c].empty()) present.push_back(static_cast<ClassId>(c));
  }
  if (present.empty()) return 0;
  const size_t first = (*rng)() % present.size();
  features->reserve(features->size() + count * feature_dim_);
  for (size_t i = 0; i < count; ++i) {
    const ClassId c = present[(first + i) % present.size()];
    const Entry& e = classes_[c][(*rng)() % classes_[c].size()];
    features->insert(features->end(), e.features.begin(), e.features.end());
    labels->push_back(c);
  }
  return count;
}

void ExampleStore::Columns(std::span<const int> dims, std::vector<float>* values,
                           std::vector<ClassId>* labels) const {
  std::lock_guard lock(mutex_);
  for (size_t c = 0; c < classes_.size(); ++c) {
    for (const Entry& e : classes_[c]) {
      for (const int d : dims) values->push_back(e.features[d]);
      labels->push_back(static_cast<ClassId>(c));
    }
  }
}

void ExampleStore::Export(std::vector<VoxelKey>* keys, std::vector<float>* features,
                          std::vector<ClassId>* labels) const {
  std::lock_guard lock(mutex_);
  for (size_t c = 0; c < classes_.size(); ++c) {
    for (const Entry& e : classes_[c]) {
      keys->push_back(e.key);
      features->insert(features->end(), e.features.begin(), e.features.end());
      labels->push_back(static_cast<ClassId>(c));
    }
  }
}

size_t ExampleStore::size() const {
  std::lock_guard lock(mutex_);
  return where_.size();
}

size_t ExampleStore::size_of_class(ClassId label) const {
  std::lock_guard lock(mutex_);
  return label < classes_.size() ? classes_[label].size() : 0;
}

// ---------------------------------------------------------------------------------------------
// BackgroundTrainer

BackgroundTrainer::BackgroundTrainer(const StreamingForestOptions& forest_options,
                                     const ExampleStore* store,
                                     const BackgroundTrainerOptions& options)
    : options_(options),
      store_(store),
      forest_(forest_options, store->feature_dim()),
      rng_(options.seed),
      model_(std::make_shared<const ForestModel>()) {
  if (options_.run_thread) thread_ = std::thread([this] { Run(); });
}

BackgroundTrainer::~BackgroundTrainer() {
  {
    const std::lock_guard lock(stop_mutex_);
    stop_ = true;
  }
  stop_cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

std::shared_ptr<const ForestModel> BackgroundTrainer::Model() const {
  std::lock_guard lock(mutex_);
  return model_;
}

void BackgroundTrainer::Restore(std::shared_ptr<const ForestModel> model) {
  {
    std::lock_guard lock(mutex_);
    model_ = std::move(model);
  }
  published_.notify_all();
}

void BackgroundTrainer::SetTraining(bool enabled) { training_ = enabled; }

BackgroundTrainer::Stats BackgroundTrainer::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

bool BackgroundTrainer::WaitForUpdates(uint64_t updates, int timeout_ms) const {
  std::unique_lock lock(mutex_);
  return published_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                             [&] { return stats_.updates >= updates; });
}

bool BackgroundTrainer::TrainRound() {
  if (options_.run_thread) return false;  // the thread owns forest_
  return Round();
}

void BackgroundTrainer::Run() {
  while (!stop_) {
    if (Round()) continue;
    std::unique_lock lock(stop_mutex_);
    stop_cv_.wait_for(lock, std::chrono::milliseconds(options_.idle_sleep_ms),
                      [&] { return stop_.load(); });
  }
}

bool BackgroundTrainer::Round() {
  const uint64_t version = store_->version();
  // Nothing to learn: paused, no examples, or the same examples and the last update found no
  // split (more passes over them would only spin the core that fusion needs).
  if (!training_ || store_->size() == 0 || (version == last_version_ && !last_split_)) {
    return false;
  }
  features_.clear();
  labels_.clear();
  const size_t n = store_->Sample(options_.examples_per_update, &rng_, &features_, &labels_);
  if (n == 0) return false;
  Stopwatch watch;
  forest_.AddExamples(features_.data(), labels_.data(), n);
  const StreamingForest::UpdateSummary summary = forest_.Update();
  auto model = std::make_shared<const ForestModel>(forest_.Snapshot());
  const double ms = watch.ElapsedMs();
  last_version_ = version;
  last_split_ = summary.splits > 0;
  {
    std::lock_guard lock(mutex_);
    model_ = std::move(model);
    ++stats_.updates;
    stats_.examples_added += n;
    stats_.last_update_ms = ms;
    stats_.nodes = summary.nodes;
  }
  published_.notify_all();
  return true;
}

}  // namespace paintbrush::semantics
