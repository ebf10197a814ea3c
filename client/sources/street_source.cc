#include "client/sources/street_source.h"

#include <algorithm>

#include "client/stereo/disparity_depth.h"

namespace paintbrush::client::sim {

namespace {
// Stereo depth is kept where the matcher is at least this confident.
constexpr float kMinStereoConfidence = 0.2f;
}  // namespace

Result<std::unique_ptr<StreetSource>> StreetSource::Create(const StreetSimOptions& options,
                                                           uint64_t max_frames, Depth depth) {
  Result<std::unique_ptr<StreetSimulator>> simulator = StreetSimulator::Create(options);
  if (!simulator.ok()) return simulator.status();
  std::optional<stereo::SupportStereo> matcher;
  if (depth == Depth::kStereo) {
    // Disparities up to 127 px: depth from f·b / 127 (0.87 m at f = 500, b = 0.22) outwards.
    stereo::SupportStereoOptions stereo_options;
    stereo_options.disp_max = std::min(127, options.rig.width / 2);
    Result<stereo::SupportStereo> created = stereo::SupportStereo::Create(stereo_options);
    if (!created.ok()) return created.status();
    matcher = std::move(created).value();
  }
  return std::unique_ptr<StreetSource>(
      new StreetSource(std::move(simulator).value(), max_frames, std::move(matcher)));
}

std::string StreetSource::Describe() const {
  const StreetSimOptions& o = simulator_->options();
  std::string text = "street seed=" + std::to_string(o.seed) + " " + std::to_string(o.rig.width) +
                     "x" + std::to_string(o.rig.height) + " f=" + std::to_string(o.rig.focal_px);
  text += stereo_ ? " depth=stereo" : " depth=truth";
  text += max_frames_ == 0 ? " endless" : " frames=" + std::to_string(max_frames_);
  return text;
}

Result<RgbdFrame> StreetSource::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound,
                  Describe() + ": no frames left after " + std::to_string(next_index_));
  }
  const uint64_t i = next_index_++;
  if (!stereo_) return simulator_->LeftRgbd(i);
  const SimFrame pair = simulator_->Frame(i);
  Result<stereo::StereoResult> disparity = stereo_->Compute(pair.left_bgr, pair.right_bgr);
  if (!disparity.ok()) return disparity.status();
  stereo::DisparityDepthOptions depth_options;
  depth_options.min_confidence = kMinStereoConfidence;
  Result<stereo::DepthImage> depth = stereo::DepthFromDisparity(
      disparity->disparity, disparity->confidence, pair.camera.fx, pair.baseline_m, depth_options);
  if (!depth.ok()) return depth.status();
  return stereo::StereoDepthFrame(*depth, pair.left_bgr, pair.camera, pair.T_W_C, pair.index,
                                  pair.stamp_ns);
}

}  // namespace paintbrush::client::sim
