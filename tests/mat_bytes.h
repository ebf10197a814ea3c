// Bit-exact comparison of images for tests: same size, same type and the same bytes.
#pragma once

#include <algorithm>
#include <opencv2/core.hpp>

namespace paintbrush::testing {

// True when `a` and `b` hold the same bit patterns (continuous matrices, as rendered or decoded).
inline bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         (a.empty() || std::equal(a.datastart, a.dataend, b.datastart));
}

}  // namespace paintbrush::testing
