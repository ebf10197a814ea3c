// Angle segmentation (chairs): layers at the reference vertical angles θl (legs) and θm (back)
// within ±Vt, clustered and filtered by width; a back centroid with leg centroids near it, at the
// reference distance D (or at any distance with a dynamic D), is a chair unless the θh layer has
// returns over it (then the object is taller than a chair: on a known chair, someone sits).
#pragma once

#include <vector>

#include "common/objects/detection.h"
#include "common/objects/level_cloud.h"
#include "common/objects/traversable_map.h"
#include "common/status.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::objects {

// Immutable after Create: Detect is const and thread safe.
class AngleSegmentation {
 public:
  // INVALID_ARGUMENT naming the field for out-of-range options; unset fields take the defaults.
  static Result<AngleSegmentation> Create(const proto::AngleSegmentationOptions& options);

  // Chairs, and (with top_layer_hit set) the candidates that fail only the height check.
  // With a traversable map in `context`, chairs whose centre or back lies where nothing can stand
  // are dropped.
  std::vector<Detection> Detect(const LevelCloud& cloud,
                                const DetectionContext& context = {}) const;
  const proto::AngleSegmentationOptions& options() const { return options_; }

 private:
  AngleSegmentation() = default;
  // Whether `p` lies on the layer of reference angle `angle_deg`.
  bool OnLayer(const CloudPoint& p, double angle_deg) const;

  proto::AngleSegmentationOptions options_;
};

}  // namespace paintbrush::objects
