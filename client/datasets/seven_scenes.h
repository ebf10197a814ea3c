// Frames from a folder in the Microsoft 7-Scenes layout (real Kinect v1 recordings):
//   frame-NNNNNN.color.jpg (or .color.png)  colour, BGR after decoding
//   frame-NNNNNN.depth.png                  16-bit depth in millimetres; 0 and 65535 are invalid
//   frame-NNNNNN.pose.txt                   4×4 row-major camera-to-world (T_W_C), metres
//   camera-intrinsics.txt                   3×3 intrinsic matrix (colour and depth registered)
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/rgbd_frame.h"
#include "common/status.h"

namespace paintbrush::client::datasets {

// The frames of one 7-Scenes folder in file-number order. Frame(i) and Next() give frame_index i
// (the position in the sequence) and stamp_ns = i · 10⁹ / 30 (Kinect v1 runs at 30 Hz). Invalid
// depth pixels are 0 in depth_m. Rotations are re-orthonormalised after validation.
// Next() and HasNext() are NOT thread safe; Frame() and the static functions are thread safe.
class SevenScenesReader {
 public:
  static constexpr double kRateHz = 30.0;

  // Lists the frames in `dir` (a path as given; resolve with DataPath first) and reads the
  // intrinsics and the size of the first depth image. NOT_FOUND naming the folder when it is
  // missing or holds no frames, and naming the file when one of a frame's three files is missing;
  // INVALID_ARGUMENT naming the file when the intrinsics cannot be parsed. `max_frames` 0: all.
  static Result<std::unique_ptr<SevenScenesReader>> Open(const std::string& dir,
                                                         uint64_t max_frames = 0);

  // One frame by its file number (frame-000007.* for 7) with frame_index = file_number, without
  // listing the folder. Errors as for Next().
  static Result<RgbdFrame> ReadFrame(const std::string& dir, uint64_t file_number);
  // camera-intrinsics.txt of `dir`, for images of width × height.
  static Result<PinholeCamera> ReadIntrinsics(const std::string& dir, int width, int height);

  // Intrinsics of every frame.
  PinholeCamera camera() const { return camera_; }
  // Frame i of the sequence (i < size()). NOT_FOUND naming a file that disappeared,
  // INVALID_ARGUMENT for a file that cannot be decoded, INVALID_FRAME_SIZE for an image whose size
  // differs from the first one, INVALID_POSE naming a pose file that is not a rigid transform.
  Result<RgbdFrame> Frame(size_t i) const;
  // The frames in order: Next() gives Frame(0), Frame(1), ... and moves on even when one fails.
  bool HasNext() const { return next_ < frames_.size(); }
  Result<RgbdFrame> Next();

  const std::string& dir() const { return dir_; }
  // Frames in the sequence (after max_frames).
  size_t size() const { return frames_.size(); }

 private:
  struct FrameFiles {
    uint64_t number = 0;
    std::string colour, depth, pose;  // full paths
  };
  SevenScenesReader(std::string dir, PinholeCamera camera, std::vector<FrameFiles> frames);
  static Result<RgbdFrame> ReadFrameFiles(const FrameFiles& files, const std::string& dir,
                                          const PinholeCamera* expected_camera);

  const std::string dir_;
  const PinholeCamera camera_;
  const std::vector<FrameFiles> frames_;
  size_t next_ = 0;
};

}  // namespace paintbrush::client::datasets
