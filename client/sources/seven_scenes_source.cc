#include "client/sources/seven_scenes_source.h"

#include "common/options.h"

namespace paintbrush::client::sources {

Result<std::unique_ptr<SevenScenesSource>> SevenScenesSource::Open(const std::string& dir,
                                                                   uint64_t first_frame,
                                                                   uint64_t max_frames) {
  // The reader lists (and checks) only the frames the source will give.
  Result<std::unique_ptr<datasets::SevenScenesReader>> reader =
      datasets::SevenScenesReader::Open(dir, max_frames == 0 ? 0 : first_frame + max_frames);
  if (!reader.ok()) return reader.status();
  return std::unique_ptr<SevenScenesSource>(
      new SevenScenesSource(std::move(reader).value(), first_frame));
}

std::string SevenScenesSource::Describe() const {
  std::string text = "7scenes " + reader_->dir();
  if (first_ != 0) text += " from frame " + std::to_string(first_);
  return text + " (" + std::to_string(reader_->size()) + " frames)";
}

Result<Frame> SevenScenesSource::Next() {
  if (!HasNext()) return Status(StatusCode::kNotFound, Describe() + ": no frames left");
  Result<RgbdFrame> frame = reader_->Frame(next_++);
  if (!frame.ok()) return frame.status();
  return FromRgbdFrame(*frame);
}

Result<std::unique_ptr<FrameSource>> CreateSevenScenesSource(const SourceRequest& request) {
  const std::string& dir = request.options.dataset_dir();
  Result<std::unique_ptr<SevenScenesSource>> source =
      SevenScenesSource::Open(DataPath(dir.empty() ? "rgbd/7scenes-chess-50" : dir),
                              request.first_frame, request.max_frames);
  if (!source.ok()) return source.status();
  return std::unique_ptr<FrameSource>(std::move(source).value());
}

}  // namespace paintbrush::client::sources
