// Sources of depth frames for paintbrush-client: the built-in analytic room, datasets, and (in
// later issues) the simulated rig and real cameras, all behind one interface.
#pragma once

#include <memory>
#include <string>

#include "client/sim/street_simulator.h"
#include "common/rgbd_frame.h"
#include "common/status.h"
#include "proto/client_options.pb.h"

namespace paintbrush::client {

// A finite or endless stream of registered depth + colour frames with poses. NOT thread safe.
class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // Short description for logs ("room seed=1", "7scenes ../shared/data/rgbd/7scenes-chess-50").
  virtual std::string Describe() const = 0;
  // Intrinsics of every frame this source gives.
  virtual PinholeCamera camera() const = 0;
  // False once the source is exhausted.
  virtual bool HasNext() const = 0;
  // The next frame; an error status if it cannot be produced (missing or corrupt file).
  virtual Result<RgbdFrame> Next() = 0;
};

// The source named by options.kind ("room", "7scenes"); INVALID_ARGUMENT for an unknown kind,
// NOT_FOUND for a dataset folder that is missing.
Result<std::unique_ptr<FrameSource>> CreateFrameSource(const proto::SourceOptions& options);

// The street simulation's options from a source's (size, focal length, seed; 0 keeps defaults).
Result<sim::StreetSimOptions> StreetSimOptionsFrom(const proto::SourceOptions& options);

}  // namespace paintbrush::client
