// The VLP-16 pcap decoder: on the shared real capture (skipped when absent), on packets and pcap
// files built byte by byte here (exact points, byte orders, link layers, dual return, wraps), and
// on truncated and corrupted copies of the capture (errors, never crashes).
#include "client/datasets/velodyne_pcap.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include "tests/temp_dir.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <set>

#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client {
namespace {

constexpr float kElevations[16] = {-15, 1, -13, 3, -11, 5, -9, 7, -7, 9, -5, 11, -3, 13, -1, 15};

// A fresh folder per test, removed at the end.
class TempDir : public paintbrush::testing::TempDir {
 public:
  TempDir() : paintbrush::testing::TempDir("velodyne_pcap_test") {}
};

std::vector<uint8_t> ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<uint8_t>(std::istreambuf_iterator<char>(in), {});
}

void WriteAll(const std::string& path, const std::vector<uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

void PutLe16(std::vector<uint8_t>& b, size_t at, uint16_t v) {
  b[at] = v & 0xFF;
  b[at + 1] = v >> 8;
}
void PutLe32(std::vector<uint8_t>& b, size_t at, uint32_t v) {
  for (int i = 0; i < 4; ++i) b[at + i] = (v >> (8 * i)) & 0xFF;
}
void AppendBe16(std::vector<uint8_t>& b, uint16_t v) {
  b.push_back(v >> 8);
  b.push_back(v & 0xFF);
}
void AppendU32(std::vector<uint8_t>& b, uint32_t v, bool big_endian) {
  for (int i = 0; i < 4; ++i) b.push_back((v >> (big_endian ? 24 - 8 * i : 8 * i)) & 0xFF);
}

// A data payload with block azimuths `azimuth[b]` (0.01°), distance 2 mm units = 100·b + 3·i + 1
// for the i-th return of block b (0 for i % 7 == 5: no return), reflectivity (b + i) % 256.
std::vector<uint8_t> DataPayload(const std::vector<uint16_t>& azimuth, uint32_t sensor_time_us,
                                 uint8_t mode = 0x37) {
  std::vector<uint8_t> p(1206, 0);
  for (int b = 0; b < 12; ++b) {
    p[b * 100] = 0xFF;  // block flag: the bytes FF EE
    p[b * 100 + 1] = 0xEE;
    PutLe16(p, b * 100 + 2, azimuth[b]);
    for (int i = 0; i < 32; ++i) {
      const size_t at = b * 100 + 4 + i * 3;
      PutLe16(p, at, i % 7 == 5 ? 0 : static_cast<uint16_t>(100 * b + 3 * i + 1));
      p[at + 2] = static_cast<uint8_t>((b + i) % 256);
    }
  }
  PutLe32(p, 1200, sensor_time_us);
  p[1204] = mode;
  p[1205] = 0x22;
  return p;
}

std::vector<uint16_t> Azimuths(int start, int step) {
  std::vector<uint16_t> a(12);
  for (int b = 0; b < 12; ++b) a[b] = static_cast<uint16_t>((start + step * b) % 36000);
  return a;
}

// Ethernet + IPv4 + UDP around `payload`, with optional 802.1Q tag.
std::vector<uint8_t> Frame(const std::vector<uint8_t>& payload, uint16_t port, bool vlan = false,
                           uint8_t protocol = 17) {
  std::vector<uint8_t> f(12, 0xAB);  // MAC addresses
  if (vlan) {
    AppendBe16(f, 0x8100);
    AppendBe16(f, 7);
  }
  AppendBe16(f, 0x0800);
  const uint16_t udp_length = static_cast<uint16_t>(8 + payload.size());
  f.push_back(0x45);
  f.push_back(0);
  AppendBe16(f, static_cast<uint16_t>(20 + udp_length));
  AppendBe16(f, 0);       // id
  AppendBe16(f, 0x4000);  // don't fragment
  f.push_back(64);
  f.push_back(protocol);
  AppendBe16(f, 0);  // checksum (not checked)
  for (uint8_t a : {192, 168, 1, 201, 255, 255, 255, 255}) f.push_back(a);
  AppendBe16(f, port);
  AppendBe16(f, port);
  AppendBe16(f, udp_length);
  AppendBe16(f, 0);
  f.insert(f.end(), payload.begin(), payload.end());
  return f;
}

// The global header of a classic pcap file: magic (microsecond or nanosecond stamps), version
// 2.4, zone 0, sigfigs 0, snap length 65535, link type 1 (Ethernet).
void AppendPcapHeader(std::vector<uint8_t>& file, bool big_endian, bool nanoseconds) {
  AppendU32(file, nanoseconds ? 0xA1B23C4D : 0xA1B2C3D4, big_endian);
  file.push_back(big_endian ? 0 : 2);
  file.push_back(big_endian ? 2 : 0);
  file.push_back(big_endian ? 0 : 4);
  file.push_back(big_endian ? 4 : 0);
  AppendU32(file, 0, big_endian);
  AppendU32(file, 0, big_endian);
  AppendU32(file, 65535, big_endian);
  AppendU32(file, 1, big_endian);
}

// Record i of a pcap file: captured 1.3 ms after record i − 1, from t = 1000 s; whole frame.
void AppendPcapRecord(std::vector<uint8_t>& file, size_t i, const std::vector<uint8_t>& frame,
                      bool big_endian, bool nanoseconds) {
  const uint64_t us = 1'000'000'000ull + 1300 * i;
  AppendU32(file, static_cast<uint32_t>(us / 1'000'000), big_endian);
  AppendU32(file, static_cast<uint32_t>(nanoseconds ? (us % 1'000'000) * 1000 : us % 1'000'000),
            big_endian);
  AppendU32(file, static_cast<uint32_t>(frame.size()), big_endian);
  AppendU32(file, static_cast<uint32_t>(frame.size()), big_endian);
  file.insert(file.end(), frame.begin(), frame.end());
}

// A classic pcap file of `frames` (Ethernet), one every 1.3 ms from t = 1000 s.
std::vector<uint8_t> Pcap(const std::vector<std::vector<uint8_t>>& frames, bool big_endian = false,
                          bool nanoseconds = false) {
  std::vector<uint8_t> file;
  AppendPcapHeader(file, big_endian, nanoseconds);
  for (size_t i = 0; i < frames.size(); ++i) {
    AppendPcapRecord(file, i, frames[i], big_endian, nanoseconds);
  }
  return file;
}

// Reads every packet; the status of the first error, or OK with the packet count.
struct ReadOutcome {
  Status status;
  int data = 0, position = 0;
  int errors = 0;
};
ReadOutcome ReadToEnd(const std::string& path) {
  ReadOutcome outcome;
  Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
  if (!reader.ok()) {
    outcome.status = reader.status();
    return outcome;
  }
  for (int guard = 0; guard < 100000; ++guard) {
    Result<std::optional<VelodynePacket>> packet = reader->NextPacket();
    if (!packet.ok()) {
      if (outcome.status.ok()) outcome.status = packet.status();
      // Framing errors are sticky: stop when the same error comes back.
      if (++outcome.errors > 200) break;
      continue;
    }
    if (!packet->has_value()) break;
    ((*packet)->kind == VelodynePacket::Kind::kData ? outcome.data : outcome.position)++;
  }
  return outcome;
}

// ---------------------------------------------------------------------------------------------
// The shared real capture.

TEST(VelodynePcap, DecodesEveryPacketOfTheSharedCapture) {
  SKIP_WITHOUT_VLP16(path);
  Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  const std::set<float> elevations(std::begin(kElevations), std::end(kElevations));
  int data = 0, position = 0, returns = 0, no_returns = 0, beyond_100m = 0;
  std::map<int, int> product_ids;
  float max_range = 0;
  int64_t last_stamp = 0;
  while (true) {
    Result<std::optional<VelodynePacket>> packet = reader->NextPacket();
    ASSERT_TRUE(packet.ok()) << packet.status().ToString();
    if (!packet->has_value()) break;
    if ((*packet)->kind == VelodynePacket::Kind::kPosition) {
      ++position;
      EXPECT_EQ((*packet)->position.nmea, "") << "this sensor had no GPS";
      continue;
    }
    ++data;
    const VelodyneDataPacket& p = (*packet)->data;
    EXPECT_EQ(p.mode, VelodyneReturnMode::kStrongest);
    ++product_ids[(*packet)->data.product_id];
    ASSERT_EQ(p.points.size(), 384u) << "12 blocks x 2 sequences x 16 lasers";
    for (size_t i = 0; i < p.points.size(); ++i) {
      const LidarPoint& point = p.points[i];
      EXPECT_EQ(point.laser_id, i % 16);
      EXPECT_EQ(point.elevation_deg, kElevations[i % 16]);
      EXPECT_TRUE(elevations.count(point.elevation_deg));
      EXPECT_EQ(kElevations[point.laser_id], -15.0f + 2.0f * point.ring) << "ring by elevation";
      EXPECT_GE(point.azimuth_deg, 0.0f);
      EXPECT_LT(point.azimuth_deg, 360.0f);
      EXPECT_GE(point.range_m, 0.0f);
      // The packet can say up to 65535 × 2 mm; the VLP-16 is specified to 100 m but does see a
      // little beyond (this capture has 2 returns at ~110 m).
      EXPECT_LE(point.range_m, 131.07f);
      beyond_100m += point.range_m > 100.0f;
      EXPECT_GE(point.intensity, 0.0f);
      EXPECT_LE(point.intensity, 255.0f);
      EXPECT_GE(point.stamp_ns, last_stamp) << "firing times increase";
      last_stamp = point.stamp_ns;
      if (point.range_m == 0) {
        ++no_returns;
        EXPECT_EQ(point.p_S.norm(), 0.0f);
        continue;
      }
      ++returns;
      max_range = std::max(max_range, point.range_m);
      EXPECT_NEAR(point.p_S.norm(), point.range_m, 1e-4f * point.range_m + 1e-5f);
      EXPECT_NEAR(std::asin(point.p_S.z() / point.range_m) * 180.0 / M_PI, point.elevation_deg,
                  1e-3);
      // x forward at azimuth 0, azimuth clockwise seen from above: y = −r cos ω sin α.
      const double alpha = std::atan2(-point.p_S.y(), point.p_S.x()) * 180.0 / M_PI;
      EXPECT_NEAR(std::remainder(alpha - point.azimuth_deg, 360.0), 0.0, 1e-2);
    }
  }
  EXPECT_EQ(data, 84);
  EXPECT_EQ(position, 16);
  // Early VLP-16 firmware: product id 0x21 (the manual says 0x22).
  EXPECT_EQ(product_ids, (std::map<int, int>{{0x21, 84}}));
  EXPECT_EQ(reader->data_packets(), 84u);
  EXPECT_EQ(reader->position_packets(), 16u);
  EXPECT_EQ(reader->skipped_records(), 0u);
  EXPECT_EQ(reader->bad_packets(), 0u);
  // Outdoors most beams see something; the upper ones often see sky.
  EXPECT_GT(returns, 0.5 * data * 384);
  EXPECT_GT(no_returns, 0);
  EXPECT_GT(max_range, 10.0f);
  EXPECT_LE(beyond_100m, 0.001 * returns);
  std::printf(
      "VLP-16 capture: %d data + %d position packets, %d returns, %d no-returns, "
      "max range %.2f m, %d returns beyond 100 m\n",
      data, position, returns, no_returns, max_range, beyond_100m);
}

TEST(VelodynePcap, SplitsTheSharedCaptureIntoRevolutions) {
  SKIP_WITHOUT_VLP16(path);
  Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  std::vector<LidarScan> scans;
  while (true) {
    Result<std::optional<LidarScan>> scan = reader->NextScan();
    ASSERT_TRUE(scan.ok()) << scan.status().ToString();
    if (!scan->has_value()) break;
    scans.push_back(std::move(**scan));
  }
  // About 1.1 revolutions starting at 250°: the end of one revolution, then most of the next.
  ASSERT_EQ(scans.size(), 2u);
  double swept_deg = 0, duration_s = 0;
  size_t points = 0;
  uint32_t packets = 0;
  for (const LidarScan& scan : scans) {
    ASSERT_FALSE(scan.points.empty());
    for (size_t i = 1; i < scan.points.size(); ++i) {
      ASSERT_GT(scan.points[i].azimuth_deg, scan.points[i - 1].azimuth_deg)
          << "point " << i << ": azimuths increase strictly within a revolution";
      ASSERT_GE(scan.points[i].stamp_ns, scan.points[i - 1].stamp_ns);
    }
    for (const LidarPoint& point : scan.points)
      EXPECT_GT(point.range_m, 0.0f) << "no-returns dropped";
    EXPECT_EQ(scan.stamp_ns, scan.points.front().stamp_ns);
    EXPECT_EQ(scan.end_stamp_ns, scan.points.back().stamp_ns);
    swept_deg += scan.points.back().azimuth_deg - scan.points.front().azimuth_deg;
    duration_s += (scan.end_stamp_ns - scan.stamp_ns) * 1e-9;
    points += scan.points.size();
    packets += scan.packets;
  }
  EXPECT_NEAR(scans[0].points.front().azimuth_deg, 250.35, 0.01);
  EXPECT_GT(scans[0].points.back().azimuth_deg, 359.0f);
  EXPECT_LT(scans[1].points.front().azimuth_deg, 1.0f);
  EXPECT_NEAR(scans[1].points.back().azimuth_deg, 291.2, 0.5);
  // 84 packets, one of which holds the wrap and so counts in both revolutions.
  EXPECT_EQ(packets, 85u);
  EXPECT_NEAR(swept_deg / 360.0, 1.11, 0.03);
  // 10 Hz: 3600°/s.
  EXPECT_NEAR(swept_deg / duration_s, 3600.0, 100.0);
  // The second revolution continues the first without a gap in time.
  const double gap_s = (scans[1].stamp_ns - scans[0].end_stamp_ns) * 1e-9;
  EXPECT_GT(gap_s, 0.0);
  EXPECT_LT(gap_s, 1e-3);
  std::printf("VLP-16 revolutions: %zu, %.1f° + %.1f° = %.3f rev, %zu points, %.1f deg/s\n",
              scans.size(),
              scans[0].points.back().azimuth_deg - scans[0].points.front().azimuth_deg,
              scans[1].points.back().azimuth_deg - scans[1].points.front().azimuth_deg,
              swept_deg / 360.0, points, swept_deg / duration_s);
}

TEST(VelodynePcap, KeepsNoReturnsWhenAsked) {
  SKIP_WITHOUT_VLP16(path);
  VelodynePcapOptions options;
  options.keep_no_returns = true;
  Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path, options);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  size_t points = 0;
  while (true) {
    Result<std::optional<LidarScan>> scan = reader->NextScan();
    ASSERT_TRUE(scan.ok()) << scan.status().ToString();
    if (!scan->has_value()) break;
    points += (*scan)->points.size();
  }
  EXPECT_EQ(points, 84u * 384u);
}

