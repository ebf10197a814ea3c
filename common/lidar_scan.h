// LiDAR scans as every LiDAR source gives them (the VLP-16 pcap decoder, the simulated VLP-16):
// points in the sensor frame S (REP-103: x forward, y left, z up) with ring, azimuth and firing
// time, and the VLP-16's fixed numbers (beam elevations, firing timing).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace paintbrush {

// One laser return. Plain value type.
struct LidarPoint {
  // Metres in the sensor frame (see above); zero for a no-return.
  Eigen::Vector3f p_S = Eigen::Vector3f::Zero();
  float range_m = 0;        // 0: no return
  float azimuth_deg = 0;    // [0, 360), clockwise from x seen from above
  float elevation_deg = 0;  // one of the 16 VLP-16 angles
  // Calibrated reflectivity 0..255: 0–100 diffuse surfaces, 101–255 retroreflectors.
  float intensity = 0;
  uint8_t ring = 0;      // 0 = lowest beam (−15°) … 15 = highest (+15°)
  uint8_t laser_id = 0;  // raw id in firing order
  // Dual-return mode: true for the last return, false for the strongest (or the second
  // strongest when the strongest is the last). Always false in single-return modes.
  bool last_return = false;
  int64_t stamp_ns = 0;  // firing time
};

// One revolution (or the partial revolutions at the start and end of a recording). Plain value.
struct LidarScan {
  // In firing order, so azimuths increase. In dual-return mode each block's 32 firings appear
  // twice (last returns, then strongest), so azimuths increase per return kind.
  std::vector<LidarPoint> points;
  int64_t stamp_ns = 0;      // firing time of the first point
  int64_t end_stamp_ns = 0;  // firing time of the last point
  uint32_t packets = 0;      // data packets with firings in this revolution (no-returns included)
};

// The VLP-16's fixed numbers.
struct Vlp16 {
  static constexpr int kLasers = 16;
  static constexpr int kBlocks = 12;
  static constexpr int kPointsPerPacket = kBlocks * 2 * kLasers;  // 384
  static constexpr size_t kDataPayloadBytes = 1206;
  static constexpr size_t kPositionPayloadBytes = 512;
  // Product id (the last payload byte): 0x22 per the manual; early VLP-16 firmware sends 0x21,
  // as the shared capture does (its timing, 0.4° per block at 10 Hz, is a VLP-16's). 0x21 is also
  // the HDL-32E's id, whose packets this decoder would misread: the caller knows the sensor.
  static constexpr uint8_t kProductId = 0x22;
  static constexpr uint8_t kEarlyProductId = 0x21;
  static constexpr double kLaserPeriodUs = 2.304;
  static constexpr double kSequencePeriodUs = 55.296;
  static constexpr double kDistanceUnitM = 0.002;
  // Elevation in degrees of laser id 0..15.
  static constexpr float kElevationDeg[kLasers] = {-15, 1, -13, 3,  -11, 5,  -9, 7,
                                                   -7,  9, -5,  11, -3,  13, -1, 15};
  // Ring (elevation order) of laser id 0..15.
  static constexpr uint8_t kRing[kLasers] = {0, 8, 1, 9, 2, 10, 3, 11, 4, 12, 5, 13, 6, 14, 7, 15};
};

}  // namespace paintbrush
