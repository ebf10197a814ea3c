#include "common/parallel.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <opencv2/core/utility.hpp>

namespace paintbrush {
namespace {

// One arena per thread count, kept for the process's life: creating an arena per call would cost
// more than the small loops it runs.
tbb::task_arena& ArenaFor(int threads) {
  static std::mutex mutex;
  static std::map<int, std::unique_ptr<tbb::task_arena>> arenas;  // guarded by mutex
  std::lock_guard<std::mutex> lock(mutex);
  std::unique_ptr<tbb::task_arena>& arena = arenas[threads];
  if (!arena) arena = std::make_unique<tbb::task_arena>(threads);
  return *arena;
}

}  // namespace

void ParallelFor(const cv::Range& range, const std::function<void(const cv::Range&)>& body,
                 double stripes) {
  const int length = range.end - range.start;
  if (length <= 0) return;
  const int threads = cv::getNumThreads();
  if (threads <= 1 || length == 1) {
    body(range);
    return;
  }
  // As cv::parallel_for_: `stripes` pieces of about equal length, never fewer rows than one.
  const int pieces =
      stripes > 0 ? std::clamp(static_cast<int>(std::lround(stripes)), 1, length) : length;
  const int grain = (length + pieces - 1) / pieces;
  ArenaFor(threads).execute([&] {
    tbb::parallel_for(
        tbb::blocked_range<int>(range.start, range.end, grain),
        [&](const tbb::blocked_range<int>& r) { body(cv::Range(r.begin(), r.end())); },
        tbb::simple_partitioner());
  });
}

}  // namespace paintbrush