// ---------------------------------------------------------------------------------------------
// Packets built here.

TEST(VelodynePcap, DecodesASyntheticPacketToTheExpectedPoints) {
  // Blocks 0.40° apart from 359.00°, so the packet also crosses 360°.
  const std::vector<uint16_t> azimuth = Azimuths(35900, 40);
  const std::vector<uint8_t> payload = DataPayload(azimuth, 123456);
  const int64_t t0 = 5'000'000'000;
  Result<VelodyneDataPacket> packet = DecodeVlp16DataPayload(payload, t0);
  ASSERT_TRUE(packet.ok()) << packet.status().ToString();
  EXPECT_EQ(packet->sensor_time_us, 123456u);
  EXPECT_EQ(packet->mode, VelodyneReturnMode::kStrongest);
  ASSERT_EQ(packet->points.size(), 384u);
  for (int b = 0; b < 12; ++b) {
    for (int i = 0; i < 32; ++i) {
      const LidarPoint& point = packet->points[b * 32 + i];
      const int laser = i % 16, sequence = i / 16;
      const uint16_t raw = i % 7 == 5 ? 0 : static_cast<uint16_t>(100 * b + 3 * i + 1);
      const double offset_us = sequence * 55.296 + laser * 2.304;
      // Every block here is 40 centidegrees after the previous one (the last extrapolates).
      const double azimuth_deg =
          std::fmod((azimuth[b] + 40.0 * offset_us / 110.592) / 100.0, 360.0);
      const double omega = kElevations[laser] * M_PI / 180.0;
      const double alpha = azimuth_deg * M_PI / 180.0;
      const double r = raw * 0.002;
      SCOPED_TRACE("block " + std::to_string(b) + " return " + std::to_string(i));
      EXPECT_EQ(point.laser_id, laser);
      EXPECT_EQ(point.ring, (laser % 2 == 0) ? laser / 2 : 8 + laser / 2);
      EXPECT_EQ(point.elevation_deg, kElevations[laser]);
      EXPECT_FLOAT_EQ(point.range_m, static_cast<float>(r));
      EXPECT_NEAR(point.azimuth_deg, azimuth_deg, 1e-4);
      EXPECT_EQ(point.intensity, static_cast<float>((b + i) % 256));
      EXPECT_FALSE(point.last_return);
      EXPECT_EQ(point.stamp_ns, t0 + b * 110592 + sequence * 55296 + laser * 2304);
      EXPECT_NEAR(point.p_S.x(), r * std::cos(omega) * std::cos(alpha), 1e-5);
      EXPECT_NEAR(point.p_S.y(), -r * std::cos(omega) * std::sin(alpha), 1e-5);
      EXPECT_NEAR(point.p_S.z(), r * std::sin(omega), 1e-5);
    }
  }
  // Spot checks by hand: block 0, laser 0 at 359.00°, 1 × 2 mm, −15°.
  EXPECT_FLOAT_EQ(packet->points[0].azimuth_deg, 359.0f);
  EXPECT_FLOAT_EQ(packet->points[0].range_m, 0.002f);
  // Block 3 (360.20° → 0.20°), second sequence, laser 0: 0.20 + 0.40·55.296/110.592 = 0.40°.
  EXPECT_NEAR(packet->points[3 * 32 + 16].azimuth_deg, 0.40, 1e-5);
}

