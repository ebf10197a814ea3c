// The configured structural object detectors (any number of height, angle and depth
// segmentations, each with its own options and class label) run together on one cloud, side by
// side on OpenCV's thread pool. The library both a robot client and the server link.
#pragma once

#include <vector>

#include "common/objects/angle_segmentation.h"
#include "common/objects/depth_segmentation.h"
#include "common/objects/detection.h"
#include "common/objects/height_segmentation.h"
#include "common/objects/level_cloud.h"
#include "common/objects/traversable_map.h"
#include "common/status.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::objects {

// Immutable after Create: Detect is const and thread safe.
class ObjectDetectors {
 public:
  // The detectors of `options`, completed with the defaults (an empty list gets the default
  // configuration); INVALID_ARGUMENT naming the entry and field for bad values.
  static Result<ObjectDetectors> Create(const proto::ObjectsOptions& options);

  // Every detector's findings, in the order height, angle, depth and, within each, the
  // configurations' order.
  // `context`: the sensor's pose and traversable map, for the detectors that use them.
  std::vector<Detection> Detect(const LevelCloud& cloud,
                                const DetectionContext& context = {}) const;
  const proto::ObjectsOptions& options() const { return options_; }

 private:
  ObjectDetectors() = default;
  std::vector<Detection> RunOne(size_t index, const LevelCloud& cloud,
                                const DetectionContext& context) const;
  size_t DetectorCount() const { return height_.size() + angle_.size() + depth_.size(); }

  proto::ObjectsOptions options_;
  std::vector<HeightSegmentation> height_;
  std::vector<AngleSegmentation> angle_;
  std::vector<DepthSegmentation> depth_;
};

}  // namespace paintbrush::objects
