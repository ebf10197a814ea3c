#include "client/sources/source_registry.h"

#include <algorithm>
#include <array>

#include "client/sources/room_source.h"
#include "client/sources/seven_scenes_source.h"
#include "client/sources/sim_dataset_source.h"
#include "client/sources/street_source.h"

namespace paintbrush::client::sources {
namespace {

// The first row is the default kind.
constexpr std::array kKinds = {
    SourceKind{"street",
               "the simulated glasses walking the street world: stereo rig, laser, exact or "
               "stereo depth",
               &CreateStreetSource},
    SourceKind{"room", "the built-in analytic room: RGB-D with exact depth", &CreateRoomSource},
    SourceKind{"7scenes", "a folder in the 7-Scenes layout (dataset_dir): real Kinect v1 RGB-D",
               &CreateSevenScenesSource},
    SourceKind{"sim_dataset",
               "a folder written by paintbrush-sim (dataset_dir), replayed bit-exactly",
               &CreateSimDatasetSource},
};

// Factories are checked by the registry's test instead: GCC cannot constant-evaluate a
// function's address against nullptr under -fsanitize=address.
constexpr bool NamesAreUniqueAndSet() {
  for (size_t i = 0; i < kKinds.size(); ++i) {
    if (kKinds[i].name.empty() || kKinds[i].description.empty()) return false;
    for (size_t j = 0; j < i; ++j) {
      if (kKinds[i].name == kKinds[j].name) return false;
    }
  }
  return true;
}
static_assert(NamesAreUniqueAndSet(), "every source kind has a unique name and a description");

std::string KnownKinds() {
  std::string text;
  for (const SourceKind& kind : kKinds) {
    text += (text.empty() ? "" : ", ") + std::string(kind.name);
  }
  return text;
}

// The row of options.kind (empty: the default kind); INVALID_ARGUMENT naming every known kind.
Result<const SourceKind*> FindKind(const proto::SourceOptions& options) {
  const std::string_view name = options.kind().empty() ? kKinds.front().name : options.kind();
  const auto kind = std::find_if(kKinds.begin(), kKinds.end(),
                                 [&](const SourceKind& k) { return k.name == name; });
  if (kind == kKinds.end()) {
    return Status(StatusCode::kInvalidArgument, "unknown source kind \"" + std::string(name) +
                                                    "\" (known kinds: " + KnownKinds() + ")");
  }
  return &*kind;
}

// The frame range of the options; INVALID_ARGUMENT for a negative one.
Result<SourceRequest> RequestFor(const proto::SourceOptions& options, bool stereo_pairs) {
  if (options.max_frames() < 0) {
    return Status(StatusCode::kInvalidArgument, "source max_frames must be ≥ 0 (0: all), got " +
                                                    std::to_string(options.max_frames()));
  }
  if (options.first_frame() < 0) {
    return Status(StatusCode::kInvalidArgument,
                  "source first_frame must be ≥ 0, got " + std::to_string(options.first_frame()));
  }
  SourceRequest request;
  request.options = options;
  request.first_frame = static_cast<uint64_t>(options.first_frame());
  request.max_frames = static_cast<uint64_t>(options.max_frames());
  request.stereo_pairs = stereo_pairs;
  return request;
}

}  // namespace

std::span<const SourceKind> SourceKinds() { return kKinds; }

std::string_view DefaultSourceKind() { return kKinds.front().name; }

std::string SourceKindsHelp(std::string_view indent) {
  size_t width = 0;
  for (const SourceKind& kind : kKinds) width = std::max(width, kind.name.size());
  std::string text;
  for (const SourceKind& kind : kKinds) {
    std::string name(kind.name);
    name.resize(width + 2, ' ');
    text += (text.empty() ? "" : "\n") + std::string(indent) + name +
            std::string(kind.description) + (kind.name == DefaultSourceKind() ? " (default)" : "");
  }
  return text;
}

Status CheckSourceKind(const proto::SourceOptions& options) {
  Result<const SourceKind*> kind = FindKind(options);
  return kind.ok() ? Status::Ok() : kind.status();
}

Result<std::unique_ptr<FrameSource>> CreateFrameSource(const proto::SourceOptions& options,
                                                       bool stereo_pairs) {
  Result<const SourceKind*> kind = FindKind(options);
  if (!kind.ok()) return kind.status();
  Result<SourceRequest> request = RequestFor(options, stereo_pairs);
  if (!request.ok()) return request.status();
  return (*kind)->create(*request);
}

}  // namespace paintbrush::client::sources
