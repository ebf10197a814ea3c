#include "client/sim/street_source.h"

namespace paintbrush::client::sim {

Result<std::unique_ptr<StreetSource>> StreetSource::Create(const StreetSimOptions& options,
                                                           uint64_t max_frames) {
  Result<std::unique_ptr<StreetSimulator>> simulator = StreetSimulator::Create(options);
  if (!simulator.ok()) return simulator.status();
  return std::unique_ptr<StreetSource>(new StreetSource(std::move(simulator).value(), max_frames));
}

std::string StreetSource::Describe() const {
  const StreetSimOptions& o = simulator_->options();
  std::string text = "street seed=" + std::to_string(o.seed) + " " + std::to_string(o.rig.width) +
                     "x" + std::to_string(o.rig.height) + " f=" + std::to_string(o.rig.focal_px);
  text += max_frames_ == 0 ? " endless" : " frames=" + std::to_string(max_frames_);
  return text;
}

Result<RgbdFrame> StreetSource::Next() {
  if (!HasNext()) {
    return Status(StatusCode::kNotFound,
                  Describe() + ": no frames left after " + std::to_string(next_index_));
  }
  return simulator_->LeftRgbd(next_index_++);
}

}  // namespace paintbrush::client::sim