TEST(VelodynePcap, DualReturnPairsShareTheirFiring) {
  // Pairs of blocks with the same azimuth: 100.00°, 100.40°, ...
  std::vector<uint16_t> azimuth(12);
  for (int b = 0; b < 12; ++b) azimuth[b] = static_cast<uint16_t>(10000 + 40 * (b / 2));
  Result<VelodyneDataPacket> packet = DecodeVlp16DataPayload(DataPayload(azimuth, 0, 0x39), 0);
  ASSERT_TRUE(packet.ok()) << packet.status().ToString();
  EXPECT_EQ(packet->mode, VelodyneReturnMode::kDual);
  ASSERT_EQ(packet->points.size(), 384u);
  for (int b = 0; b < 12; ++b) {
    for (int i = 0; i < 32; ++i) {
      const LidarPoint& point = packet->points[b * 32 + i];
      const LidarPoint& first = packet->points[(b - b % 2) * 32 + i];
      EXPECT_EQ(point.last_return, b % 2 == 0);
      EXPECT_EQ(point.azimuth_deg, first.azimuth_deg) << "same firing, same azimuth";
      EXPECT_EQ(point.stamp_ns, first.stamp_ns);
      const double offset_us = (i / 16) * 55.296 + (i % 16) * 2.304;
      EXPECT_NEAR(point.azimuth_deg, (azimuth[b] + 40.0 * offset_us / 110.592) / 100.0, 1e-4);
      EXPECT_EQ(point.stamp_ns, (b / 2) * 110592 + (i / 16) * 55296 + (i % 16) * 2304);
    }
  }
}

