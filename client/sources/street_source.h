// The street simulation as a frame source for paintbrush-client: the left camera's colour with
// its exact pose, rate_hz frames per second of walk time, and depth either exact (ground truth,
// 0 = sky) or computed as the glasses do: support-point stereo (client/stereo/) on the rig's
// rectified pair, z = b·f / d, low-confidence pixels left out.
#pragma once

#include <optional>

#include <memory>
#include <string>

#include "client/sim/street_simulator.h"
#include "client/sources/frame_source.h"
#include "client/stereo/support_stereo.h"

namespace paintbrush::client::sim {

// NOT thread safe (FrameSource); simulator() is immutable and thread safe.
class StreetSource : public FrameSource {
 public:
  enum class Depth { kTruth, kStereo };
  // `max_frames` 0 means endless. INVALID_ARGUMENT for invalid options.
  static Result<std::unique_ptr<StreetSource>> Create(const StreetSimOptions& options,
                                                      uint64_t max_frames,
                                                      Depth depth = Depth::kTruth);

  std::string Describe() const override;
  PinholeCamera camera() const override { return simulator_->rig().camera(); }
  bool HasNext() const override { return max_frames_ == 0 || next_index_ < max_frames_; }
  Result<RgbdFrame> Next() override;
  // The next Next() gives frame `index` (frames are independent of each other).
  void Seek(uint64_t index) { next_index_ = index; }

  const StreetSimulator& simulator() const { return *simulator_; }

 private:
  StreetSource(std::unique_ptr<StreetSimulator> simulator, uint64_t max_frames,
               std::optional<stereo::SupportStereo> stereo)
      : simulator_(std::move(simulator)), max_frames_(max_frames), stereo_(std::move(stereo)) {}

  const std::unique_ptr<StreetSimulator> simulator_;
  const uint64_t max_frames_;
  const std::optional<stereo::SupportStereo> stereo_;  // set for Depth::kStereo
  uint64_t next_index_ = 0;
};

}  // namespace paintbrush::client::sim
