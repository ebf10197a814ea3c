// Options of the structural object detectors: built-in defaults (the paper's Table 2, as in
// deploy/objects.pbtxt), completion of partly given entries, loading and checks.
#pragma once

#include <string>

#include "common/status.h"
#include "proto/objects_options.pb.h"

namespace paintbrush::objects {

proto::HeightSegmentationOptions DefaultHeightSegmentationOptions();
proto::AngleSegmentationOptions DefaultAngleSegmentationOptions();
proto::DepthSegmentationOptions DefaultDepthSegmentationOptions();
// One configuration of each detector with its defaults; parallel on.
proto::ObjectsOptions DefaultObjectsOptions();

// `options` with every field it leaves unset taken from the defaults; an empty detector list
// gets the one default configuration. A list given replaces the default one.
proto::ObjectsOptions CompleteObjectsOptions(const proto::ObjectsOptions& options);

// Reads `path` (proto text, unknown fields rejected) and completes it as above. NOT_FOUND for a
// missing file, INVALID_ARGUMENT for bad text or values (naming the field).
Result<proto::ObjectsOptions> LoadObjectsOptions(const std::string& path);

// INVALID_ARGUMENT naming the entry and field for a value out of range; expects completed
// options.
Status ValidateObjectsOptions(const proto::ObjectsOptions& options);

}  // namespace paintbrush::objects
