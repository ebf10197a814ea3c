// Timing of pipeline stages: a monotonic stopwatch and a per-stage record of durations.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <vector>

namespace paintbrush {

// Wall-clock time in ns since the Unix epoch (envelope stamps; comparable across processes).
inline int64_t WallClockNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double ElapsedMs() const {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start_)
        .count();
  }
  void Restart() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

struct DurationSummary {
  size_t count = 0;
  double mean_ms = 0, median_ms = 0, p95_ms = 0, max_ms = 0;
};

// Summary of a set of durations (sorted copy; empty input gives zeros).
DurationSummary Summarise(std::vector<double> durations_ms);

// Durations per named stage. Thread safe.
class StageTimings {
 public:
  // Keeps the most recent `window` durations of each stage for the summaries.
  explicit StageTimings(size_t window = 4096) : window_(window) {}
  void Add(const std::string& stage, double ms);
  std::map<std::string, DurationSummary> Summaries() const;

 private:
  const size_t window_;
  mutable std::mutex mutex_;
  // Guarded by mutex_: ring of recent durations and the total count per stage.
  struct Ring {
    std::vector<double> values;
    size_t next = 0;
    size_t total = 0;
  };
  std::map<std::string, Ring> stages_;
};

}  // namespace paintbrush
