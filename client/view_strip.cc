#include "client/view_strip.h"

#include <iterator>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

namespace paintbrush::client {

void ViewStrip::AddView(const cv::Mat& bgr) {
  if (bgr.empty()) return;
  recent_.push_back(bgr.clone());
  while (recent_.size() > kKeepBefore) recent_.pop_front();
  if (!marked_) return;
  ++since_;
  for (const int offset : kOffsets) {
    if (offset == since_) collecting_.emplace_back(offset, bgr.clone());
  }
  if (since_ >= kOffsets[std::size(kOffsets) - 1]) {
    shown_ = std::move(collecting_);
    collecting_.clear();
    complete_ = true;
    marked_ = false;
  }
}

void ViewStrip::MarkCorrection() {
  if (marked_) return;
  marked_ = true;
  since_ = 0;
  collecting_.clear();
  // The views before it, from the newest kept: offset -1 is the last one.
  const int kept = static_cast<int>(recent_.size());
  for (const int offset : kOffsets) {
    if (offset < 0 && -offset <= kept) collecting_.emplace_back(offset, recent_[kept + offset]);
  }
}

Status ViewStrip::Write(const std::string& path) const {
  const std::vector<std::pair<int, cv::Mat>>& views = complete_ ? shown_ : collecting_;
  if (views.empty()) return {StatusCode::kNotFound, "no re-estimation seen for the view strip"};
  std::vector<cv::Mat> tiles;
  int previous = 0;
  for (const auto& [offset, view] : views) {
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
