// Simulated rig datasets on disk: a folder of PNG images (left, right, IR left/right, depth in
// 16-bit millimetres, class ids, hard-case mask) and manifest.pbtxt (proto/sim_dataset.proto)
// with poses, laser ground truth, classes and objects. Written by paintbrush-sim, replayed by
// SimDatasetReader (and client/sources/sim_dataset_source.h) bit-exactly: every 8-bit image and
// every number comes back identical, and depth comes back as QuantiseDepthMm of what was written.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "client/sim/stereo_rig.h"
#include "client/sim/world.h"
#include "proto/sim_dataset.pb.h"

namespace paintbrush::client::sim {

// Depth as stored: QuantiseDepth (common/frame_codec.h) to whole millimetres (values beyond
// 65.535 m and the sky become 0), back in metres by cv::Mat::convertTo with scale 0.001, as the
// reader does.
cv::Mat QuantiseDepthMm(const cv::Mat& depth_m);

// Writes frames into `dir` one at a time, then the manifest. NOT thread safe.
class SimDatasetWriter {
 public:
  // Creates `dir` (and parents). INVALID_ARGUMENT if it cannot be created or is not empty.
  static Result<std::unique_ptr<SimDatasetWriter>> Open(const std::string& dir,
                                                        const std::string& world_name,
                                                        uint32_t seed, const World& world,
                                                        const PinholeCamera& camera,
                                                        double baseline_m, double rate_hz);
  // Writes the frame's images; INTERNAL if a file cannot be written.
  Status Add(const SimFrame& frame);
  // Writes manifest.pbtxt atomically (temporary file + rename).
  Status Finish();

 private:
  SimDatasetWriter() = default;
  std::string dir_;
  proto::SimDatasetManifest manifest_;
};

// A dataset folder read back. Immutable after Open: thread safe.
class SimDatasetReader {
 public:
  // NOT_FOUND when the folder or manifest is missing; INVALID_ARGUMENT for a manifest that does
  // not parse or is inconsistent (bad camera or pose, missing file names).
  static Result<std::unique_ptr<SimDatasetReader>> Open(const std::string& dir);

  size_t size() const { return manifest_.frames_size(); }
  const proto::SimDatasetManifest& manifest() const { return manifest_; }
  PinholeCamera camera() const { return camera_; }
  // Frame i with its images loaded (right_depth_m and surface_id stay empty). NOT_FOUND or
  // INVALID_ARGUMENT for a missing or corrupt image.
  Result<SimFrame> Frame(size_t i) const;

 private:
  SimDatasetReader() = default;
  std::string dir_;
  proto::SimDatasetManifest manifest_;
  PinholeCamera camera_;
};

}  // namespace paintbrush::client::sim
