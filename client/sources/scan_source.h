// The robot's sensors: LiDAR scan sources and their registry, the sibling of the frame-source
// registry (source_registry.h). A scan is not a frame: it has no camera, images or depth map but
// points with rings and firing times, and a robot runs the object detectors on it rather than the
// glasses pipeline, so scans get their own interface instead of a half-empty Frame. One table of
// kinds (name, description, factory) owns the names; `paintbrush-client --role robot --source
// KIND` picks one.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include <Eigen/Geometry>

#include "common/lidar_scan.h"
#include "common/status.h"
#include "proto/client_options.pb.h"

namespace paintbrush::client::sources {

// One revolution with where the sensor was. Value type.
struct ScanFrame {
  uint64_t index = 0;
  LidarScan scan;  // points in the level sensor frame S
  // T_W_S at the scan's start: the truth for simulations, the configured pose for recordings.
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  float sensor_height_m = 0;  // of S above the floor
};

// A finite or endless stream of scans. NOT thread safe.
class ScanSource {
 public:
  virtual ~ScanSource() = default;
  // Short description for logs ("office_lidar seed=1 VLP-16 10 Hz 0.2 deg endless").
  virtual std::string Describe() const = 0;
  virtual bool HasNext() const = 0;
  // The next scan; an error status if it cannot be produced (a corrupt recording).
  virtual Result<ScanFrame> Next() = 0;
};

using ScanSourceFactory = Result<std::unique_ptr<ScanSource>> (*)(const proto::SourceOptions&);

struct ScanSourceKind {
  std::string_view name;         // SourceOptions.kind
  std::string_view description;  // one line for --help
  ScanSourceFactory create;      // INVALID_ARGUMENT for bad options, NOT_FOUND for missing data
};

// Every kind, in the order --help lists them. Thread safe.
std::span<const ScanSourceKind> ScanSourceKinds();
// One line per kind, "<indent>name  description" (no newline after the last line).
std::string ScanSourceKindsHelp(std::string_view indent);
// OK when options.kind is a scan kind; else INVALID_ARGUMENT naming every scan kind.
Status CheckScanSourceKind(const proto::SourceOptions& options);
// The scan source options.kind names, from scan first_frame on (max_frames of them; 0: all).
Result<std::unique_ptr<ScanSource>> CreateScanSource(const proto::SourceOptions& options);

}  // namespace paintbrush::client::sources
