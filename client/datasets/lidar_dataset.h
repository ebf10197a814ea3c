// Simulated LiDAR datasets on disk: a folder of scans as binary PLY point clouds in the sensor
// frame (scans/NNNNNN.ply) and manifest.pbtxt (proto/sim_dataset.proto SimLidarManifest) with the
// sensor pose, timing and the object ground truth of every scan. Written by paintbrush-sim
// (--world office), read back bit-exactly by LidarDatasetReader.
//
// PLY vertex properties, one vertex per firing (no-returns have range 0 and x = y = z = 0):
//   float x y z (metres, sensor frame S of common/lidar_scan.h), float range, float azimuth
//   (degrees), float elevation (degrees), float intensity, uchar ring, uchar laser_id,
//   uchar class_id, ushort object_id, uint time_offset_ns (firing time − the scan's stamp_ns).
// Any PLY reader (CloudCompare, MeshLab, Open3D) opens them.
#pragma once

#include <memory>
#include <string>

#include "client/sim/lidar_sim.h"
#include "proto/sim_dataset.pb.h"

namespace paintbrush::client::sim {

// Writes scans into `dir` one at a time, then the manifest. NOT thread safe.
class LidarDatasetWriter {
 public:
  // Creates `dir`; INVALID_ARGUMENT if it cannot be created or is not empty.
  static Result<std::unique_ptr<LidarDatasetWriter>> Open(const std::string& dir,
                                                          const std::string& world_name,
                                                          uint32_t seed, const World& world,
                                                          const LidarSimOptions& options);
  // Writes the scan's PLY; `objects` is the object ground truth at the scan's time.
  // INTERNAL if the file cannot be written.
  Status Add(const SimLidarScan& scan,
             const google::protobuf::RepeatedPtrField<proto::SimObject>& objects);
  Status Finish();

 private:
  LidarDatasetWriter() = default;
  std::string dir_;
  proto::SimLidarManifest manifest_;
};

// A LiDAR dataset folder read back. Immutable after Open: thread safe.
class LidarDatasetReader {
 public:
  // NOT_FOUND for a missing folder or manifest; INVALID_ARGUMENT for a manifest that does not
  // parse or holds a bad pose.
  static Result<std::unique_ptr<LidarDatasetReader>> Open(const std::string& dir);

  size_t size() const { return manifest_.scans_size(); }
  const proto::SimLidarManifest& manifest() const { return manifest_; }
  // Scan i with its points and ground truth. NOT_FOUND for a missing file, INVALID_ARGUMENT for
  // a PLY that is not one of ours or has the wrong number of points.
  Result<SimLidarScan> Scan(size_t i) const;

 private:
  LidarDatasetReader() = default;
  std::string dir_;
  proto::SimLidarManifest manifest_;
};

}  // namespace paintbrush::client::sim
