#include "client/sources/sim_dataset_source.h"

#include <algorithm>

namespace paintbrush::client::sim {

Result<std::unique_ptr<SimDatasetSource>> SimDatasetSource::Open(const std::string& dir,
                                                                 uint64_t max_frames) {
  Result<std::unique_ptr<SimDatasetReader>> reader = SimDatasetReader::Open(dir);
  if (!reader.ok()) return reader.status();
  auto source = std::unique_ptr<SimDatasetSource>(new SimDatasetSource());
  source->dir_ = dir;
  source->reader_ = std::move(reader).value();
  source->limit_ = source->reader_->size();
  if (max_frames > 0) source->limit_ = std::min<uint64_t>(source->limit_, max_frames);
  return source;
}

std::string SimDatasetSource::Describe() const {
  return "sim_dataset " + dir_ + " (" + reader_->manifest().world() +
         " seed=" + std::to_string(reader_->manifest().seed()) + ", " + std::to_string(limit_) +
         " frames)";
}

Result<RgbdFrame> SimDatasetSource::Next() {
  if (!HasNext()) return Status(StatusCode::kNotFound, Describe() + ": no frames left");
  Result<SimFrame> sim = reader_->Frame(next_);
  if (!sim.ok()) return sim.status();
  ++next_;
  RgbdFrame frame;
  frame.frame_index = sim->index;
  frame.stamp_ns = sim->stamp_ns;
  frame.camera = sim->camera;
  frame.T_W_C = sim->T_W_C;
  frame.depth_m = sim->depth_m;
  frame.colour_bgr = sim->left_bgr;
  return frame;
}

}  // namespace paintbrush::client::sim
