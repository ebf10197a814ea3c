// Depth segmentation (doors, cabinets): the heights between a reference bottom and top merged
// into one layer (nearest point per horizontal step Hr), clustered by XY gap Dmax; a gap of
// OWmin..OWmax from the last point of one cluster to the first of the next is an object at the
// gap's midpoint. Clusters seen through the gap (behind the line joining its two ends, as the
// room beyond an open door) do not interrupt it. A gap seen edge on (its line close to the line
// of sight) is no doorway.
#pragma once

#include <vector>

#include "common/objects/detection.h"
#include "common/objects/level_cloud.h"
#include "common/status.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::objects {

// Immutable after Create: Detect is const and thread safe.
class DepthSegmentation {
 public:
  // INVALID_ARGUMENT naming the field for out-of-range options; unset fields take the defaults.
  static Result<DepthSegmentation> Create(const proto::DepthSegmentationOptions& options);

  std::vector<Detection> Detect(const LevelCloud& cloud) const;
  const proto::DepthSegmentationOptions& options() const { return options_; }

 private:
  DepthSegmentation() = default;

  proto::DepthSegmentationOptions options_;
};

}  // namespace paintbrush::objects
