// A 7-Scenes folder (client/datasets/seven_scenes.h) as a frame source: real Kinect v1 colour and
// measured depth with the recorded camera-to-world poses as the truth.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "client/datasets/seven_scenes.h"
#include "client/sources/source_registry.h"

namespace paintbrush::client::sources {

// Frames first_frame, first_frame + 1, ... of the folder. NOT thread safe (FrameSource).
class SevenScenesSource : public FrameSource {
 public:
  // `max_frames` 0: to the end. Errors as SevenScenesReader::Open.
  static Result<std::unique_ptr<SevenScenesSource>> Open(const std::string& dir,
                                                         uint64_t first_frame, uint64_t max_frames);

  std::string Describe() const override;
  PinholeCamera camera() const override { return reader_->camera(); }
  double baseline_m() const override { return 0; }
  bool HasNext() const override { return next_ < reader_->size(); }
  // Errors as SevenScenesReader::Frame; the source moves on to the next frame either way.
  Result<Frame> Next() override;

 private:
  SevenScenesSource(std::unique_ptr<datasets::SevenScenesReader> reader, uint64_t first_frame)
      : reader_(std::move(reader)), first_(first_frame), next_(first_frame) {}

  const std::unique_ptr<datasets::SevenScenesReader> reader_;
  const uint64_t first_;
  uint64_t next_;
};

// The "7scenes" kind: dataset_dir (default rgbd/7scenes-chess-50) resolved with DataPath.
Result<std::unique_ptr<FrameSource>> CreateSevenScenesSource(const SourceRequest& request);

}  // namespace paintbrush::client::sources
