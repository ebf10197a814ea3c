#include "client/sources/street_source.h"

#include <algorithm>

#include "client/stereo/disparity_depth.h"

namespace paintbrush::client::sources {
namespace {

// Stereo depth is kept where the matcher is at least this confident.
constexpr float kMinStereoConfidence = 0.2f;

}  // namespace

Result<std::unique_ptr<StreetSource>> StreetSource::Create(const Options& options) {
  Result<std::unique_ptr<sim::StreetSimulator>> simulator =
      sim::StreetSimulator::Create(options.sim);
  if (!simulator.ok()) return simulator.status();
  std::optional<stereo::SupportStereo> matcher;
  if (options.depth == Depth::kStereo) {
    // Disparities up to 127 px: depth from f·b / 127 (0.87 m at f = 500, b = 0.22) outwards.
    stereo::SupportStereoOptions stereo_options;
    stereo_options.disp_max = std::min(127, options.sim.rig.width / 2);
    Result<stereo::SupportStereo> created = stereo::SupportStereo::Create(stereo_options);
    if (!created.ok()) return created.status();
    matcher = std::move(created).value();
  }
  return std::unique_ptr<StreetSource>(
      new StreetSource(options, std::move(simulator).value(), std::move(matcher)));
}

std::string StreetSource::Describe() const {
  const sim::StreetSimOptions& o = simulator_->options();
  std::string text = "street seed=" + std::to_string(o.seed) + " " + std::to_string(o.rig.width) +
                     "x" + std::to_string(o.rig.height) + " f=" + std::to_string(o.rig.focal_px);
  text += stereo_ ? " depth=stereo" : " depth=truth";
  if (options_.first_frame != 0) text += " from frame " + std::to_string(options_.first_frame);
  text += options_.max_frames == 0 ? " endless" : " frames=" + std::to_string(options_.max_frames);
  return text;
}

Frame StreetSource::RigFrame(uint64_t i) const {
  return FromSimFrame(simulator_->Frame(i), [this](uint32_t class_id) {
    return simulator_->world().ClassName(class_id);
  });
}

Status StreetSource::ComputeStereoDepth(Frame* frame) const {
  Result<stereo::StereoResult> disparity = stereo_->Compute(frame->colour_bgr, frame->right_bgr);
  if (!disparity.ok()) return disparity.status();
  stereo::DisparityDepthOptions depth_options;
  depth_options.min_confidence = kMinStereoConfidence;
  Result<stereo::DepthImage> depth =
      stereo::DepthFromDisparity(disparity->disparity, disparity->confidence, frame->camera.fx,
                                 frame->baseline_m, depth_options);
  if (!depth.ok()) return depth.status();
  Result<RgbdFrame> checked = stereo::StereoDepthFrame(
      *depth, frame->colour_bgr, frame->camera, *frame->T_W_C_truth, frame->index, frame->stamp_ns);
  if (!checked.ok()) return checked.status();
  frame->depth_m = checked->depth_m;
  return Status::Ok();
}

Result<Frame> StreetSource::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound,
                  Describe() + ": no frames left after " + std::to_string(next_));
  }
  const uint64_t i = next_++;
  // Colour and exact depth alone are one render of the left camera instead of the whole rig.
  if (!options_.stereo_pairs && !stereo_) {
    Frame frame = FromRgbdFrame(simulator_->LeftRgbd(i));
    frame.baseline_m = baseline_m();
    return frame;
  }
  Frame frame = RigFrame(i);
  if (stereo_) {
    if (Status s = ComputeStereoDepth(&frame); !s.ok()) return s;
  }
  return frame;
}

Result<sim::StreetSimOptions> StreetSimOptionsFrom(const proto::SourceOptions& options) {
  if (options.width() < 0 || options.height() < 0 || options.focal_px() < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "street source: width, height and focal_px must be positive (0: default)");
  }
  sim::StreetSimOptions street;
  if (options.width() != 0) street.rig.width = options.width();
  if (options.height() != 0) street.rig.height = options.height();
  if (options.focal_px() != 0) street.rig.focal_px = options.focal_px();
  street.seed = options.seed() == 0 ? 1 : options.seed();
  return street;
}

Result<std::unique_ptr<FrameSource>> CreateStreetSource(const SourceRequest& request) {
  const proto::SourceOptions& options = request.options;
  Result<sim::StreetSimOptions> sim = StreetSimOptionsFrom(options);
  if (!sim.ok()) return sim.status();
  StreetSource::Options street;
  street.sim = *sim;
  street.stereo_pairs = request.stereo_pairs;
  street.first_frame = request.first_frame;
  street.max_frames = request.max_frames;
  if (options.depth() == "stereo") {
    street.depth = StreetSource::Depth::kStereo;
  } else if (!options.depth().empty() && options.depth() != "truth") {
    return Status(StatusCode::kInvalidArgument, "street source: unknown depth \"" +
                                                    options.depth() +
                                                    "\" (expected \"truth\" or \"stereo\")");
  }
  Result<std::unique_ptr<StreetSource>> source = StreetSource::Create(street);
  if (!source.ok()) return source.status();
  return std::unique_ptr<FrameSource>(std::move(source).value());
}

}  // namespace paintbrush::client::sources
