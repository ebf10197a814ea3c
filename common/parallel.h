#ifndef PAINTBRUSH_COMMON_PARALLEL_H_
#define PAINTBRUSH_COMMON_PARALLEL_H_

#include <functional>

#include <opencv2/core/types.hpp>

namespace paintbrush {

// Runs `body` over sub-ranges that cover `range` once, in parallel, on as many threads as OpenCV's
// setting allows (cv::setNumThreads / cv::getNumThreads: the one thread-count knob of the client
// side), in about `stripes` pieces (<= 0: the scheduler chooses). Returns when every piece is
// done. The drop-in for cv::parallel_for_: the same split, but the work runs on TBB from this
// library, so ThreadSanitizer sees the hand-off of each piece and its completion. OpenCV's own
// parallel_for_ synchronises inside its uninstrumented library, which TSan reports as races on
// the body's captured state. Thread-safe; `body` must be safe to run concurrently on disjoint
// sub-ranges.
void ParallelFor(const cv::Range& range, const std::function<void(const cv::Range&)>& body,
                 double stripes = -1);

}  // namespace paintbrush

#endif  // PAINTBRUSH_COMMON_PARALLEL_H_
