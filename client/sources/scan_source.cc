#include "client/sources/scan_source.h"

#include <algorithm>
#include <array>

#include "client/datasets/velodyne_pcap.h"
#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "common/frame_codec.h"
#include "common/options.h"

namespace paintbrush::client::sources {
namespace {

// The simulated office's robot: its VLP-16 (0.2° steps at 10 Hz, as the real sensor, deskewed)
// on the office loop, the office rebuilt at each scan's time (walking people move); the pose is
// the truth.
class OfficeLidarSource : public ScanSource {
 public:
  static Result<std::unique_ptr<ScanSource>> Create(const proto::SourceOptions& options) {
    sim::LidarSimOptions lidar_options;
    lidar_options.motion = sim::LidarMotion::kDeskewed;
    Result<sim::LidarSimulator> lidar = sim::LidarSimulator::Create(lidar_options);
    if (!lidar.ok()) return lidar.status();
    const uint32_t seed = options.seed();
    Result<sim::RobotTrajectory> robot = sim::RobotTrajectory::Create(sim::OfficeRobotPath(seed));
    if (!robot.ok()) return robot.status();
    return std::unique_ptr<ScanSource>(
        new OfficeLidarSource(options, std::move(lidar).value(), std::move(robot).value()));
  }

  std::string Describe() const override {
    return "office_lidar seed=" + std::to_string(seed_) + " VLP-16 10 Hz 0.2 deg" +
           (last_ > 0 ? " scans " + std::to_string(next_) + ".." + std::to_string(last_ - 1)
                      : std::string(" endless"));
  }
  bool HasNext() const override { return last_ == 0 || next_ < last_; }
  Result<ScanFrame> Next() override {
    if (!HasNext()) return Status(StatusCode::kNotFound, "office_lidar: no scans left");
    const sim::OfficeScene scene = sim::BuildOfficeScene(seed_, lidar_.ScanStartS(next_));
    sim::SimLidarScan simulated = lidar_.Scan(scene.world, robot_, next_, seed_);
    ScanFrame out;
    out.index = next_++;
    out.scan = std::move(simulated.scan);
    out.T_W_S = simulated.T_W_S;
    out.sensor_height_m = static_cast<float>(lidar_.options().mount_height_m);
    return out;
  }

 private:
  OfficeLidarSource(const proto::SourceOptions& options, sim::LidarSimulator lidar,
                    sim::RobotTrajectory robot)
      : seed_(options.seed()),
        lidar_(std::move(lidar)),
        robot_(std::move(robot)),
        next_(static_cast<uint64_t>(options.first_frame())),
        last_(options.max_frames() > 0 ? next_ + options.max_frames() : 0) {}

  const uint32_t seed_;
  const sim::LidarSimulator lidar_;
  const sim::RobotTrajectory robot_;
  uint64_t next_;
  const uint64_t last_;  // one past the last scan; 0: endless
};

// A VLP-16 recording (dataset_dir: the pcap file, under PAINTBRUSH_DATA unless absolute) at the
// configured sensor pose (identity when unset).
class PcapScanSource : public ScanSource {
 public:
  static Result<std::unique_ptr<ScanSource>> Create(const proto::SourceOptions& options) {
    Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
    if (options.has_sensor_pose()) {
      Result<Eigen::Isometry3d> pose = PoseFromProto(options.sensor_pose());
      if (!pose.ok()) {
        return Status(StatusCode::kInvalidArgument,
                      "source.sensor_pose: " + pose.status().message());
      }
      T_W_S = *pose;
    }
    const std::string path = DataPath(options.dataset_dir());
    Result<VelodynePcapReader> reader = VelodynePcapReader::Open(path);
    if (!reader.ok()) return reader.status();
    std::unique_ptr<PcapScanSource> source(
        new PcapScanSource(options, path, std::move(reader).value(), T_W_S));
    if (Status s = source->ReadAhead(); !s.ok()) return s;
    for (int i = 0; i < options.first_frame() && source->HasNext(); ++i) {
      if (Result<ScanFrame> skipped = source->Next(); !skipped.ok()) return skipped.status();
    }
    return std::unique_ptr<ScanSource>(std::move(source));
  }

