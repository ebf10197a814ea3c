// A strip of a pose-only member's views around a re-estimation of its relative pose: a few views
// before the server corrected its alignment and a few after (the correction reaches the views in
// small steps), side by side in one PNG, each labelled with its offset from the correction.
#pragma once

#include <deque>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "common/status.h"

namespace paintbrush::client {

// NOT thread safe.
class ViewStrip {
 public:
  // Offsets (in views) from the correction of the views shown: before it negative, after positive.
  static constexpr int kOffsets[] = {-10, -1, 1, 5, 10, 20};

  // Every view the member gets, in order.
  void AddView(const cv::Mat& bgr);
  // The server answered a keyframe with a correction. The strip shows the newest correction whose
  // views it could complete: a correction while one is still being collected is passed over.
  void MarkCorrection();
  // True once the strip has every view it shows for some correction.
  bool complete() const { return complete_; }
  // Writes the strip to `path`: the newest complete one, else the views it has of the one being
  // collected; NOT_FOUND when no correction was seen, INTERNAL when the file cannot be written.
  Status Write(const std::string& path) const;

 private:
  static constexpr int kKeepBefore = 10;  // -kOffsets[0]
  std::deque<cv::Mat> recent_;            // the newest kKeepBefore views
  std::vector<std::pair<int, cv::Mat>> shown_, collecting_;
  bool marked_ = false, complete_ = false;
  int since_ = 0;  // views since the correction shown
};

}  // namespace paintbrush::client
