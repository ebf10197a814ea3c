#include "common/objects/object_detectors.h"

#include <opencv2/core.hpp>

#include "common/objects/detector_options.h"
#include "common/parallel.h"

namespace paintbrush::objects {
namespace {

// Drops the chairs of `chairs` (not flagged taller than a chair) that lie within the options'
// yield radius of a detection labelled yield_to_label among `found` (every detector's).
void YieldToOthers(const proto::AngleSegmentationOptions& o,
                   const std::vector<std::vector<Detection>>& found,
                   std::vector<Detection>* chairs) {
  if (o.yield_to_label().empty() || o.yield_radius_m() <= 0) return;
  const float radius = static_cast<float>(o.yield_radius_m());
  std::erase_if(*chairs, [&](const Detection& chair) {
    if (chair.top_layer_hit) return false;
    for (const std::vector<Detection>& f : found) {
      for (const Detection& d : f) {
        if (d.label == o.yield_to_label() && (d.position_S - chair.position_S).norm() <= radius)
          return true;
      }
    }
    return false;
  });
}

}  // namespace

Result<ObjectDetectors> ObjectDetectors::Create(const proto::ObjectsOptions& options) {
  ObjectDetectors detectors;
  detectors.options_ = CompleteObjectsOptions(options);
  if (Status s = ValidateObjectsOptions(detectors.options_); !s.ok()) return s;
  for (const auto& o : detectors.options_.height()) {
    Result<HeightSegmentation> d = HeightSegmentation::Create(o);
    if (!d.ok()) return d.status();
    detectors.height_.push_back(std::move(d).value());
  }
  for (const auto& o : detectors.options_.angle()) {
    Result<AngleSegmentation> d = AngleSegmentation::Create(o);
    if (!d.ok()) return d.status();
    detectors.angle_.push_back(std::move(d).value());
  }
  for (const auto& o : detectors.options_.depth()) {
    Result<DepthSegmentation> d = DepthSegmentation::Create(o);
    if (!d.ok()) return d.status();
    detectors.depth_.push_back(std::move(d).value());
  }
  return detectors;
}

std::vector<Detection> ObjectDetectors::RunOne(size_t index, const LevelCloud& cloud,
                                               const DetectionContext& context) const {
  if (index < height_.size()) return height_[index].Detect(cloud, context);
  index -= height_.size();
  if (index < angle_.size()) return angle_[index].Detect(cloud, context);
  index -= angle_.size();
  return depth_[index].Detect(cloud);
}

std::vector<Detection> ObjectDetectors::Detect(const LevelCloud& cloud,
                                               const DetectionContext& context) const {
  const size_t count = DetectorCount();
  std::vector<std::vector<Detection>> found(count);
  if (options_.parallel() && count > 1) {
    ParallelFor(cv::Range(0, static_cast<int>(count)), [&](const cv::Range& range) {
      for (int i = range.start; i < range.end; ++i) found[i] = RunOne(i, cloud, context);
    });
  } else {
    for (size_t i = 0; i < count; ++i) found[i] = RunOne(i, cloud, context);
  }
  for (size_t i = 0; i < angle_.size(); ++i) {
    YieldToOthers(angle_[i].options(), found, &found[height_.size() + i]);
  }
  std::vector<Detection> all;
  for (std::vector<Detection>& f : found) {
    all.insert(all.end(), std::make_move_iterator(f.begin()), std::make_move_iterator(f.end()));
  }
  return all;
}

}  // namespace paintbrush::objects