TEST(VelodynePcap, RefusesCorruptPayloadsNamingTheByte) {
  const std::vector<uint8_t> good = DataPayload(Azimuths(0, 40), 0);
  struct Case {
    size_t at;
    uint8_t value;
    std::string expected;
  };
  for (const Case& c : {Case{300, 0x00, "payload byte 300: block 3"},
                        Case{503, 0x8D, "payload byte 502: block 5 azimuth"},  // 0x8D.. ≥ 36000
                        Case{1205, 0x28, "payload byte 1205: product id 0x28"},
                        Case{1204, 0x40, "payload byte 1204: return mode 0x40"},
                        Case{1203, 0xFF, "payload byte 1200: timestamp"}}) {
    std::vector<uint8_t> bad = good;
    bad[c.at] = c.value;
    Result<VelodyneDataPacket> packet = DecodeVlp16DataPayload(bad, 0);
    ASSERT_FALSE(packet.ok()) << "byte " << c.at;
    EXPECT_EQ(packet.status().code(), StatusCode::kUnparsablePayload);
    EXPECT_NE(packet.status().message().find(c.expected), std::string::npos)
        << packet.status().message();
  }
  for (size_t size : {0u, 100u, 1205u, 1207u}) {
    std::vector<uint8_t> bad(good.begin(), good.begin() + std::min(size, good.size()));
    bad.resize(size, 0);
    Result<VelodyneDataPacket> packet = DecodeVlp16DataPayload(bad, 0);
    ASSERT_FALSE(packet.ok());
    EXPECT_EQ(packet.status().code(), StatusCode::kUnparsablePayload);
    EXPECT_NE(packet.status().message().find("expected 1206"), std::string::npos);
  }
}

