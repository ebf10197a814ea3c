// Velodyne VLP-16 recordings in pcap files: a decoder for the sensor's UDP packets and a reader
// that walks a classic pcap capture and groups the points into revolutions (scans).
//
// Conventions (used by every LidarPoint this file produces):
// - Sensor frame S, REP-103 style: x forward (azimuth 0°, away from the cable), y left, z up.
//   The sensor reports azimuth α clockwise seen from above, so with elevation ω and range r:
//     x = r·cos ω·cos α,  y = −r·cos ω·sin α,  z = r·sin ω.
//   (The VLP-16 manual's own frame is y forward, x right: x_m = r·cos ω·sin α, y_m = r·cos ω·cos α;
//   ours is that frame turned by +90° about z: x = y_m, y = −x_m.) The per-laser vertical optical
//   offsets of the manual (≤ 11.2 mm) are not applied.
// - ring: laser index sorted by elevation, 0 = −15° (lowest) … 15 = +15° (as the ROS driver's
//   "ring"); laser_id: the raw firing-order id 0..15 of the packet.
// - azimuth_deg: the azimuth at the laser's own firing time, in [0, 360): the block's azimuth
//   interpolated towards the next block's by the firing offset (2.304 µs per laser, 55.296 µs per
//   firing sequence, 110.592 µs per sequence pair); the last block extrapolates from the previous
//   difference.
// - range_m = 0 (and p_S = 0) marks "no return" (distance 0 in the packet).
// - stamp_ns: the firing time of the point on the capture clock (see VelodynePcapReader).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <deque>
#include <fstream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "common/lidar_scan.h"
#include "common/status.h"

namespace paintbrush::client {

enum class VelodyneReturnMode : uint8_t { kStrongest = 0x37, kLast = 0x38, kDual = 0x39 };

// A decoded data packet: all 384 returns, no-returns included (range_m = 0).
struct VelodyneDataPacket {
  std::vector<LidarPoint> points;  // block by block, sequence by sequence, laser id order
  uint32_t sensor_time_us = 0;     // the sensor's "µs past the hour" of the first firing
  VelodyneReturnMode mode = VelodyneReturnMode::kStrongest;
  uint8_t product_id = Vlp16::kProductId;
};

// A decoded position (GPS) packet. Sensors without a GPS send zeros.
struct VelodynePositionPacket {
  uint32_t sensor_time_us = 0;
  std::string nmea;  // the NMEA sentence ($GPRMC…), empty when none
};

// Decodes a 1206-byte data payload. `first_firing_stamp_ns` is the time of the packet's first
// firing; point stamps add the manual's firing offsets to it. UNPARSABLE_PAYLOAD naming the byte
// offset within the payload for a wrong size, a block flag that is not 0xFFEE, an azimuth
// ≥ 36000, a timestamp past the hour, a product id that is not a VLP-16's (0x22, or 0x21 of early
// firmware) or an unknown return mode. Thread safe.
Result<VelodyneDataPacket> DecodeVlp16DataPayload(std::span<const uint8_t> payload,
                                                  int64_t first_firing_stamp_ns);
// Decodes a 512-byte position payload (timestamp at byte 198, NMEA from byte 206).
// UNPARSABLE_PAYLOAD for a wrong size. Thread safe.
Result<VelodynePositionPacket> DecodeVlp16PositionPayload(std::span<const uint8_t> payload);

struct VelodynePcapOptions {
  uint16_t data_port = 2368;      // UDP destination port of data packets
  uint16_t position_port = 8308;  // UDP destination port of position packets
  bool keep_no_returns = false;   // NextScan: keep points with range 0 (they are dropped otherwise)
};

// What one call of NextPacket found.
struct VelodynePacket {
  enum class Kind { kData, kPosition };
  Kind kind = Kind::kData;
  uint64_t file_offset = 0;         // of the pcap record header
  int64_t capture_stamp_ns = 0;     // pcap timestamp (arrival at the capturing host)
  VelodyneDataPacket data;          // kind == kData
  VelodynePositionPacket position;  // kind == kPosition
};

// Reads a classic pcap file (magic a1b2c3d4 µs or a1b23c4d ns, either byte order; link types
// Ethernet with optional 802.1Q tags, Linux cooked SLL, raw IPv4) and decodes the VLP-16 UDP
// packets in it. Other traffic (ARP, IPv6, TCP, other ports, IP fragments) is skipped and counted.
//
// Time: the packet's own clock (µs past the hour, unwrapped across hours) gives precise,
// monotonic firing times; it is anchored to the capture clock by the first data packet
// (stamp = its pcap time), because a sensor without GPS counts from power-on.
//
// Errors: after a bad packet payload (UNPARSABLE_PAYLOAD naming the record's file offset) the
// next call goes on with the next record; after broken pcap framing (truncated file, impossible
// record length) every later call returns the same error.
// NOT thread safe.
class VelodynePcapReader {
 public:
  // NOT_FOUND naming the file when it is missing or unreadable; UNPARSABLE_PAYLOAD for a file
  // that is not a classic pcap (bad magic, truncated header, unsupported link type).
  static Result<VelodynePcapReader> Open(const std::string& path,
                                         const VelodynePcapOptions& options = {});

