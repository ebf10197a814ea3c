// The map service as a client sees it. Two implementations: in-process (server/local_map_service.h)
// and remote over DDS (common/remote_map_service.h); tests and tools can use either.
#pragma once

#include <optional>

#include "common/status.h"
#include "proto/command.pb.h"
#include "proto/frame.pb.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"

namespace paintbrush {

// What became of one submitted frame: fused (status OK) or refused (the error), plus the view
// rendered from its pose when the frame asked for one.
struct FrameReply {
  Status status;
  std::optional<proto::RaycastView> view;
};

// One client's connection to the shared map (its session and client ids are bound at creation).
// Implementations say whether they are thread safe.
class MapServiceInterface {
 public:
  virtual ~MapServiceInterface() = default;
  // Fuses a frame into the shared map. Returns once the server has applied (acknowledged) or
  // refused it; an acknowledged frame is in the map.
  virtual FrameReply SubmitFrame(const proto::DepthFrame& frame) = 0;
  // Renders the map from a pose (for clients that only send their pose).
  virtual Result<proto::RaycastView> RequestView(const proto::ViewRequest& request) = 0;
  // The server's counters and timings.
  virtual Result<proto::ServerStats> GetStats() = 0;
  // Sends a command (stroke, label, mode, view, rename) and returns the server's answer: OK with
  // a message saying what was done, or the error (nothing was applied).
  virtual Status SendCommand(const proto::Command& command) = 0;
};

}  // namespace paintbrush
