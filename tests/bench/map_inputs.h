// What the map suites of paintbrush-bench and paintbrush-eval share: the map options a run asks
// for, the frames of a 7-Scenes folder (all decoded before anything is timed), and how many passes
// over a short sequence give enough samples. Header only (see suite.h).
#pragma once

#include <algorithm>
#include <cstdint>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "client/datasets/seven_scenes.h"
#include "common/rgbd_frame.h"
#include "server/map/tsdf_map.h"
#include "tests/bench/suite.h"

namespace paintbrush::bench {

// Default map options (4 cm voxels) with the requested worker threads. INVALID_ARGUMENT naming the
// field when the map refuses them.
inline Result<map::TsdfMapOptions> MapOptionsFor(const SuiteOptions& suite_options) {
  map::TsdfMapOptions options;
  options.num_threads = suite_options.threads;
  if (Status s = options.Validate(); !s.ok()) return s;
  return options;
}

// Worker threads the map will use for `num_threads` (0 = all cores), as TsdfMap counts them.
inline int EffectiveThreads(int num_threads) {
  return num_threads > 0 ? num_threads
                         : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
}

// Every frame of the 7-Scenes folder `dir`, decoded and validated (ValidateFrame). NOT_FOUND naming
// the folder or file looked for; UNPARSABLE_PAYLOAD for a file that is there but unusable (so that
// INVALID_ARGUMENT stays a usage error, see Suite::run).
inline Result<std::vector<RgbdFrame>> LoadSevenScenesFrames(const std::string& dir) {
  Result<std::unique_ptr<client::datasets::SevenScenesReader>> source =
      client::datasets::SevenScenesReader::Open(dir);
  if (!source.ok()) {
    const Status& s = source.status();
    return Status(s.code() == StatusCode::kNotFound ? s.code() : StatusCode::kUnparsablePayload,
                  s.message());
  }
  std::vector<RgbdFrame> frames;
  frames.reserve((*source)->size());
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = (*source)->Next();
    if (!frame.ok()) {
      const Status& s = frame.status();
      return Status(s.code() == StatusCode::kNotFound ? s.code() : StatusCode::kUnparsablePayload,
                    s.message());
    }
    if (Status s = ValidateFrame(*frame); !s.ok()) {
      return Status(StatusCode::kUnparsablePayload,
                    dir + " frame " + std::to_string(frame->frame_index) + ": " + s.message());
    }
    frames.push_back(std::move(frame).value());
  }
  return frames;
}

// Passes over a sequence of `frames` frames: `repeat` when given, else enough for `min_samples`.
inline int PassesFor(int repeat, size_t frames, size_t min_samples) {
  if (repeat > 0) return repeat;
  if (frames == 0) return 1;
  return static_cast<int>(std::max<size_t>(1, (min_samples + frames - 1) / frames));
}

// Map memory per observed voxel (0 for an empty map).
inline double BytesPerVoxel(const map::MapStats& stats) {
  return stats.active_voxels == 0
             ? 0.0
             : static_cast<double>(stats.memory_bytes) / static_cast<double>(stats.active_voxels);
}

}  // namespace paintbrush::bench
