// The street simulation (client/sim/street_simulator.h) as a frame source: the rig's frames with
// their exact poses, rate_hz frames per second of walk time. A frame carries the rectified stereo
// pair, the IR pair with the laser dot and the class the beam hits (unless the consumer reads no
// pairs), and depth either exact (ground truth, 0 = sky) or computed as the glasses do:
// support-point stereo (client/stereo/) on the pair, z = b·f / d, low-confidence pixels left out.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "client/sim/street_simulator.h"
#include "client/sources/source_registry.h"
#include "client/stereo/support_stereo.h"

namespace paintbrush::client::sources {

// NOT thread safe (FrameSource); simulator() is immutable and thread safe.
class StreetSource : public FrameSource {
 public:
  enum class Depth { kTruth, kStereo };
  struct Options {
    sim::StreetSimOptions sim;
    Depth depth = Depth::kTruth;
    // Render the right camera and the IR pair too; false: only the left colour and depth.
    bool stereo_pairs = true;
    uint64_t first_frame = 0;
    uint64_t max_frames = 0;  // 0: endless
  };
  // INVALID_ARGUMENT for invalid options.
  static Result<std::unique_ptr<StreetSource>> Create(const Options& options);

  std::string Describe() const override;
  PinholeCamera camera() const override { return simulator_->rig().camera(); }
  double baseline_m() const override { return simulator_->options().rig.baseline_m; }
  bool HasNext() const override {
    return options_.max_frames == 0 || next_ < options_.first_frame + options_.max_frames;
  }
  Result<Frame> Next() override;

  const sim::StreetSimulator& simulator() const { return *simulator_; }

 private:
  StreetSource(const Options& options, std::unique_ptr<sim::StreetSimulator> simulator,
               std::optional<stereo::SupportStereo> stereo)
      : options_(options),
        simulator_(std::move(simulator)),
        stereo_(std::move(stereo)),
        next_(options.first_frame) {}
  // Everything the rig sees in frame i, with the exact depth.
  Frame RigFrame(uint64_t i) const;
  // Replaces the frame's depth with the glasses' stereo depth on its pair.
  Status ComputeStereoDepth(Frame* frame) const;

  const Options options_;
  const std::unique_ptr<sim::StreetSimulator> simulator_;
  const std::optional<stereo::SupportStereo> stereo_;  // set for Depth::kStereo
  uint64_t next_;
};

// The street simulation's options from a source's (size, focal length, seed; 0 keeps defaults).
Result<sim::StreetSimOptions> StreetSimOptionsFrom(const proto::SourceOptions& options);

// The "street" kind: StreetSimOptionsFrom the options, depth "truth" (or empty) or "stereo".
Result<std::unique_ptr<FrameSource>> CreateStreetSource(const SourceRequest& request);

}  // namespace paintbrush::client::sources
