// Percentiles of large samples (millions of per-pixel errors) without sorting them all.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace paintbrush::bench {

// The q-quantile (q in [0, 1]) by nearest rank, the convention of Summarise() in
// common/stage_timer.h: the ⌈q·n⌉-th smallest value. Reorders `values`; NaN when empty.
template <typename T>
double Percentile(std::vector<T>* values, double q) {
  if (values->empty()) return std::numeric_limits<double>::quiet_NaN();
  const size_t n = values->size();
  const size_t rank = static_cast<size_t>(std::ceil(std::clamp(q, 0.0, 1.0) * n));
  const auto nth = values->begin() + static_cast<std::ptrdiff_t>(std::max<size_t>(rank, 1) - 1);
  std::nth_element(values->begin(), nth, values->end());
  return static_cast<double>(*nth);
}

}  // namespace paintbrush::bench
