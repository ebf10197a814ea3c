#include "client/datasets/lidar_dataset.h"

#include <bit>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "client/sim/sim_proto.h"
#include "common/frame_codec.h"

namespace paintbrush::client::sim {
namespace {

static_assert(std::endian::native == std::endian::little, "PLY files are written little-endian");

constexpr char kPlyHeaderHead[] =
    "ply\nformat binary_little_endian 1.0\n"
    "comment paintbrush simulated VLP-16 scan, sensor frame S\n";
constexpr char kPlyHeaderTail[] =
    "property float x\nproperty float y\nproperty float z\nproperty float range\n"
    "property float azimuth\nproperty float elevation\nproperty float intensity\n"
    "property uchar ring\nproperty uchar laser_id\nproperty uchar class_id\n"
    "property ushort object_id\nproperty uint time_offset_ns\nend_header\n";
constexpr size_t kRecordBytes = 7 * 4 + 3 + 2 + 4;

std::string PlyHeader(size_t points) {
  return std::string(kPlyHeaderHead) + "element vertex " + std::to_string(points) + "\n" +
         kPlyHeaderTail;
}

template <typename T>
void Put(char** out, T value) {
  std::memcpy(*out, &value, sizeof(T));
  *out += sizeof(T);
}
template <typename T>
T Take(const char** in) {
  T value;
  std::memcpy(&value, *in, sizeof(T));
  *in += sizeof(T);
  return value;
}

std::string ScanFile(uint64_t index) {
  char name[64];
  std::snprintf(name, sizeof(name), "scans/%06llu.ply", static_cast<unsigned long long>(index));
  return name;
}

}  // namespace

Result<std::unique_ptr<LidarDatasetWriter>> LidarDatasetWriter::Open(
    const std::string& dir, const std::string& world_name, uint32_t seed, const World& world,
    const LidarSimOptions& options) {
  if (Status s = CreateDatasetFolder(dir, {"scans"}); !s.ok()) return s;
  auto writer = std::unique_ptr<LidarDatasetWriter>(new LidarDatasetWriter());
  writer->dir_ = dir;
  proto::SimLidarManifest& m = writer->manifest_;
  m.set_world(world_name);
  m.set_seed(seed);
  m.set_azimuth_step_deg(options.azimuth_step_deg);
  m.set_rate_hz(options.rate_hz);
  m.set_range_noise_m(options.range_noise_m);
  m.set_max_range_m(options.max_range_m);
  m.set_mount_height_m(options.mount_height_m);
  ExportClasses(world, m.mutable_classes());
  return writer;
}

Status LidarDatasetWriter::Add(
    const SimLidarScan& scan, const google::protobuf::RepeatedPtrField<proto::SimObject>& objects) {
  const std::vector<LidarPoint>& points = scan.scan.points;
  if (scan.class_id.size() != points.size() || scan.object_id.size() != points.size()) {
    return Status(StatusCode::kInvalidArgument, "lidar scan: ground truth and points disagree");
  }
  proto::SimLidarScanRecord* r = manifest_.add_scans();
  r->set_index(scan.scan_index);
  r->set_stamp_ns(scan.scan.stamp_ns);
  r->set_end_stamp_ns(scan.scan.end_stamp_ns);
  r->set_packets(scan.scan.packets);
  *r->mutable_t_w_s() = PoseToProto(scan.T_W_S);
  r->set_points(ScanFile(scan.scan_index));
  r->set_point_count(static_cast<uint32_t>(points.size()));
  *r->mutable_objects() = objects;

  const std::string header = PlyHeader(points.size());
  std::string bytes(header.size() + points.size() * kRecordBytes, '\0');
  std::memcpy(bytes.data(), header.data(), header.size());
  char* out = bytes.data() + header.size();
  for (size_t k = 0; k < points.size(); ++k) {
    const LidarPoint& p = points[k];
    for (int c = 0; c < 3; ++c) Put<float>(&out, p.p_S[c]);
    Put<float>(&out, p.range_m);
    Put<float>(&out, p.azimuth_deg);
    Put<float>(&out, p.elevation_deg);
    Put<float>(&out, p.intensity);
    Put<uint8_t>(&out, p.ring);
    Put<uint8_t>(&out, p.laser_id);
    Put<uint8_t>(&out, scan.class_id[k]);
    Put<uint16_t>(&out, scan.object_id[k]);
    Put<uint32_t>(&out, static_cast<uint32_t>(p.stamp_ns - scan.scan.stamp_ns));
  }
  const std::string path = dir_ + "/" + r->points();
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!file.good()) return Status(StatusCode::kInternal, "cannot write " + path);
  return Status::Ok();
}

