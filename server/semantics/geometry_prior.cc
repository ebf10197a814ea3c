#include "server/semantics/geometry_prior.h"

#include <algorithm>
#include <cmath>

namespace paintbrush::semantics {
namespace {

// A normalised 1D Gaussian kernel of radius ⌈3σ⌉ (σ in bins; σ ≤ 0: the identity).
std::vector<float> Kernel(float sigma) {
  if (!(sigma > 0)) return {1.0f};
  const int radius = static_cast<int>(std::ceil(3 * sigma));
  std::vector<float> k(2 * radius + 1);
  float sum = 0;
  for (int i = -radius; i <= radius; ++i) {
    sum += k[i + radius] = std::exp(-0.5f * static_cast<float>(i * i) / (sigma * sigma));
  }
  for (float& v : k) v /= sum;
  return k;
}

// Convolves rows × cols `grid` with `kernel` along one axis (clamped at the ends, so that no mass
// leaves the grid).
void Smooth(std::vector<float>* grid, int rows, int cols, const std::vector<float>& kernel,
            bool along_rows) {
  const int radius = static_cast<int>(kernel.size() / 2);
  std::vector<float> out(grid->size(), 0.0f);
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const float v = (*grid)[static_cast<size_t>(r) * cols + c];
      if (v == 0) continue;
      for (int i = -radius; i <= radius; ++i) {
        const int rr = along_rows ? std::clamp(r + i, 0, rows - 1) : r;
        const int cc = along_rows ? c : std::clamp(c + i, 0, cols - 1);
        out[static_cast<size_t>(rr) * cols + cc] += v * kernel[i + radius];
      }
    }
  }
  *grid = std::move(out);
}

// Scales `grid` to sum to 1.
void NormaliseSum(std::vector<float>* grid) {
  float total = 0;
  for (float v : *grid) total += v;
  for (float& v : *grid) v /= total;
}

// Bins of `width` over [lo, hi) (at least one), and the bin of `value` among them (values outside
// go to the end bins, non-finite ones to bin 0).
int BinCount(float lo, float hi, float width) {
  return std::max(1, static_cast<int>(std::ceil((hi - lo) / width)));
}
int BinOf(float value, float lo, float width, int bins) {
  if (!std::isfinite(value)) return 0;
  return std::clamp(static_cast<int>(std::floor((value - lo) / width)), 0, bins - 1);
}

// A normalised distribution over `cells` cells to likelihoods relative to uniform (a class spread
// evenly has likelihood 1 everywhere), floored and tempered.
void ToLikelihood(std::vector<float>* grid, float floor_share, float exponent) {
  const float cells = static_cast<float>(grid->size());
  for (float& v : *grid)
    v = std::pow(((1 - floor_share) * v + floor_share / cells) * cells, exponent);
}

Status OutOfRange(const char* field, const char* range) {
  return {StatusCode::kInvalidArgument,
          std::string("GeometryPriorOptions.") + field + " must be " + range};
}

}  // namespace

Status Validate(const GeometryPriorOptions& o) {
  if (!(o.height_bin_m > 0)) return OutOfRange("height_bin_m", "> 0");
  if (!(o.max_height_m > o.min_height_m)) return OutOfRange("max_height_m", "> min_height_m");
  if ((o.max_height_m - o.min_height_m) / o.height_bin_m > 10000) {
    return OutOfRange("height_bin_m", "at least 1/10000 of the height range");
  }
  if (o.facing_bins < 1 || o.facing_bins > 1000) return OutOfRange("facing_bins", "in [1, 1000]");
  if (!(o.level_facing >= 0 && o.level_facing <= 1)) return OutOfRange("level_facing", "in [0, 1]");
  const float range = o.max_height_m - o.min_height_m;
  if (!(o.height_sigma_m >= 0 && o.height_sigma_m <= range)) {
    return OutOfRange("height_sigma_m", "in [0, max_height_m - min_height_m]");
  }
  if (!(o.upright_height_sigma_m >= 0 && o.upright_height_sigma_m <= range)) {
    return OutOfRange("upright_height_sigma_m", "in [0, max_height_m - min_height_m]");
  }
  if (!(o.facing_sigma_bins >= 0 && o.facing_sigma_bins <= o.facing_bins)) {
    return OutOfRange("facing_sigma_bins", "in [0, facing_bins]");
  }
  if (!(o.floor_share > 0 && o.floor_share <= 1)) return OutOfRange("floor_share", "in (0, 1]");
  if (!(o.exponent >= 0 && o.exponent <= 4)) return OutOfRange("exponent", "in [0, 4]");
  if (!(o.posterior_floor_share >= 0 && o.posterior_floor_share <= 1)) {
    return OutOfRange("posterior_floor_share", "in [0, 1]");
  }
  if (o.min_examples < 1) return OutOfRange("min_examples", "≥ 1");
  if (!(o.top_bin_m > 0)) return OutOfRange("top_bin_m", "> 0");
  if (!std::isfinite(o.top_min_height_m)) return OutOfRange("top_min_height_m", "finite");
  if (!(o.max_top_m > o.min_height_m)) return OutOfRange("max_top_m", "> min_height_m");
  if ((o.max_top_m - o.min_height_m) / o.top_bin_m > 10000) {
    return OutOfRange("top_bin_m", "at least 1/10000 of the top range");
  }
  if (!(o.top_sigma_m >= 0 && o.top_sigma_m <= o.max_top_m - o.min_height_m)) {
    return OutOfRange("top_sigma_m", "in [0, max_top_m - min_height_m]");
  }
  return Status::Ok();
}

