#include "client/view_strip.h"

#include <iterator>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace paintbrush::client {

void ViewStrip::AddView(const cv::Mat& bgr) {
  if (bgr.empty() || complete_) return;
  if (!marked_) {
    recent_.push_back(bgr.clone());
    while (recent_.size() > kKeepBefore) recent_.pop_front();
    return;
  }
  ++since_;
  for (const int offset : kOffsets) {
    if (offset == since_) shown_.emplace_back(offset, bgr.clone());
  }
  complete_ = since_ >= kOffsets[std::size(kOffsets) - 1];
}

void ViewStrip::MarkCorrection(int skip) {
  if (marked_ || corrections_++ < skip) return;
  marked_ = true;
  // The views before it, from the newest kept: offset -1 is the last one.
  const int kept = static_cast<int>(recent_.size());
  for (const int offset : kOffsets) {
    if (offset < 0 && -offset <= kept) shown_.emplace_back(offset, recent_[kept + offset]);
  }
}

Status ViewStrip::Write(const std::string& path) const {
  if (shown_.empty()) return {StatusCode::kNotFound, "no re-estimation seen for the view strip"};
  std::vector<cv::Mat> tiles;
  int previous = 0;
  for (const auto& [offset, view] : shown_) {
    cv::Mat tile = view.clone();
    const std::string label = (offset > 0 ? "+" : "") + std::to_string(offset);
    cv::putText(tile, label, {6, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(0, 0, 0), 3);
    cv::putText(tile, label, {6, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.7, cv::Scalar(0, 255, 255), 1);
    if (!tiles.empty()) {
      // A white bar between the views before and after the correction, a thin one elsewhere.
      const int bar = previous < 0 && offset > 0 ? 8 : 2;
      tiles.push_back(cv::Mat(tile.rows, bar, CV_8UC3, cv::Scalar(255, 255, 255)));
    }
    tiles.push_back(tile);
    previous = offset;
  }
  cv::Mat strip;
  cv::hconcat(tiles, strip);
  if (!cv::imwrite(path, strip)) return {StatusCode::kInternal, "cannot write " + path};
  return Status::Ok();
}

}  // namespace paintbrush::client
