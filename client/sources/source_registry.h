// The registry of frame sources: one table of kinds (name, one-line description, factory) that
// owns the kind names and the default kind. `paintbrush-client --help`, the options' error
// messages and CreateFrameSource all read it; a new source kind is one row of it.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>

#include "client/sources/frame_source.h"
#include "common/status.h"
#include "proto/client_options.pb.h"

namespace paintbrush::client::sources {

// What a kind's factory is given: the source options and the frame range, already validated.
struct SourceRequest {
  proto::SourceOptions options;
  uint64_t first_frame = 0;  // frames before it are skipped
  uint64_t max_frames = 0;   // 0: to the end (recordings) or endless (simulations)
  // The consumer reads the stereo and IR pairs (the glasses pipeline). False: it reads colour,
  // depth and the true pose only (the direct pipeline), and a simulation renders no more.
  bool stereo_pairs = true;
};

using SourceFactory = Result<std::unique_ptr<FrameSource>> (*)(const SourceRequest&);

struct SourceKind {
  std::string_view name;         // SourceOptions.kind
  std::string_view description;  // one line for --help
  SourceFactory create;          // INVALID_ARGUMENT for bad options, NOT_FOUND for missing data
};

// Every kind, in the order --help lists them; the first is the default kind. Thread safe.
std::span<const SourceKind> SourceKinds();
// The kind an empty SourceOptions.kind stands for.
std::string_view DefaultSourceKind();
// One line per kind, "<indent>name  description", the default marked, for --help (no newline
// after the last line).
std::string SourceKindsHelp(std::string_view indent);
// OK when options.kind is empty or a known kind; else INVALID_ARGUMENT naming every known kind.
Status CheckSourceKind(const proto::SourceOptions& options);

// The source named by options.kind (empty: the default kind) on frames first_frame,
// first_frame + 1, ... (max_frames of them; 0: all). INVALID_ARGUMENT naming every known kind for
// an unknown one, INVALID_ARGUMENT for a negative frame range or bad options of the kind,
// NOT_FOUND for a dataset folder that is missing.
Result<std::unique_ptr<FrameSource>> CreateFrameSource(const proto::SourceOptions& options,
                                                       bool stereo_pairs = true);

}  // namespace paintbrush::client::sources
