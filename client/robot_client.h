// paintbrush-client as a robot (role "robot"): scans from a scan source (client/sources/
// scan_source.h) go through the structural object detectors (common/objects/) on the robot, and
// each scan's detections, placed in the map frame with the sensor's pose, go to the server on the
// detections stream. The robot's text commands (object queries) go after its scans, so that they
// ask the layer it built; at the end it reads the layer back from the objects stream.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "common/objects/detection.h"
#include "common/status.h"
#include "common/transport/remote_map_service.h"
#include "proto/client_options.pb.h"
#include "proto/command.pb.h"
#include "proto/objects.pb.h"

namespace paintbrush::client {

// A scan's detections (level sensor frame S) as the message that carries them: positions in the
// map frame through T_W_S (at the sensor's level), confidence from the parts matched (depth
// segmentation's gaps, which have none, and two or more legs: 1; one leg: 0.75).
proto::Detections DetectionsToProto(const std::vector<objects::Detection>& detections,
                                    const Eigen::Isometry3d& T_W_S, float sensor_height_m,
                                    int64_t stamp_ns, uint64_t scan_index);

// What the robot did, for its summary line.
struct RobotSummary {
  uint64_t scans = 0, detections = 0, acked = 0;
  std::map<std::string, uint64_t> errors;  // refusals by status code name
  std::vector<double> detect_ms, round_trip_ms;
  size_t layer_objects = 0;  // in the layer read back at the end
};

// Runs the robot's loop on `service` (joined as a robot): scans at rate_hz while run_for_s and
// source.max_frames allow, then `commands` (printed with their answers), then the final layer
// (printed as a table; layer_out_dir written). Errors: a source or detector failure, a vanished
// server (UNAVAILABLE).
Result<RobotSummary> RunRobot(const proto::ClientOptions& options,
                              const std::vector<proto::Command>& commands,
                              RemoteMapService* service);

// The summary as one JSON line (as the glasses' summary).
std::string RobotSummaryJson(const proto::ClientOptions& options, const RobotSummary& summary);

}  // namespace paintbrush::client
