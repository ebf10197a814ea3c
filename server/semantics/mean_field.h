// A dense-ish pairwise CRF over surface voxels, solved by mean-field inference as in SemanticPaint:
// unaries from the forest's posteriors (and hard user labels), a Potts pairwise term whose weight
// is a mixture of Gaussian kernels on position, colour and normal (an appearance kernel that keeps
// labels from crossing colour or normal edges, and a small smoothness kernel on position alone),
// with the sum over all voxels cut to the neighbours within a radius (the kernels are negligible
// beyond), found once per problem with a spatial hash. Each update is one filtering pass over that
// neighbour graph. The map changes slowly, so the marginals persist between calls: a new problem
// (the next frame's visible voxels) starts from the last marginals of the voxels it shares with the
// previous one, and each frame runs only a few updates.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "common/status.h"
#include "server/semantics/label_store.h"

namespace paintbrush::semantics {

struct MeanFieldOptions {
  // Neighbours farther apart than this share no pairwise term (metres; 3 voxels of 4 cm).
  float radius_m = 0.12f;
  // Appearance kernel: weight and standard deviations on position (m), colour (the units of
  // MeanFieldProblem::colours; CIELab by default) and normal (|n_i − n_j|).
  // With the defaults a voxel on a plane has 28 neighbours whose kernels sum to ~6.4: more than
  // a forest's uncertain posteriors (log-ratios of 0 to 2), less than a confident one (≥ 7).
  float appearance_weight = 0.4f;
  float position_sigma_m = 0.08f;
  float colour_sigma = 8.0f;
  float normal_sigma = 0.3f;
  // Smoothness kernel (position only). Off by default: it is blind to edges, and where unaries
  // are flat, mean-field amplifies even a small leak across an edge into a whole region.
  float smoothness_weight = 0.0f;
  float smoothness_sigma_m = 0.04f;
  // Posteriors are clamped below by this before their logarithm (a forest leaf can say 0).
  float min_probability = 1e-4f;
};
// INVALID_ARGUMENT naming the first field out of range.
Status Validate(const MeanFieldOptions& options);

// The voxels of one problem, in parallel arrays of equal length.
struct MeanFieldProblem {
  int num_classes = 0;  // posterior length
  // The class each of the num_classes columns stands for, ascending (empty: column c is class
  // c). A caller that carries only the classes in play keeps the problem's cost independent of
  // how many classes exist. Marginals warm-start only from a problem with the same columns.
  std::vector<ClassId> classes;
  std::vector<VoxelKey> keys;  // identity of each voxel across problems (warm start)
  std::vector<Eigen::Vector3f> positions_W;
  std::vector<Eigen::Vector3f> colours;  // CIELab (see RgbToLab)
  std::vector<Eigen::Vector3f> normals_W;
  // num_classes per voxel, row-major: the forest's posteriors. All-equal rows mean "no idea".
  std::vector<float> unaries;
  // A hard label per voxel (user-painted; its column), or kNoClass. Fixed voxels keep a one-hot
  // marginal. With `classes` given, column 0 stands for kNoClass too.
  std::vector<ClassId> fixed_labels;
};

// NOT thread safe (one per map; Iterate itself uses all cores).
class MeanFieldCrf {
 public:
  explicit MeanFieldCrf(const MeanFieldOptions& options = {});

  // Takes a new problem: builds its neighbour graph and starts each voxel's marginal from its
  // last marginal if the previous problem had the same key (and class count), else from its
  // unary. INVALID_ARGUMENT if the arrays disagree in length or a fixed label is out of range.
  Status SetProblem(MeanFieldProblem problem);
  // New unaries for one voxel (the forest predicted it again); the marginal is kept. Ignored for
  // voxel ≥ size().
  void SetUnary(size_t voxel, const float* posterior);
  // A user label arrived (or kNoClass to release a voxel). Ignored when out of range.
  void SetFixedLabel(size_t voxel, ClassId label);

  // `iterations` parallel mean-field updates:
  //   Q_i(l) ∝ exp(log U_i(l) + Σ_j k(i, j) Q_j(l))   (Potts: agreeing with neighbours is cheaper)
  void Iterate(int iterations);

  size_t size() const { return problem_.keys.size(); }
  int num_classes() const { return problem_.num_classes; }
  size_t num_edges() const { return neighbours_.size(); }
  // The marginal of one voxel (num_classes() floats).
  const float* marginal(size_t voxel) const { return &q_[voxel * stride_]; }
  // All marginals, size() × num_classes(), row-major (a copy).
  std::vector<float> Marginals() const;
  // argmax of each voxel's marginal.
  std::vector<ClassId> Labels() const;
  // Voxels whose marginal came from the previous problem in the last SetProblem.
  size_t warm_started() const { return warm_started_; }

 private:
  void BuildNeighbours();
  void ResetFixed(size_t voxel);

  const MeanFieldOptions options_;
  MeanFieldProblem problem_;
  // Rows of the per-voxel arrays below are padded to `stride_` floats (a multiple of 8) so that
  // one update is a run of 8-wide multiply-adds per edge.
  size_t stride_ = 8;
  std::vector<float> log_unaries_;  // size × stride_ (padding: a large negative number)
  std::vector<uint32_t> offsets_;   // CSR: neighbours of i are [offsets_[i], offsets_[i + 1])
  std::vector<uint32_t> neighbours_;
  std::vector<float> weights_;
  std::vector<float> q_, next_q_;  // size × stride_ (padding: 0)
  size_t warm_started_ = 0;
};

}  // namespace paintbrush::semantics
