#include "client/datasets/velodyne_pcap.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <utility>

namespace paintbrush::client {
namespace {

namespace fs = std::filesystem;

constexpr size_t kPcapHeaderBytes = 24;
constexpr size_t kRecordHeaderBytes = 16;
// Largest record libpcap itself accepts; anything above is broken framing, not a big packet.
constexpr uint32_t kMaxRecordBytes = 262144;
constexpr uint32_t kLinkEthernet = 1;
constexpr uint32_t kLinkRaw = 101;
constexpr uint32_t kLinkLinuxSll = 113;
constexpr uint32_t kLinkIpv4 = 228;
constexpr uint16_t kBlockFlag = 0xFFEE;
constexpr int kBlockBytes = 100;
constexpr size_t kTimestampOffset = 1200;
constexpr size_t kModeOffset = 1204;
constexpr size_t kProductOffset = 1205;
constexpr uint32_t kMicrosecondsPerHour = 3600u * 1000000u;
constexpr int64_t kNanosecondsPerSecond = 1000000000;
// Firing offsets in ns (VLP-16 manual): 2.304 µs per laser, 55.296 µs per sequence.
constexpr int64_t kLaserPeriodNs = 2304;
constexpr int64_t kSequencePeriodNs = 55296;
constexpr int64_t kPairPeriodNs = 2 * kSequencePeriodNs;
constexpr size_t kPositionTimestampOffset = 198;
constexpr size_t kNmeaOffset = 206;
constexpr size_t kNmeaMaxBytes = 128;

uint16_t Le16(const uint8_t* p) { return static_cast<uint16_t>(p[0] | (p[1] << 8)); }
uint32_t Le32(const uint8_t* p) {
  return static_cast<uint32_t>(p[0]) | (static_cast<uint32_t>(p[1]) << 8) |
         (static_cast<uint32_t>(p[2]) << 16) | (static_cast<uint32_t>(p[3]) << 24);
}
uint16_t Be16(const uint8_t* p) { return static_cast<uint16_t>((p[0] << 8) | p[1]); }
uint32_t Be32(const uint8_t* p) {
  return (static_cast<uint32_t>(p[0]) << 24) | (static_cast<uint32_t>(p[1]) << 16) |
         (static_cast<uint32_t>(p[2]) << 8) | static_cast<uint32_t>(p[3]);
}

std::string Hex(unsigned value, int digits) {
  char text[16];
  std::snprintf(text, sizeof(text), "0x%0*X", digits, value);
  return text;
}

Status Unparsable(std::string message) {
  return Status(StatusCode::kUnparsablePayload, std::move(message));
}

// cos and sin of the 16 elevations, computed once.
struct ElevationTable {
  double cos_w[Vlp16::kLasers];
  double sin_w[Vlp16::kLasers];
  ElevationTable() {
    for (int i = 0; i < Vlp16::kLasers; ++i) {
      const double w = Vlp16::kElevationDeg[i] * M_PI / 180.0;
      cos_w[i] = std::cos(w);
      sin_w[i] = std::sin(w);
    }
  }
};
const ElevationTable& Elevations() {
  static const ElevationTable table;
  return table;
}

// The payload's product id, return mode and timestamp into `packet`; UNPARSABLE_PAYLOAD naming
// the byte for a value a VLP-16 does not send.
Status DecodeFactoryBytes(const uint8_t* bytes, VelodyneDataPacket* packet) {
  const uint8_t product = bytes[kProductOffset];
  if (product != Vlp16::kProductId && product != Vlp16::kEarlyProductId) {
    return Unparsable("payload byte " + std::to_string(kProductOffset) + ": product id " +
                      Hex(product, 2) + " is not a VLP-16 (" + Hex(Vlp16::kProductId, 2) + " or " +
                      Hex(Vlp16::kEarlyProductId, 2) +
                      "); other Velodyne models have other beam layouts");
  }
  const uint8_t mode = bytes[kModeOffset];
  if (mode != static_cast<uint8_t>(VelodyneReturnMode::kStrongest) &&
      mode != static_cast<uint8_t>(VelodyneReturnMode::kLast) &&
      mode != static_cast<uint8_t>(VelodyneReturnMode::kDual)) {
    return Unparsable("payload byte " + std::to_string(kModeOffset) + ": return mode " +
                      Hex(mode, 2) + " is none of strongest 0x37, last 0x38, dual 0x39");
  }
  packet->mode = static_cast<VelodyneReturnMode>(mode);
  packet->product_id = product;
  packet->sensor_time_us = Le32(bytes + kTimestampOffset);
  if (packet->sensor_time_us >= kMicrosecondsPerHour) {
    return Unparsable("payload byte " + std::to_string(kTimestampOffset) + ": timestamp " +
                      std::to_string(packet->sensor_time_us) +
                      " µs is not within the hour (< 3600 s)");
  }
  return Status::Ok();
}

// Every block's azimuth (centidegrees); UNPARSABLE_PAYLOAD naming the byte for a block that
// does not start with the flag or an azimuth not below 36000.
Status DecodeBlockAzimuths(const uint8_t* bytes, uint32_t azimuth[Vlp16::kBlocks]) {
  for (int b = 0; b < Vlp16::kBlocks; ++b) {
    const uint8_t* block = bytes + b * kBlockBytes;
    const uint16_t flag = Be16(block);  // the bytes FF EE
    if (flag != kBlockFlag) {
      return Unparsable("payload byte " + std::to_string(b * kBlockBytes) + ": block " +
                        std::to_string(b) + " starts with " + Hex(flag, 4) + ", expected " +
                        Hex(kBlockFlag, 4));
    }
    azimuth[b] = Le16(block + 2);
    if (azimuth[b] >= 36000) {
      return Unparsable("payload byte " + std::to_string(b * kBlockBytes + 2) + ": block " +
                        std::to_string(b) + " azimuth " + std::to_string(azimuth[b]) +
                        " is not below 36000 (0.01° units)");
    }
  }
  return Status::Ok();
}

// Firing groups: one block per group in single-return modes; in dual mode the blocks come in
// pairs (last return, then strongest) of the same firing, with the pair's azimuth.
struct FiringGroups {
  int blocks_per_group = 1;
  double azimuth[Vlp16::kBlocks];  // centidegrees
  double step[Vlp16::kBlocks];     // centidegrees to the next group (the last: the previous step)
};

FiringGroups GroupAzimuths(const uint32_t azimuth[Vlp16::kBlocks], bool dual) {
  FiringGroups groups;
  groups.blocks_per_group = dual ? 2 : 1;
  const int count = Vlp16::kBlocks / groups.blocks_per_group;
  for (int g = 0; g < count; ++g) groups.azimuth[g] = azimuth[g * groups.blocks_per_group];
  for (int g = 0; g + 1 < count; ++g) {
    groups.step[g] = static_cast<double>((azimuth[(g + 1) * groups.blocks_per_group] + 36000 -
                                          azimuth[g * groups.blocks_per_group]) %
                                         36000);
  }
  groups.step[count - 1] = groups.step[count - 2];
  return groups;
}

// The 384 returns, each at the azimuth and time of its own firing.
void DecodeReturns(const uint8_t* bytes, const FiringGroups& groups, bool dual,
                   int64_t first_firing_stamp_ns, std::vector<LidarPoint>* points) {
  const ElevationTable& table = Elevations();
  points->resize(Vlp16::kPointsPerPacket);
  size_t index = 0;
  for (int b = 0; b < Vlp16::kBlocks; ++b) {
    const int g = b / groups.blocks_per_group;
    const uint8_t* returns = bytes + b * kBlockBytes + 4;
    for (int sequence = 0; sequence < 2; ++sequence) {
      for (int laser = 0; laser < Vlp16::kLasers; ++laser, returns += 3) {
        const int64_t offset_ns = sequence * kSequencePeriodNs + laser * kLaserPeriodNs;
        double azimuth_cdeg = groups.azimuth[g] + groups.step[g] * static_cast<double>(offset_ns) /
                                                      static_cast<double>(kPairPeriodNs);
        azimuth_cdeg = std::fmod(azimuth_cdeg, 36000.0);
        const double alpha = azimuth_cdeg * (M_PI / 18000.0);
        const double range = Le16(returns) * Vlp16::kDistanceUnitM;
        LidarPoint& point = (*points)[index++];
        point.range_m = static_cast<float>(range);
        point.azimuth_deg = static_cast<float>(azimuth_cdeg / 100.0);
        point.elevation_deg = Vlp16::kElevationDeg[laser];
        point.intensity = returns[2];
        point.ring = Vlp16::kRing[laser];
        point.laser_id = static_cast<uint8_t>(laser);
        point.last_return = dual && b % 2 == 0;
        point.stamp_ns = first_firing_stamp_ns + g * kPairPeriodNs + offset_ns;
        const double horizontal = range * table.cos_w[laser];
        point.p_S = Eigen::Vector3f(static_cast<float>(horizontal * std::cos(alpha)),
                                    static_cast<float>(-horizontal * std::sin(alpha)),
                                    static_cast<float>(range * table.sin_w[laser]));
      }
    }
  }
}

}  // namespace

Result<VelodyneDataPacket> DecodeVlp16DataPayload(std::span<const uint8_t> payload,
                                                  int64_t first_firing_stamp_ns) {
  if (payload.size() != Vlp16::kDataPayloadBytes) {
    return Unparsable("VLP-16 data payload is " + std::to_string(payload.size()) +
                      " bytes, expected " + std::to_string(Vlp16::kDataPayloadBytes) +
                      " (error at payload byte " +
                      std::to_string(std::min(payload.size(), Vlp16::kDataPayloadBytes)) + ")");
  }
  const uint8_t* bytes = payload.data();
  VelodyneDataPacket packet;
  if (Status s = DecodeFactoryBytes(bytes, &packet); !s.ok()) return s;
  uint32_t azimuth[Vlp16::kBlocks];
  if (Status s = DecodeBlockAzimuths(bytes, azimuth); !s.ok()) return s;
  const bool dual = packet.mode == VelodyneReturnMode::kDual;
  DecodeReturns(bytes, GroupAzimuths(azimuth, dual), dual, first_firing_stamp_ns, &packet.points);
  return packet;
}

Result<VelodynePositionPacket> DecodeVlp16PositionPayload(std::span<const uint8_t> payload) {
  if (payload.size() != Vlp16::kPositionPayloadBytes) {
    return Unparsable("VLP-16 position payload is " + std::to_string(payload.size()) +
                      " bytes, expected " + std::to_string(Vlp16::kPositionPayloadBytes));
  }
  VelodynePositionPacket packet;
  packet.sensor_time_us = Le32(payload.data() + kPositionTimestampOffset);
  for (size_t i = kNmeaOffset; i < kNmeaOffset + kNmeaMaxBytes; ++i) {
    const uint8_t c = payload[i];
    if (c == 0) break;
    if (c == '\r' || c == '\n') break;
    if (c < 0x20 || c > 0x7E) {
      return Unparsable("position payload byte " + std::to_string(i) + ": " + Hex(c, 2) +
                        " is not printable NMEA text");
    }
    packet.nmea.push_back(static_cast<char>(c));
  }
  return packet;
}

VelodynePcapReader::VelodynePcapReader(std::string path, VelodynePcapOptions options,
                                       std::ifstream in, uint64_t file_size, bool swapped,
                                       bool nanoseconds, uint32_t link_type)
    : path_(std::move(path)),
      options_(options),
      in_(std::move(in)),
      file_size_(file_size),
      offset_(kPcapHeaderBytes),
      swapped_(swapped),
      nanoseconds_(nanoseconds),
      link_type_(link_type) {}

Result<VelodynePcapReader> VelodynePcapReader::Open(const std::string& path,
                                                    const VelodynePcapOptions& options) {
  std::error_code error;
  if (!fs::is_regular_file(path, error)) {
    return Status(StatusCode::kNotFound, "pcap file not found: " + path);
  }
  const uint64_t size = fs::file_size(path, error);
  if (error) return Status(StatusCode::kNotFound, "cannot stat " + path + ": " + error.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status(StatusCode::kNotFound, "cannot read " + path);
  uint8_t header[kPcapHeaderBytes];
  if (size < kPcapHeaderBytes || !in.read(reinterpret_cast<char*>(header), kPcapHeaderBytes)) {
    return Unparsable(path + ": truncated pcap header at byte offset 0 (" + std::to_string(size) +
                      " bytes, a pcap header is 24)");
  }
  const uint32_t magic = Le32(header);
  bool swapped = false, nanoseconds = false;
  switch (magic) {
    case 0xA1B2C3D4:
      break;
    case 0xD4C3B2A1:
      swapped = true;
      break;
    case 0xA1B23C4D:
      nanoseconds = true;
      break;
    case 0x4D3CB2A1:
      swapped = nanoseconds = true;
      break;
    case 0x0A0D0D0A:
      return Unparsable(path +
                        ": byte offset 0: this is pcapng, not classic pcap; convert it with "
                        "`editcap -F pcap in.pcapng out.pcap`");
    default:
      return Unparsable(path + ": byte offset 0: magic " + Hex(magic, 8) +
                        " is not a pcap file (a1b2c3d4 or a1b23c4d, either byte order)");
  }
  const uint32_t link_type = (swapped ? Be32(header + 20) : Le32(header + 20)) & 0xFFFF;
  if (link_type != kLinkEthernet && link_type != kLinkRaw && link_type != kLinkLinuxSll &&
      link_type != kLinkIpv4) {
    return Unparsable(path + ": byte offset 20: link type " + std::to_string(link_type) +
                      " is not supported (Ethernet 1, raw IP 101/228, Linux SLL 113)");
  }
  return VelodynePcapReader(path, options, std::move(in), size, swapped, nanoseconds, link_type);
}

int64_t VelodynePcapReader::FiringStamp(uint32_t sensor_time_us, int64_t capture_stamp_ns) {
  constexpr uint32_t kHalfHourUs = kMicrosecondsPerHour / 2;
  if (!anchored_) {
    anchored_ = true;
    anchor_offset_ns_ = capture_stamp_ns - static_cast<int64_t>(sensor_time_us) * 1000;
    last_sensor_time_us_ = sensor_time_us;
  }
  int64_t hours = hours_;
  if (sensor_time_us + kHalfHourUs < last_sensor_time_us_) {
    hours = ++hours_;  // the sensor's clock passed the hour
    last_sensor_time_us_ = sensor_time_us;
  } else if (sensor_time_us > last_sensor_time_us_ + kHalfHourUs) {
    hours = hours_ - 1;  // a late packet from before the hour
  } else {
    last_sensor_time_us_ = sensor_time_us;
  }
  return (hours * kMicrosecondsPerHour + sensor_time_us) * 1000 + anchor_offset_ns_;
}

struct VelodynePcapReader::Record {
  uint64_t offset = 0;  // of the record header in the file
  uint32_t captured = 0, original = 0;
  int64_t capture_stamp_ns = 0;
};

struct VelodynePcapReader::Datagram {
  size_t ip = 0;          // IPv4 header, in record_
  size_t ip_header = 0;   // its length
  uint16_t ip_total = 0;  // IP total length
  const uint8_t* udp = nullptr;
  uint16_t port = 0;  // UDP destination port
};

Status VelodynePcapReader::ReadRecord(Record* record) {
  record->offset = offset_;
  auto fail_framing = [&](std::string message) -> Status {
    framing_error_ = Unparsable(path_ + ": " + message);
    return *framing_error_;
  };
  uint8_t header[kRecordHeaderBytes];
  if (file_size_ - offset_ < kRecordHeaderBytes ||
      !in_.read(reinterpret_cast<char*>(header), kRecordHeaderBytes)) {
    return fail_framing("truncated record header at byte offset " + std::to_string(record->offset) +
                        " (" + std::to_string(file_size_ - offset_) +
                        " bytes left, a header is 16)");
  }
  auto u32 = [&](const uint8_t* p) { return swapped_ ? Be32(p) : Le32(p); };
  const uint32_t seconds = u32(header), fraction = u32(header + 4);
  const uint32_t captured = u32(header + 8);
  record->captured = captured;
  record->original = u32(header + 12);
  if (captured > kMaxRecordBytes) {
    return fail_framing("record at byte offset " + std::to_string(record->offset) + " claims " +
                        std::to_string(captured) + " captured bytes (more than " +
                        std::to_string(kMaxRecordBytes) + "): the file is corrupt");
  }
  if (file_size_ - offset_ - kRecordHeaderBytes < captured) {
    return fail_framing("truncated record at byte offset " + std::to_string(record->offset) +
                        ": it claims " + std::to_string(captured) + " bytes, " +
                        std::to_string(file_size_ - offset_ - kRecordHeaderBytes) + " are left");
  }
  record_.resize(captured);
  if (captured > 0 && !in_.read(reinterpret_cast<char*>(record_.data()), captured)) {
    return fail_framing("cannot read the record at byte offset " + std::to_string(record->offset));
  }
  offset_ += kRecordHeaderBytes + captured;
  record->capture_stamp_ns = static_cast<int64_t>(seconds) * kNanosecondsPerSecond +
                             static_cast<int64_t>(fraction) * (nanoseconds_ ? 1 : 1000);
  return Status::Ok();
}

bool VelodynePcapReader::FindDatagram(const Record& record, Datagram* datagram) const {
  // Link layer → IPv4 header position.
  const uint32_t captured = record.captured;
  const uint8_t* bytes = record_.data();
  size_t ip = 0;
  if (link_type_ == kLinkEthernet) {
    size_t type_at = 12;
    if (captured < type_at + 2) return false;
    uint16_t ether_type = Be16(bytes + type_at);
    while ((ether_type == 0x8100 || ether_type == 0x88A8) && captured >= type_at + 6) {
      type_at += 4;  // 802.1Q / 802.1ad tag
      ether_type = Be16(bytes + type_at);
    }
    if (ether_type != 0x0800) return false;
    ip = type_at + 2;
  } else if (link_type_ == kLinkLinuxSll) {
    if (captured < 16 || Be16(bytes + 14) != 0x0800) return false;
    ip = 16;
  }
  // IPv4 + UDP, not fragmented.
  if (captured < ip + 20 || (bytes[ip] >> 4) != 4 || bytes[ip + 9] != 17) return false;
  const size_t ip_header = (bytes[ip] & 0x0F) * 4u;
  const uint16_t fragment = Be16(bytes + ip + 6) & 0x3FFF;  // MF flag and fragment offset
  if (ip_header < 20 || captured < ip + ip_header + 8 || fragment != 0) return false;
  datagram->ip = ip;
  datagram->ip_header = ip_header;
  datagram->ip_total = Be16(bytes + ip + 2);
  datagram->udp = bytes + ip + ip_header;
  datagram->port = Be16(datagram->udp + 2);
  return true;
}

Result<VelodynePacket> VelodynePcapReader::DecodeDatagram(const Record& record,
                                                          const Datagram& datagram) {
  // The record is VLP-16 traffic: inconsistencies are errors, not skips.
  const uint16_t port = datagram.port;
  const size_t payload_at = datagram.ip + datagram.ip_header + 8;
  const std::string where = path_ + ": record at byte offset " + std::to_string(record.offset) +
                            " (UDP port " + std::to_string(port) + ", payload at byte offset " +
                            std::to_string(record.offset + kRecordHeaderBytes + payload_at) + "): ";
  const uint16_t udp_length = Be16(datagram.udp + 4);
  if (udp_length < 8 || datagram.ip_total < datagram.ip_header + udp_length) {
    ++bad_packets_;
    return Unparsable(where + "UDP length " + std::to_string(udp_length) +
                      " does not fit IP total length " + std::to_string(datagram.ip_total));
  }
  const size_t payload_bytes = udp_length - 8u;
  if (record.captured - payload_at < payload_bytes) {
    ++bad_packets_;
    return Unparsable(where + "packet truncated: UDP payload of " + std::to_string(payload_bytes) +
                      " bytes, " + std::to_string(record.captured - payload_at) +
                      " captured (original length " + std::to_string(record.original) + ")");
  }
  const std::span<const uint8_t> payload(record_.data() + payload_at, payload_bytes);

  VelodynePacket packet;
  packet.file_offset = record.offset;
  packet.capture_stamp_ns = record.capture_stamp_ns;
  if (port == options_.data_port) {
    // Decode with stamp 0 first: the clock anchoring must only see valid packets.
    Result<VelodyneDataPacket> data = DecodeVlp16DataPayload(payload, 0);
    if (!data.ok()) {
      ++bad_packets_;
      return Unparsable(where + data.status().message());
    }
    packet.kind = VelodynePacket::Kind::kData;
    packet.data = std::move(*data);
    const int64_t stamp = FiringStamp(packet.data.sensor_time_us, record.capture_stamp_ns);
    for (LidarPoint& point : packet.data.points) point.stamp_ns += stamp;
    ++data_packets_;
  } else {
    Result<VelodynePositionPacket> position = DecodeVlp16PositionPayload(payload);
    if (!position.ok()) {
      ++bad_packets_;
      return Unparsable(where + position.status().message());
    }
    packet.kind = VelodynePacket::Kind::kPosition;
    packet.position = std::move(*position);
    ++position_packets_;
  }
  return packet;
}

Result<std::optional<VelodynePacket>> VelodynePcapReader::NextPacket() {
  using Packet = std::optional<VelodynePacket>;
  while (true) {
    if (framing_error_) return *framing_error_;
    if (offset_ == file_size_) return Packet();
    Record record;
    if (Status s = ReadRecord(&record); !s.ok()) return s;
    Datagram datagram;
    if (!FindDatagram(record, &datagram) ||
        (datagram.port != options_.data_port && datagram.port != options_.position_port)) {
      ++skipped_records_;  // not VLP-16 traffic
      continue;
    }
    Result<VelodynePacket> packet = DecodeDatagram(record, datagram);
    if (!packet.ok()) return packet.status();
    return Packet(std::move(*packet));
  }
}

Result<std::optional<LidarScan>> VelodynePcapReader::NextScan() {
  using Scan = std::optional<LidarScan>;
  constexpr int kPointsPerBlock = 2 * Vlp16::kLasers;
  while (true) {
    // Revolutions whose points were all no-returns are not worth a scan.
    while (!ready_.empty() && ready_.front().points.empty()) ready_.pop_front();
    if (!ready_.empty()) {
      LidarScan scan = std::move(ready_.front());
      ready_.pop_front();
      return Scan(std::move(scan));
    }
    if (end_of_file_) {
      if (pending_.points.empty()) return Scan();
      LidarScan scan = std::move(pending_);
      pending_ = LidarScan();
      return Scan(std::move(scan));
    }
    Result<std::optional<VelodynePacket>> packet = NextPacket();
    if (!packet.ok()) return packet.status();
    if (!packet->has_value()) {
      end_of_file_ = true;
      continue;
    }
    if ((*packet)->kind != VelodynePacket::Kind::kData) continue;
    const VelodyneDataPacket& data = (*packet)->data;
    // In dual mode the second block of a pair repeats the first block's firings: its points go
    // to the revolution the same firing of the first block went to, so a wrap splits only once.
    const bool dual = data.mode == VelodyneReturnMode::kDual;
    int wrap_index = -1;   // where in the pair's first block the azimuth wrapped
    bool counted = false;  // this packet is counted in pending_.packets
    for (size_t i = 0; i < data.points.size(); ++i) {
      const LidarPoint& point = data.points[i];
      const int block = static_cast<int>(i) / kPointsPerBlock;
      const int within = static_cast<int>(i) % kPointsPerBlock;
      LidarScan* scan = &pending_;
      if (dual && block % 2 == 1) {
        if (within < wrap_index) scan = &ready_.back();
      } else {
        if (within == 0) wrap_index = -1;
        if (last_azimuth_deg_ >= 0 && point.azimuth_deg + 180.0f < last_azimuth_deg_) {
          ready_.push_back(std::move(pending_));
          pending_ = LidarScan();
          wrap_index = within;
          counted = false;
          scan = &pending_;
        }
        last_azimuth_deg_ = point.azimuth_deg;
        if (!counted) {
          ++pending_.packets;
          counted = true;
        }
      }
      if (point.range_m <= 0 && !options_.keep_no_returns) continue;
      if (scan->points.empty()) scan->stamp_ns = point.stamp_ns;
      scan->end_stamp_ns = std::max(scan->end_stamp_ns, point.stamp_ns);
      scan->points.push_back(point);
    }
  }
}

}  // namespace paintbrush::client