TEST(VelodynePcap, ParsesPositionPackets) {
  std::vector<uint8_t> payload(512, 0);
  PutLe32(payload, 198, 777);
  const std::string nmea = "$GPRMC,123519,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W*6A";
  std::copy(nmea.begin(), nmea.end(), payload.begin() + 206);
  payload[206 + nmea.size()] = '\r';
  Result<VelodynePositionPacket> packet = DecodeVlp16PositionPayload(payload);
  ASSERT_TRUE(packet.ok()) << packet.status().ToString();
  EXPECT_EQ(packet->sensor_time_us, 777u);
  EXPECT_EQ(packet->nmea, nmea);
  payload[210] = 0x01;
  EXPECT_EQ(DecodeVlp16PositionPayload(payload).status().code(), StatusCode::kUnparsablePayload);
  EXPECT_EQ(DecodeVlp16PositionPayload(std::vector<uint8_t>(100)).status().code(),
            StatusCode::kUnparsablePayload);
}

TEST(VelodynePcap, ReadsSyntheticCapturesInEveryByteOrderAndSkipsOtherTraffic) {
  TempDir dir;
  std::vector<std::vector<uint8_t>> frames;
  frames.push_back(Frame(DataPayload(Azimuths(1000, 40), 1000), 2368));
  frames.push_back(Frame(std::vector<uint8_t>(64, 1), 2368, false, 6));  // TCP
  frames.push_back(Frame(std::vector<uint8_t>(64, 1), 53));              // DNS
  frames.push_back(Frame(std::vector<uint8_t>(512, 0), 8308, true));     // position, VLAN
  frames.push_back(Frame(DataPayload(Azimuths(1480, 40), 2327), 2368, true));
  std::vector<uint8_t> arp(42, 0);
  arp[12] = 0x08;
  arp[13] = 0x06;
  frames.push_back(arp);
  for (bool big_endian : {false, true}) {
    for (bool nanoseconds : {false, true}) {
      SCOPED_TRACE(std::string(big_endian ? "big" : "little") + " endian, " +
                   (nanoseconds ? "ns" : "µs"));
      const std::string path = dir.File("synthetic.pcap");
      WriteAll(path, Pcap(frames, big_endian, nanoseconds));
      Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
      ASSERT_TRUE(reader.ok()) << reader.status().ToString();
      std::vector<VelodynePacket> packets;
      while (true) {
        Result<std::optional<VelodynePacket>> packet = reader->NextPacket();
        ASSERT_TRUE(packet.ok()) << packet.status().ToString();
        if (!packet->has_value()) break;
        packets.push_back(std::move(**packet));
      }
      ASSERT_EQ(packets.size(), 3u);
      EXPECT_EQ(packets[0].kind, VelodynePacket::Kind::kData);
      EXPECT_EQ(packets[1].kind, VelodynePacket::Kind::kPosition);
      EXPECT_EQ(packets[2].kind, VelodynePacket::Kind::kData);
      EXPECT_EQ(reader->skipped_records(), 3u);
      EXPECT_EQ(packets[0].file_offset, 24u);
      // Capture times: 1000 s, then + 1.3 ms per record.
      EXPECT_EQ(packets[0].capture_stamp_ns, 1'000'000'000'000ll);
      EXPECT_EQ(packets[2].capture_stamp_ns, 1'000'000'000'000ll + 4 * 1'300'000);
      // Firing times: anchored to the first capture, then the sensor clock (1327 µs later).
      EXPECT_EQ(packets[0].data.points[0].stamp_ns, 1'000'000'000'000ll);
      EXPECT_EQ(packets[2].data.points[0].stamp_ns, 1'000'000'000'000ll + 1'327'000);
      EXPECT_FLOAT_EQ(packets[2].data.points[0].azimuth_deg, 14.8f);
    }
  }
}