Status LidarDatasetWriter::Finish() {
  return WriteTextAtomically(dir_ + "/manifest.pbtxt", manifest_);
}

Result<std::unique_ptr<LidarDatasetReader>> LidarDatasetReader::Open(const std::string& dir) {
  auto reader = std::unique_ptr<LidarDatasetReader>(new LidarDatasetReader());
  reader->dir_ = dir;
  const std::string path = dir + "/manifest.pbtxt";
  if (Status s = ReadManifest(dir, &reader->manifest_); !s.ok()) return s;
  for (const proto::SimLidarScanRecord& r : reader->manifest_.scans()) {
    if (Result<Eigen::Isometry3d> pose = PoseFromProto(r.t_w_s()); !pose.ok()) {
      return Status(StatusCode::kInvalidArgument,
                    path + ": scan " + std::to_string(r.index()) + ": " + pose.status().message());
    }
  }
  return reader;
}

Result<SimLidarScan> LidarDatasetReader::Scan(size_t i) const {
  if (i >= size()) {
    return Status(StatusCode::kNotFound,
                  dir_ + ": no scan " + std::to_string(i) + " (of " + std::to_string(size()) + ")");
  }
  const proto::SimLidarScanRecord& r = manifest_.scans(static_cast<int>(i));
  const std::string path = dir_ + "/" + r.points();
  std::ifstream file(path, std::ios::binary);
  if (!file) return Status(StatusCode::kNotFound, "missing point cloud " + path);
  std::stringstream buffer;
  buffer << file.rdbuf();
  const std::string bytes = buffer.str();
  const std::string header = PlyHeader(r.point_count());
  if (bytes.size() != header.size() + r.point_count() * kRecordBytes ||
      bytes.compare(0, header.size(), header) != 0) {
    return Status(StatusCode::kInvalidArgument, path + ": not a Paintbrush LiDAR PLY with " +
                                                    std::to_string(r.point_count()) + " points");
  }
  SimLidarScan scan;
  scan.scan_index = r.index();
  scan.T_W_S = *PoseFromProto(r.t_w_s());
  scan.scan.stamp_ns = r.stamp_ns();
  scan.scan.end_stamp_ns = r.end_stamp_ns();
  scan.scan.packets = r.packets();
  scan.scan.points.resize(r.point_count());
  scan.class_id.resize(r.point_count());
  scan.object_id.resize(r.point_count());
  const char* in = bytes.data() + header.size();
  for (size_t k = 0; k < r.point_count(); ++k) {
    LidarPoint& p = scan.scan.points[k];
    for (int c = 0; c < 3; ++c) p.p_S[c] = Take<float>(&in);
    p.range_m = Take<float>(&in);
    p.azimuth_deg = Take<float>(&in);
    p.elevation_deg = Take<float>(&in);
    p.intensity = Take<float>(&in);
    p.ring = Take<uint8_t>(&in);
    p.laser_id = Take<uint8_t>(&in);
    scan.class_id[k] = Take<uint8_t>(&in);
    scan.object_id[k] = Take<uint16_t>(&in);
    p.stamp_ns = r.stamp_ns() + Take<uint32_t>(&in);
  }
  return scan;
}

}  // namespace paintbrush::client::sim
