// A per-class model of where surfaces of a class are: a smoothed histogram over (height above the
// ground, how much the surface faces up), fitted to the labelled examples. Colour patches dominate
// the forest's splits (they are 507 of a VOP's 511 numbers, so a split tests the normal or the
// height once in ~128 draws), and a forest taught a few instances by colour alone calls a dark bin's
// side "road". This model is the other expert: the forest's posterior times the geometric
// likelihood of each class (a product of experts; the two are treated as independent given the
// class). Smoothed and floored, so that it only overrules the forest where a class's examples
// never were (a vertical surface a metre up is not road), not where they were merely few.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "common/status.h"

namespace paintbrush::semantics {

struct GeometryPriorOptions {
  // Height bins (metres above the ground): [min_height_m, max_height_m) in bins of height_bin_m;
  // heights outside go to the end bins.
  float min_height_m = -1.0f;
  float max_height_m = 12.0f;
  float height_bin_m = 0.05f;
  // Bins of up·normal over [-1, 1].
  int facing_bins = 8;
  // Surfaces this level or more (|up·normal|) are level: there height tells ground classes apart
  // finely (road, a kerb-high pavement, a lid a metre up); on upright surfaces it is smoothed far
  // more, since there it mostly tells where the helper happened to paint (a facade painted at eye
  // level is a facade at 5 m too).
  float level_facing = 0.7f;
  // Gaussian smoothing of the counts, in metres of height (level and upright surfaces) and in
  // facing bins.
  float height_sigma_m = 0.1f;
  float upright_height_sigma_m = 1.0f;
  float facing_sigma_bins = 1.0f;
  // Share of each class's likelihood spread uniformly over all cells (the floor).
  float floor_share = 0.2f;
  // The likelihood enters raised to this power (1: as fitted; smaller: gentler).
  float exponent = 1.0f;
  // A class needs this many examples before its likelihood is used (otherwise 1 everywhere).
  int min_examples = 8;
};
// INVALID_ARGUMENT naming the first field out of range.
Status Validate(const GeometryPriorOptions& options);

class GeometryPrior {
 public:
  GeometryPrior() = default;  // fitted to nothing: every likelihood is 1
  explicit GeometryPrior(const GeometryPriorOptions& options) : options_(options) {}

  // Fits the model to examples: heights (m above the ground), facings (up·normal, in [-1, 1]) and
  // class ids (0 = none, skipped), one per example. Replaces any earlier fit.
  void Fit(std::span<const float> heights, std::span<const float> facings,
           std::span<const uint16_t> labels, int num_classes);

  // Multiplies `posterior` (num_classes() values, or fewer) by each class's likelihood at this
  // height and facing and renormalises it; unchanged if nothing is fitted or the product is 0.
  void Apply(float height, float facing, std::span<float> posterior) const;

  int num_classes() const { return num_classes_; }
  // The likelihood of `label` at one cell (1 for a class without a model), for tests.
  float Likelihood(uint16_t label, float height, float facing) const;

 private:
  int HeightBin(float height) const;
  int FacingBin(float facing) const;
  // Index into a class's likelihoods: height bin × facing bins + facing bin.
  size_t Cell(float height, float facing) const;
  int height_bins() const;
  // Counts (rows × cols) smoothed and normalised to sum to 1.
  void Normalise(std::vector<float>* grid, int rows, int cols) const;

  GeometryPriorOptions options_;
  int num_classes_ = 0;
  // Per class: height_bins × facing_bins likelihoods (empty: no model).
  std::vector<std::vector<float>> likelihood_;
};

}  // namespace paintbrush::semantics