TEST(VelodynePcap, UnwrapsTheSensorClockAcrossTheHour) {
  TempDir dir;
  const uint32_t hour = 3'600'000'000u;
  std::vector<std::vector<uint8_t>> frames = {
      Frame(DataPayload(Azimuths(0, 40), hour - 1000), 2368),
      Frame(DataPayload(Azimuths(480, 40), 327), 2368)};
  const std::string path = dir.File("hour.pcap");
  WriteAll(path, Pcap(frames));
  Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  Result<std::optional<VelodynePacket>> first = reader->NextPacket();
  Result<std::optional<VelodynePacket>> second = reader->NextPacket();
  ASSERT_TRUE(first.ok() && first->has_value() && second.ok() && second->has_value());
  EXPECT_EQ((*second)->data.points[0].stamp_ns - (*first)->data.points[0].stamp_ns, 1'327'000);
}

TEST(VelodynePcap, StartsARevolutionExactlyWhereTheAzimuthWraps) {
  TempDir dir;
  // Three packets of 12 blocks 0.40° apart from 355.00°: the wrap is in the middle packet,
  // between block 0 (359.80°, second sequence reaching 359.99°) and block 1 (0.20°).
  std::vector<std::vector<uint8_t>> frames;
  for (int p = 0; p < 3; ++p) {
    frames.push_back(Frame(DataPayload(Azimuths(35500 + 480 * p, 40), 1327u * p), 2368));
  }
  for (bool dual : {false, true}) {
    SCOPED_TRACE(dual ? "dual" : "strongest");
    if (dual) {
      // Same sweep with pairs of blocks: 12 blocks cover 6 firings, 0.40° apart.
      frames.clear();
      for (int p = 0; p < 6; ++p) {
        std::vector<uint16_t> azimuth(12);
        for (int b = 0; b < 12; ++b) azimuth[b] = (35500 + 240 * p + 40 * (b / 2)) % 36000;
        frames.push_back(Frame(DataPayload(azimuth, 664u * p, 0x39), 2368));
      }
    }
    const std::string path = dir.File("wrap.pcap");
    WriteAll(path, Pcap(frames));
    VelodynePcapOptions options;
    options.keep_no_returns = true;
    Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path, options);
    ASSERT_TRUE(reader.ok()) << reader.status().ToString();
    std::vector<LidarScan> scans;
    while (true) {
      Result<std::optional<LidarScan>> scan = reader->NextScan();
      ASSERT_TRUE(scan.ok()) << scan.status().ToString();
      if (!scan->has_value()) break;
      scans.push_back(std::move(**scan));
    }
    ASSERT_EQ(scans.size(), 2u);
    // Firing k is at 355.00° + 0.40°·k: firing 12 starts at 359.80° and its second sequence at
    // 360.00°, where the split is.
    EXPECT_EQ(scans[0].points.size() + scans[1].points.size(), frames.size() * 384u);
    EXPECT_GT(scans[0].points.back().azimuth_deg, 359.5f);
    EXPECT_LT(scans[1].points.front().azimuth_deg, 0.5f);
    for (const LidarScan& scan : scans) {
      for (size_t i = 1; i < scan.points.size(); ++i) {
        if (scan.points[i].last_return != scan.points[i - 1].last_return) continue;
        ASSERT_GE(scan.points[i].azimuth_deg, scan.points[i - 1].azimuth_deg) << i;
      }
      for (const LidarPoint& point : scan.points) {
        const bool before = point.azimuth_deg > 180;
        EXPECT_EQ(before, &scan == &scans[0]) << point.azimuth_deg;
      }
    }
    EXPECT_EQ(scans[0].packets + scans[1].packets, frames.size() + 1);
  }
}

