// A per-class model of where surfaces of a class are: a smoothed histogram over (height above the
// ground, how much the surface faces up), and on upright surfaces a second one over the column top
// (how high the surface stacked above a point reaches), fitted to the labelled examples. Colour
// patches dominate the forest's splits (they are 507 of a VOP's 512 numbers, so a split tests a
// geometric one about once in 100 draws), and a forest taught a few instances by colour alone
// calls a dark bin's side "road" and an unpainted red bin "building". This model is the other
// expert: the forest's posterior times the geometric likelihood of each class (a product of
// experts; the factors are treated as independent given the class). Both experts are floored:
// the likelihoods, so that geometry only overrules the forest where a class's examples never
// were (a vertical surface a metre up is not road), not where they were merely few; the forest's
// posterior, so that a class its pure leaves give 0 can still win where geometry says so.
#pragma once

#include <cmath>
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
  // Bin |up·normal| instead (the bins below 0 stay empty): the sign of a TSDF-gradient normal is
  // unreliable at the edge of the observed band (grass seen far down an alley comes out facing
  // down, and the forest called it tree), and height tells a lawn from a crown's underside.
  bool unsigned_facing = true;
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
  // Share of the forest's posterior spread evenly over the classes before the product. A forest of
  // pure leaves grown on a few instances gives exactly 0 to every class its examples never reached
  // there (an unpainted red bin is 7/8 building, 1/8 tree, 0 bin), and no geometric evidence
  // overturns a 0.
  float posterior_floor_share = 0.1f;
  // A class needs this many examples before it has its own likelihood; until then it takes the
  // mean of the other classes' (1 everywhere if no class has one).
  int min_examples = 8;
  // A second, independent factor on upright surfaces: a 1D histogram of the column top (the
  // height reached walking up the surface stacked above a point, VopOptions::column_*), in bins
  // of top_bin_m over [min_height_m, max_top_m), smoothed by top_sigma_m, floored by floor_share
  // and fitted to each class's upright examples (min_examples of them, or the mean). The height
  // of an upright surface mostly records where the helper painted; the top of what it belongs to
  // does not: a bin's side tops out at a metre whatever its colour, a facade's at the cap.
  // Only above top_min_height_m: at the ground, where a road or a lawn meets what stands on it,
  // the voxels of the seam are upright-ish yet ground, and every one would take the column top
  // of the wall or the bin beside it.
  bool use_top = true;
  float top_min_height_m = 0.1f;
  float top_bin_m = 0.1f;
  float max_top_m = 4.0f;
  float top_sigma_m = 0.15f;
};
// INVALID_ARGUMENT naming the first field out of range.
Status Validate(const GeometryPriorOptions& options);

class GeometryPrior {
 public:
  GeometryPrior() = default;  // fitted to nothing: every likelihood is 1
  explicit GeometryPrior(const GeometryPriorOptions& options) : options_(options) {}

  // Fits the model to examples: heights (m above the ground), facings (up·normal, in [-1, 1]),
  // column tops (m above the ground; empty: no top factor) and class ids (0 = none, skipped), one
  // per example. Replaces any earlier fit.
  void Fit(std::span<const float> heights, std::span<const float> facings,
           std::span<const float> tops, std::span<const uint16_t> labels, int num_classes);

  // Multiplies `posterior` (num_classes() values, or fewer) by each class's likelihood at this
  // height, facing and column top, and renormalises it; unchanged if nothing is fitted or the
  // product is 0.
  void Apply(float height, float facing, float top, std::span<float> posterior) const;

  int num_classes() const { return num_classes_; }
  // The likelihood of `label` at one cell (1 if no class has a model), for tests.
  float Likelihood(uint16_t label, float height, float facing) const;
  // The top factor of `label` at this column top (1 if no class has one), for tests.
  float TopLikelihood(uint16_t label, float top) const;
  bool Upright(float facing) const { return std::abs(facing) < options_.level_facing; }

 private:
  int HeightBin(float height) const;
  int FacingBin(float facing) const;
  // Index into a class's likelihoods: height bin × facing bins + facing bin.
  size_t Cell(float height, float facing) const;
  int height_bins() const;
  int top_bins() const;
  int TopBin(float top) const;
  // Whether the top factor counts at this height and facing (and an example there fits it).
  bool UsesTop(float height, float facing) const;
  // Gives each class 1.. without a model the mean of the modelled classes' likelihoods.
  void FillUnmodelled(std::vector<std::vector<float>>* likelihoods);
  // Counts (rows × cols) smoothed and normalised to sum to 1.
  void Normalise(std::vector<float>* grid, int rows, int cols) const;

  GeometryPriorOptions options_;
  int num_classes_ = 0;
  // Per class: height_bins × facing_bins likelihoods (empty: no model).
  std::vector<std::vector<float>> likelihood_;
  // Per class: top_bins top likelihoods on upright surfaces (empty: no factor).
  // Both: class 0 (none) has none; a class without its own model has the mean of the others'.
  std::vector<std::vector<float>> top_likelihood_;
};

}  // namespace paintbrush::semantics
