// The street simulation as a frame source for paintbrush-client: the left camera's colour and
// ground-truth depth (0 = sky, invalid) with its exact pose, rate_hz frames per second of walk
// time.
#pragma once

#include <memory>
#include <string>

#include "client/frame_source.h"
#include "client/sim/street_simulator.h"

namespace paintbrush::client::sim {

// NOT thread safe (FrameSource); simulator() is immutable and thread safe.
class StreetSource : public FrameSource {
 public:
  // `max_frames` 0 means endless. INVALID_ARGUMENT for invalid options.
  static Result<std::unique_ptr<StreetSource>> Create(const StreetSimOptions& options,
                                                      uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return simulator_->rig().camera(); }
  bool HasNext() const override { return max_frames_ == 0 || next_index_ < max_frames_; }
  Result<RgbdFrame> Next() override;

  const StreetSimulator& simulator() const { return *simulator_; }

 private:
  StreetSource(std::unique_ptr<StreetSimulator> simulator, uint64_t max_frames)
      : simulator_(std::move(simulator)), max_frames_(max_frames) {}

  const std::unique_ptr<StreetSimulator> simulator_;
  const uint64_t max_frames_;
  uint64_t next_index_ = 0;
};

}  // namespace paintbrush::client::sim