// ---------------------------------------------------------------------------------------------
// Bad files.

TEST(VelodynePcap, MissingAndForeignFilesGiveClearErrors) {
  TempDir dir;
  Result<VelodynePcapReader> missing = VelodynePcapReader::Open(dir.File("nope.pcap"));
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("nope.pcap"), std::string::npos);

  WriteAll(dir.File("text.pcap"), std::vector<uint8_t>(100, 'x'));
  Result<VelodynePcapReader> text = VelodynePcapReader::Open(dir.File("text.pcap"));
  EXPECT_EQ(text.status().code(), StatusCode::kUnparsablePayload);
  EXPECT_NE(text.status().message().find("byte offset 0"), std::string::npos);

  WriteAll(dir.File("ng.pcap"),
           {0x0A, 0x0D, 0x0D, 0x0A, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0});
  Result<VelodynePcapReader> ng = VelodynePcapReader::Open(dir.File("ng.pcap"));
  EXPECT_EQ(ng.status().code(), StatusCode::kUnparsablePayload);
  EXPECT_NE(ng.status().message().find("editcap"), std::string::npos) << ng.status().message();

  WriteAll(dir.File("short.pcap"), {0xD4, 0xC3, 0xB2, 0xA1, 2, 0});
  EXPECT_EQ(VelodynePcapReader::Open(dir.File("short.pcap")).status().code(),
            StatusCode::kUnparsablePayload);

  std::vector<uint8_t> wifi = Pcap({});
  wifi[20] = 105;  // IEEE 802.11
  WriteAll(dir.File("wifi.pcap"), wifi);
  Result<VelodynePcapReader> w = VelodynePcapReader::Open(dir.File("wifi.pcap"));
  EXPECT_EQ(w.status().code(), StatusCode::kUnparsablePayload);
  EXPECT_NE(w.status().message().find("link type 105"), std::string::npos);
}

TEST(VelodynePcap, TruncatedCopiesOfTheCaptureGiveErrorsNotCrashes) {
  SKIP_WITHOUT_VLP16(path);
  const std::vector<uint8_t> bytes = ReadAll(path);
  ASSERT_EQ(bytes.size(), 115320u);
  // Record boundaries: 24, then 16 + 1248 (data) or 16 + 554 (position).
  std::vector<size_t> boundaries = {24};
  for (size_t at = 24; at + 16 <= bytes.size();) {
    const uint32_t captured = bytes[at + 8] | (bytes[at + 9] << 8) | (bytes[at + 10] << 16) |
                              (static_cast<uint32_t>(bytes[at + 11]) << 24);
    at += 16 + captured;
    boundaries.push_back(at);
  }
  ASSERT_EQ(boundaries.back(), bytes.size());
  ASSERT_EQ(boundaries.size(), 101u) << "100 records";

  TempDir dir;
  std::mt19937 random(7);
  std::vector<size_t> cuts = {0, 1, 4, 23, 25, 39, 40, 41, 1288, 1289, bytes.size() - 1};
  for (int i = 0; i < 60; ++i) cuts.push_back(random() % bytes.size());
  const std::string copy = dir.File("truncated.pcap");
  for (size_t cut : cuts) {
    SCOPED_TRACE("cut at " + std::to_string(cut));
    WriteAll(copy, std::vector<uint8_t>(bytes.begin(), bytes.begin() + cut));
    const ReadOutcome outcome = ReadToEnd(copy);
    const bool at_boundary = std::binary_search(boundaries.begin(), boundaries.end(), cut);
    if (at_boundary) {
      EXPECT_TRUE(outcome.status.ok()) << outcome.status.ToString();
      continue;
    }
    ASSERT_FALSE(outcome.status.ok());
    EXPECT_EQ(outcome.status.code(), StatusCode::kUnparsablePayload);
    EXPECT_NE(outcome.status.message().find("byte offset"), std::string::npos)
        << outcome.status.message();
    if (cut >= 24) {
      // The records before the cut were all read.
      const size_t complete =
          std::upper_bound(boundaries.begin(), boundaries.end(), cut) - boundaries.begin() - 1;
      EXPECT_EQ(outcome.data + outcome.position, static_cast<int>(complete));
      EXPECT_NE(
          outcome.status.message().find("byte offset " + std::to_string(boundaries[complete])),
          std::string::npos)
          << outcome.status.message();
    }
  }
}