int GeometryPrior::height_bins() const {
  return BinCount(options_.min_height_m, options_.max_height_m, options_.height_bin_m);
}

int GeometryPrior::top_bins() const {
  return BinCount(options_.min_height_m, options_.max_top_m, options_.top_bin_m);
}

int GeometryPrior::TopBin(float top) const {
  return BinOf(top, options_.min_height_m, options_.top_bin_m, top_bins());
}

int GeometryPrior::HeightBin(float height) const {
  return BinOf(height, options_.min_height_m, options_.height_bin_m, height_bins());
}

bool GeometryPrior::UsesTop(float height, float facing) const {
  return Upright(facing) && height >= options_.top_min_height_m;
}

size_t GeometryPrior::Cell(float height, float facing) const {
  return static_cast<size_t>(HeightBin(height)) * options_.facing_bins + FacingBin(facing);
}

int GeometryPrior::FacingBin(float facing) const {
  if (!std::isfinite(facing)) return 0;
  if (options_.unsigned_facing) facing = std::abs(facing);
  const int bin = static_cast<int>(std::floor(0.5f * (facing + 1.0f) * options_.facing_bins));
  return std::clamp(bin, 0, options_.facing_bins - 1);
}

void GeometryPrior::Normalise(std::vector<float>* grid, int rows, int cols) const {
  // Along height: the level kernel in level facing columns, the upright one elsewhere.
  std::vector<float> upright = *grid;
  Smooth(grid, rows, cols, Kernel(options_.height_sigma_m / options_.height_bin_m),
         /*along_rows=*/true);
  Smooth(&upright, rows, cols, Kernel(options_.upright_height_sigma_m / options_.height_bin_m),
         /*along_rows=*/true);
  for (int c = 0; c < cols; ++c) {
    const float centre = (static_cast<float>(c) + 0.5f) / static_cast<float>(cols) * 2.0f - 1.0f;
    if (std::abs(centre) >= options_.level_facing) continue;
    for (int r = 0; r < rows; ++r) {
      (*grid)[static_cast<size_t>(r) * cols + c] = upright[static_cast<size_t>(r) * cols + c];
    }
  }
  Smooth(grid, rows, cols, Kernel(options_.facing_sigma_bins), /*along_rows=*/false);
  NormaliseSum(grid);
}