  VelodynePcapReader(VelodynePcapReader&&) = default;
  VelodynePcapReader& operator=(VelodynePcapReader&&) = default;

  // The next data or position packet, or nullopt at the clean end of the file.
  Result<std::optional<VelodynePacket>> NextPacket();
  // The next revolution: points from data packets until the azimuth wraps (drops by more than
  // 180°), or until the end of the file; nullopt once no points are left. Position packets are
  // skipped. A packet error is returned as it is; the points gathered so far stay pending.
  Result<std::optional<LidarScan>> NextScan();

  const std::string& path() const { return path_; }
  uint64_t data_packets() const { return data_packets_; }
  uint64_t position_packets() const { return position_packets_; }
  uint64_t skipped_records() const { return skipped_records_; }  // not VLP-16 traffic
  uint64_t bad_packets() const { return bad_packets_; }          // VLP-16 ports, bad payload

 private:
  VelodynePcapReader(std::string path, VelodynePcapOptions options, std::ifstream in,
                     uint64_t file_size, bool swapped, bool nanoseconds, uint32_t link_type);
  struct Record;    // a pcap record's file offset, lengths and capture time
  struct Datagram;  // where the UDP datagram of a record is
  // Reads the next record into record_. UNPARSABLE_PAYLOAD for broken framing, which is then
  // sticky (framing_error_).
  Status ReadRecord(Record* record);
  // The UDP datagram of record_ behind the link layer and an unfragmented IPv4 header; false
  // for other traffic.
  bool FindDatagram(const Record& record, Datagram* datagram) const;
  // The VLP-16 packet of a datagram to the data or position port, counted; UNPARSABLE_PAYLOAD
  // naming the record for inconsistent lengths or a bad payload.
  Result<VelodynePacket> DecodeDatagram(const Record& record, const Datagram& datagram);
  // Stamp of the first firing of a data packet, from its sensor time and the anchor.
  int64_t FiringStamp(uint32_t sensor_time_us, int64_t capture_stamp_ns);

  std::string path_;
  VelodynePcapOptions options_;
  std::ifstream in_;
  uint64_t file_size_ = 0;
  uint64_t offset_ = 0;  // of the next record header
  bool swapped_ = false;
  bool nanoseconds_ = false;
  uint32_t link_type_ = 0;
  std::optional<Status> framing_error_;  // sticky once the record framing is lost
  std::vector<uint8_t> record_;          // reused record buffer

  // Time anchoring: stamp = (hours_ · 3600 s + sensor µs) · 1000 + anchor_offset_ns_.
  bool anchored_ = false;
  int64_t anchor_offset_ns_ = 0;
  int64_t hours_ = 0;
  uint32_t last_sensor_time_us_ = 0;

  // NextScan state: the revolution being gathered, revolutions finished but not yet returned
  // (bad azimuths can wrap more than once per packet), and the last azimuth seen (−1: none).
  LidarScan pending_;
  std::deque<LidarScan> ready_;
  float last_azimuth_deg_ = -1;
  bool end_of_file_ = false;

  uint64_t data_packets_ = 0, position_packets_ = 0, skipped_records_ = 0, bad_packets_ = 0;
};

}  // namespace paintbrush::client
