#include "common/stage_timer.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace paintbrush {

DurationSummary Summarise(std::vector<double> d) {
  DurationSummary s;
  if (d.empty()) return s;
  std::sort(d.begin(), d.end());
  s.count = d.size();
  s.mean_ms = std::accumulate(d.begin(), d.end(), 0.0) / d.size();
  // Median as the mean of the middle pair for even counts; p95 by nearest rank.
  const size_t n = d.size();
  s.median_ms = n % 2 ? d[n / 2] : 0.5 * (d[n / 2 - 1] + d[n / 2]);
  s.p95_ms = d[std::min(n - 1, static_cast<size_t>(std::ceil(0.95 * n)) - 1)];
  s.max_ms = d.back();
  return s;
}

void StageTimings::Add(const std::string& stage, double ms) {
  std::lock_guard lock(mutex_);
  Ring& ring = stages_[stage];
  if (ring.values.size() < window_) {
    ring.values.push_back(ms);
  } else {
    ring.values[ring.next] = ms;
    ring.next = (ring.next + 1) % window_;
  }
  ++ring.total;
}

std::map<std::string, DurationSummary> StageTimings::Summaries() const {
  std::lock_guard lock(mutex_);
  std::map<std::string, DurationSummary> out;
  for (const auto& [stage, ring] : stages_) {
    DurationSummary s = Summarise(ring.values);
    s.count = ring.total;
    out[stage] = s;
  }
  return out;
}

}  // namespace paintbrush
