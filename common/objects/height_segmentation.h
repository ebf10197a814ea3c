// Height segmentation (people): two height-range clouds, a lower section (legs) and a higher
// section (trunk), each reduced to one layer (nearest point per horizontal step Hr), clustered
// by XY gap Dmax and filtered by width; a trunk centroid with a pair of leg centroids near it is
// a person. With a traversable map, people where nobody can stand are dropped.
#pragma once

#include <vector>

#include "common/objects/detection.h"
#include "common/objects/level_cloud.h"
#include "common/objects/traversable_map.h"
#include "common/status.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::objects {

// Immutable after Create: Detect is const and thread safe.
class HeightSegmentation {
 public:
  // INVALID_ARGUMENT naming the field for out-of-range options; unset fields take the defaults.
  static Result<HeightSegmentation> Create(const proto::HeightSegmentationOptions& options);

  std::vector<Detection> Detect(const LevelCloud& cloud,
                                const DetectionContext& context = {}) const;
  const proto::HeightSegmentationOptions& options() const { return options_; }

 private:
  HeightSegmentation() = default;

  proto::HeightSegmentationOptions options_;
};

}  // namespace paintbrush::objects
