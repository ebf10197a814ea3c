// A paintbrush-sim rig dataset (client/datasets/sim_dataset.h) as a frame source, replayed
// bit-exactly: the stereo and IR pairs, the ground-truth depth (whole millimetres) and pose of the
// left camera, and the class the laser beam hits.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include "client/datasets/sim_dataset.h"
#include "client/sources/source_registry.h"

namespace paintbrush::client::sources {

// Frames first_frame, first_frame + 1, ... of the dataset. NOT thread safe (FrameSource).
class SimDatasetSource : public FrameSource {
 public:
  // `max_frames` 0: to the end. Errors as SimDatasetReader::Open.
  static Result<std::unique_ptr<SimDatasetSource>> Open(const std::string& dir,
                                                        uint64_t first_frame, uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return reader_->camera(); }
  double baseline_m() const override { return reader_->manifest().baseline_m(); }
  bool HasNext() const override { return next_ < limit_; }
  Result<Frame> Next() override;

 private:
  SimDatasetSource(std::unique_ptr<sim::SimDatasetReader> reader, std::string dir,
                   uint64_t first_frame, uint64_t max_frames);

  const std::unique_ptr<sim::SimDatasetReader> reader_;
  const std::string dir_;
  std::map<uint32_t, std::string> class_names_;  // by class id, from the manifest
  uint64_t next_ = 0, limit_ = 0;
};

// The "sim_dataset" kind: dataset_dir names a paintbrush-sim folder.
Result<std::unique_ptr<FrameSource>> CreateSimDatasetSource(const SourceRequest& request);

}  // namespace paintbrush::client::sources
