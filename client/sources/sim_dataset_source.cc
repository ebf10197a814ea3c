#include "client/sources/sim_dataset_source.h"

#include <algorithm>

namespace paintbrush::client::sources {

Result<std::unique_ptr<SimDatasetSource>> SimDatasetSource::Open(const std::string& dir,
                                                                 uint64_t first_frame,
                                                                 uint64_t max_frames) {
  Result<std::unique_ptr<sim::SimDatasetReader>> reader = sim::SimDatasetReader::Open(dir);
  if (!reader.ok()) return reader.status();
  return std::unique_ptr<SimDatasetSource>(
      new SimDatasetSource(std::move(reader).value(), dir, first_frame, max_frames));
}

SimDatasetSource::SimDatasetSource(std::unique_ptr<sim::SimDatasetReader> reader, std::string dir,
                                   uint64_t first_frame, uint64_t max_frames)
    : reader_(std::move(reader)), dir_(std::move(dir)) {
  next_ = std::min<uint64_t>(first_frame, reader_->size());
  limit_ =
      max_frames == 0 ? reader_->size() : std::min<uint64_t>(next_ + max_frames, reader_->size());
  for (const proto::SimClass& c : reader_->manifest().classes()) class_names_[c.id()] = c.name();
}

std::string SimDatasetSource::Describe() const {
  return "sim_dataset " + dir_ + " (" + reader_->manifest().world() +
         " seed=" + std::to_string(reader_->manifest().seed()) + ", " + std::to_string(limit_) +
         " frames)";
}

Result<Frame> SimDatasetSource::Next() {
  if (!HasNext()) return Status(StatusCode::kNotFound, Describe() + ": no frames left");
  Result<sim::SimFrame> sim = reader_->Frame(next_);
  if (!sim.ok()) return sim.status();
  ++next_;
  return FromSimFrame(*sim, [this](uint32_t class_id) {
    const auto name = class_names_.find(class_id);
    return name != class_names_.end() ? name->second : std::string();
  });
}

Result<std::unique_ptr<FrameSource>> CreateSimDatasetSource(const SourceRequest& request) {
  if (request.options.dataset_dir().empty()) {
    return Status(StatusCode::kInvalidArgument,
                  "sim_dataset source: dataset_dir must name a paintbrush-sim folder");
  }
  Result<std::unique_ptr<SimDatasetSource>> source = SimDatasetSource::Open(
      request.options.dataset_dir(), request.first_frame, request.max_frames);
  if (!source.ok()) return source.status();
  return std::unique_ptr<FrameSource>(std::move(source).value());
}

}  // namespace paintbrush::client::sources
