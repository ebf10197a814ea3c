#include "client/sources/frame_source.h"

#include "client/datasets/sim_dataset.h"
#include "client/sources/room_source.h"
#include "client/sources/seven_scenes_source.h"
#include "client/sources/sim_dataset_source.h"
#include "client/sources/street_source.h"
#include "common/options.h"

namespace paintbrush::client {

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

Result<std::unique_ptr<FrameSource>> CreateFrameSource(const proto::SourceOptions& options) {
  if (options.max_frames() < 0) {
    return Status(StatusCode::kInvalidArgument, "source max_frames must be ≥ 0 (0: all), got " +
                                                    std::to_string(options.max_frames()));
  }
  const auto max_frames = static_cast<uint64_t>(options.max_frames());
  const std::string kind = options.kind().empty() ? "room" : options.kind();

  if (kind == "room") {
    if (options.width() < 0 || options.height() < 0 || options.focal_px() < 0) {
      return Status(StatusCode::kInvalidArgument,
                    "room source: width, height and focal_px must be positive (0: default)");
    }
    const PinholeCamera camera = RoomCamera(options.width() == 0 ? 640 : options.width(),
                                            options.height() == 0 ? 480 : options.height(),
                                            options.focal_px() == 0 ? 525.0 : options.focal_px());
    if (Status s = ValidateCamera(camera); !s.ok()) {
      return Status(StatusCode::kInvalidArgument, "room source: " + s.message());
    }
    const uint32_t seed = options.seed() == 0 ? 1 : options.seed();
    return std::unique_ptr<FrameSource>(std::make_unique<RoomSource>(camera, seed, max_frames));
  }

  if (kind == "7scenes") {
    const std::string dir =
        DataPath(options.dataset_dir().empty() ? "rgbd/7scenes-chess-50" : options.dataset_dir());
    Result<std::unique_ptr<SevenScenesSource>> source = SevenScenesSource::Open(dir, max_frames);
    if (!source.ok()) return source.status();
    return std::unique_ptr<FrameSource>(std::move(source).value());
  }

  if (kind == "street") {
    Result<sim::StreetSimOptions> street = StreetSimOptionsFrom(options);
    if (!street.ok()) return street.status();
    sim::StreetSource::Depth depth = sim::StreetSource::Depth::kTruth;
    if (options.depth() == "stereo") {
      depth = sim::StreetSource::Depth::kStereo;
    } else if (!options.depth().empty() && options.depth() != "truth") {
      return Status(StatusCode::kInvalidArgument, "street source: unknown depth \"" +
                                                      options.depth() +
                                                      "\" (expected \"truth\" or \"stereo\")");
    }
    Result<std::unique_ptr<sim::StreetSource>> source =
        sim::StreetSource::Create(*street, max_frames, depth);
    if (!source.ok()) return source.status();
    return std::unique_ptr<FrameSource>(std::move(source).value());
  }

  if (kind == "sim_dataset") {
    if (options.dataset_dir().empty()) {
      return Status(StatusCode::kInvalidArgument,
                    "sim_dataset source: dataset_dir must name a paintbrush-sim folder");
    }
    Result<std::unique_ptr<sim::SimDatasetSource>> source =
        sim::SimDatasetSource::Open(options.dataset_dir(), max_frames);
    if (!source.ok()) return source.status();
    return std::unique_ptr<FrameSource>(std::move(source).value());
  }

  return Status(StatusCode::kInvalidArgument,
                "unknown source kind \"" + kind +
                    "\" (expected \"room\", \"7scenes\", \"street\" or \"sim_dataset\")");
}

}  // namespace paintbrush::client