void GeometryPrior::Fit(std::span<const float> heights, std::span<const float> facings,
                        std::span<const float> tops, std::span<const uint16_t> labels,
                        int num_classes) {
  num_classes_ = std::max(0, num_classes);
  likelihood_.assign(num_classes_, {});
  top_likelihood_.assign(num_classes_, {});
  const int rows = height_bins(), cols = options_.facing_bins;
  const size_t cells = static_cast<size_t>(rows) * cols;
  const bool with_tops = options_.use_top && !tops.empty();
  std::vector<std::vector<float>> counts(num_classes_), top_counts(num_classes_);
  std::vector<int> examples(num_classes_, 0), upright(num_classes_, 0);
  const size_t n = std::min({heights.size(), facings.size(), labels.size()});
  for (size_t i = 0; i < n; ++i) {
    const int c = labels[i];
    if (c <= 0 || c >= num_classes_) continue;
    if (counts[c].empty()) counts[c].assign(cells, 0.0f);
    counts[c][Cell(heights[i], facings[i])] += 1;
    ++examples[c];
    if (with_tops && i < tops.size() && UsesTop(heights[i], facings[i])) {
      if (top_counts[c].empty()) top_counts[c].assign(top_bins(), 0.0f);
      top_counts[c][TopBin(tops[i])] += 1;
      ++upright[c];
    }
  }
  // Each class's smoothed distribution over the cells, floored, relative to uniform, tempered.
  for (int c = 1; c < num_classes_; ++c) {
    if (examples[c] >= options_.min_examples) {
      Normalise(&counts[c], rows, cols);
      ToLikelihood(&counts[c], options_.floor_share, options_.exponent);
      likelihood_[c] = std::move(counts[c]);
    }
    if (upright[c] >= options_.min_examples) {
      std::vector<float>& grid = top_counts[c];
      Smooth(&grid, top_bins(), 1, Kernel(options_.top_sigma_m / options_.top_bin_m),
             /*along_rows=*/true);
      NormaliseSum(&grid);
      ToLikelihood(&grid, options_.floor_share, options_.exponent);
      top_likelihood_[c] = std::move(grid);
    }
  }
  // A class without a model is where the average class is: the mean of the modelled classes'
  // likelihoods, not 1 (uniform), which would favour it wherever the modelled classes are
  // concentrated (the grass at a facade's foot, unmodelled upright, would lose to the facade at
  // every column top the facade's examples share).
  FillUnmodelled(&likelihood_);
  FillUnmodelled(&top_likelihood_);
}

void GeometryPrior::FillUnmodelled(std::vector<std::vector<float>>* likelihoods) {
  std::vector<float> mean;
  int modelled = 0;
  for (int c = 1; c < num_classes_; ++c) {
    const std::vector<float>& l = (*likelihoods)[c];
    if (l.empty()) continue;
    if (mean.empty()) mean.assign(l.size(), 0.0f);
    for (size_t i = 0; i < l.size(); ++i) mean[i] += l[i];
    ++modelled;
  }
  if (modelled == 0) return;
  for (float& v : mean) v /= static_cast<float>(modelled);
  for (int c = 1; c < num_classes_; ++c) {
    if ((*likelihoods)[c].empty()) (*likelihoods)[c] = mean;
  }
}

float GeometryPrior::Likelihood(uint16_t label, float height, float facing) const {
  if (label >= likelihood_.size() || likelihood_[label].empty()) return 1.0f;
  return likelihood_[label][Cell(height, facing)];
}

float GeometryPrior::TopLikelihood(uint16_t label, float top) const {
  if (label >= top_likelihood_.size() || top_likelihood_[label].empty()) return 1.0f;
  return top_likelihood_[label][TopBin(top)];
}

void GeometryPrior::Apply(float height, float facing, float top, std::span<float> posterior) const {
  if (likelihood_.empty()) return;
  const size_t cell = Cell(height, facing);
  const bool upright = UsesTop(height, facing);
  const int top_bin = TopBin(top);
  float sum = 0;
  thread_local std::vector<float> product;
  product.assign(posterior.begin(), posterior.end());
  // The floor, over the classes proper (0, "none", is never a class to give mass to).
  if (product.size() > 1) {
    const float share = options_.posterior_floor_share;
    const float even = share / static_cast<float>(product.size() - 1);
    product[0] *= 1 - share;
    for (size_t c = 1; c < product.size(); ++c) product[c] = (1 - share) * product[c] + even;
  }
  for (size_t c = 0; c < product.size(); ++c) {
    if (c < likelihood_.size() && !likelihood_[c].empty()) product[c] *= likelihood_[c][cell];
    if (upright && c < top_likelihood_.size() && !top_likelihood_[c].empty()) {
      product[c] *= top_likelihood_[c][top_bin];
    }
    sum += product[c];
  }
  if (!(sum > 0) || !std::isfinite(sum)) return;
  for (size_t c = 0; c < product.size(); ++c) posterior[c] = product[c] / sum;
}

}  // namespace paintbrush::semantics
