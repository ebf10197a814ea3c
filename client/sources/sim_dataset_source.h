// A paintbrush-sim rig dataset (client/datasets/sim_dataset.h) as an RGB-D frame source: the left
// colour image and ground-truth depth with the left camera's pose.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "client/datasets/sim_dataset.h"
#include "client/sources/frame_source.h"

namespace paintbrush::client::sim {

// A dataset folder as a frame source: left colour and GT depth with the left camera's pose.
// NOT thread safe (FrameSource).
class SimDatasetSource : public FrameSource {
 public:
  // `max_frames` 0: all.
  static Result<std::unique_ptr<SimDatasetSource>> Open(const std::string& dir,
                                                        uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return reader_->camera(); }
  bool HasNext() const override { return next_ < limit_; }
  Result<RgbdFrame> Next() override;

 private:
  std::string dir_;
  std::unique_ptr<SimDatasetReader> reader_;
  uint64_t limit_ = 0, next_ = 0;
};

}  // namespace paintbrush::client::sim