TEST(VelodynePcap, CorruptedCopiesOfTheCaptureGiveErrorsNotCrashes) {
  SKIP_WITHOUT_VLP16(path);
  const std::vector<uint8_t> bytes = ReadAll(path);
  TempDir dir;
  const std::string copy = dir.File("corrupt.pcap");

  // One bad block flag in the third record (a data packet): that packet is refused, naming the
  // record, and the reader goes on with the rest of the file.
  {
    std::vector<uint8_t> bad = bytes;
    const size_t third = 24 + 2 * (16 + 1248);
    const size_t payload = third + 16 + 42;
    bad[payload + 500] = 0x12;  // block 5's flag
    WriteAll(copy, bad);
    Result<VelodynePcapReader> reader = VelodynePcapReader::Open(copy);
    ASSERT_TRUE(reader.ok());
    int good = 0;
    std::vector<Status> errors;
    while (true) {
      Result<std::optional<VelodynePacket>> packet = reader->NextPacket();
      if (!packet.ok()) {
        errors.push_back(packet.status());
        continue;
      }
      if (!packet->has_value()) break;
      ++good;
    }
    ASSERT_EQ(errors.size(), 1u);
    EXPECT_EQ(errors[0].code(), StatusCode::kUnparsablePayload);
    EXPECT_NE(errors[0].message().find("record at byte offset " + std::to_string(third)),
              std::string::npos)
        << errors[0].message();
    EXPECT_NE(errors[0].message().find("payload byte 500: block 5"), std::string::npos)
        << errors[0].message();
    EXPECT_EQ(good, 99);
    EXPECT_EQ(reader->bad_packets(), 1u);
  }

  // An impossible record length: the framing is lost, the error is sticky.
  {
    std::vector<uint8_t> bad = bytes;
    const size_t second = 24 + 16 + 1248;
    bad[second + 11] = 0x7F;
    WriteAll(copy, bad);
    const ReadOutcome outcome = ReadToEnd(copy);
    EXPECT_EQ(outcome.status.code(), StatusCode::kUnparsablePayload);
    EXPECT_NE(outcome.status.message().find("record at byte offset " + std::to_string(second)),
              std::string::npos)
        << outcome.status.message();
    EXPECT_EQ(outcome.data, 1);
  }

  // Random damage: any outcome but a crash; every error is UNPARSABLE_PAYLOAD with an offset.
  std::mt19937 random(11);
  for (int trial = 0; trial < 40; ++trial) {
    std::vector<uint8_t> bad = bytes;
    const int flips = 1 + trial % 8;
    for (int f = 0; f < flips; ++f) bad[24 + random() % (bad.size() - 24)] = random() & 0xFF;
    WriteAll(copy, bad);
    Result<VelodynePcapReader> reader = VelodynePcapReader::Open(copy);
    ASSERT_TRUE(reader.ok());
    for (int calls = 0; calls < 400; ++calls) {
      Result<std::optional<LidarScan>> scan = reader->NextScan();
      if (!scan.ok()) {
        EXPECT_EQ(scan.status().code(), StatusCode::kUnparsablePayload);
        EXPECT_NE(scan.status().message().find("byte offset"), std::string::npos);
        continue;
      }
      if (!scan->has_value()) break;
      for (const LidarPoint& point : (*scan)->points) {
        ASSERT_TRUE(std::isfinite(point.range_m) && point.p_S.allFinite());
        ASSERT_GE(point.azimuth_deg, 0.0f);
        ASSERT_LT(point.azimuth_deg, 360.0f);
      }
    }
  }
}

}  // namespace
}  // namespace paintbrush::client