  std::string Describe() const override {
    return "pcap " + path_ + " VLP-16 recording, sensor " + std::to_string(sensor_height_m_) +
           " m above the floor";
  }
  bool HasNext() const override {
    return pending_.has_value() && (max_ == 0 || given_ < static_cast<uint64_t>(max_));
  }
  Result<ScanFrame> Next() override {
    if (!HasNext()) return Status(StatusCode::kNotFound, "pcap: no scans left in " + path_);
    ScanFrame out;
    out.index = index_++;
    out.scan = std::move(*pending_);
    out.T_W_S = T_W_S_;
    out.sensor_height_m = sensor_height_m_;
    ++given_;
    if (Status s = ReadAhead(); !s.ok()) return s;
    return out;
  }

 private:
  PcapScanSource(const proto::SourceOptions& options, std::string path, VelodynePcapReader reader,
                 const Eigen::Isometry3d& T_W_S)
      : path_(std::move(path)),
        reader_(std::move(reader)),
        T_W_S_(T_W_S),
        sensor_height_m_(static_cast<float>(options.sensor_height_m())),
        max_(options.max_frames()) {}

  // The next revolution into pending_ (nullopt at the end), so that HasNext knows.
  Status ReadAhead() {
    Result<std::optional<LidarScan>> scan = reader_.NextScan();
    if (!scan.ok()) return Status(scan.status().code(), "pcap: " + scan.status().message());
    pending_ = std::move(scan).value();
    return Status::Ok();
  }

  const std::string path_;
  VelodynePcapReader reader_;
  const Eigen::Isometry3d T_W_S_;
  const float sensor_height_m_;
  const int max_;
  std::optional<LidarScan> pending_;
  uint64_t index_ = 0, given_ = 0;
};

constexpr std::array kScanKinds = {
    ScanSourceKind{"office_lidar",
                   "the simulated office's robot: a VLP-16 on the office loop, true poses",
                   &OfficeLidarSource::Create},
    ScanSourceKind{"pcap", "a VLP-16 pcap recording (dataset_dir: the file) at source.sensor_pose",
                   &PcapScanSource::Create},
};

std::string KnownScanKinds() {
  std::string text;
  for (const ScanSourceKind& kind : kScanKinds) {
    text += (text.empty() ? "" : ", ") + std::string(kind.name);
  }
  return text;
}

}  // namespace

std::span<const ScanSourceKind> ScanSourceKinds() { return kScanKinds; }

std::string ScanSourceKindsHelp(std::string_view indent) {
  std::string text;
  for (const ScanSourceKind& kind : kScanKinds) {
    if (!text.empty()) text += "\n";
    text += std::string(indent) + std::string(kind.name) + "  " + std::string(kind.description);
  }
  return text;
}

Status CheckScanSourceKind(const proto::SourceOptions& options) {
  for (const ScanSourceKind& kind : kScanKinds) {
    if (kind.name == options.kind()) return Status::Ok();
  }
  return Status(StatusCode::kInvalidArgument,
                "\"" + options.kind() +
                    "\" is not a scan source kind (scan kinds: " + KnownScanKinds() + ")");
}

Result<std::unique_ptr<ScanSource>> CreateScanSource(const proto::SourceOptions& options) {
  if (Status s = CheckScanSourceKind(options); !s.ok()) return s;
  if (options.first_frame() < 0 || options.max_frames() < 0) {
    return Status(StatusCode::kInvalidArgument, "source: negative first_frame or max_frames");
  }
  for (const ScanSourceKind& kind : kScanKinds) {
    if (kind.name == options.kind()) return kind.create(options);
  }
  return Status(StatusCode::kInternal, "scan kind table");  // unreachable: checked above
}

}  // namespace paintbrush::client::sources
