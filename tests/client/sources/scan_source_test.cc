// The robot's scan sources: the office's simulated VLP-16 with its true poses, and the VLP-16
// recording through the pcap decoder at the configured pose; kinds outside the table are refused.
#include "client/sources/scan_source.h"

#include <gtest/gtest.h>

#include "client/sim/lidar_sim.h"
#include "client/sim/office_world.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client::sources {
namespace {

proto::SourceOptions Options(const std::string& kind) {
  proto::SourceOptions options;
  options.set_kind(kind);
  options.set_seed(1);
  options.set_sensor_height_m(0.4);
  return options;
}

TEST(ScanSourceTest, OfficeLidarGivesTheSimulatorsScansWithTheirTruePoses) {
  proto::SourceOptions options = Options("office_lidar");
  options.set_first_frame(5);
  options.set_max_frames(2);
  Result<std::unique_ptr<ScanSource>> source = CreateScanSource(options);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  sim::LidarSimOptions lidar_options;
  lidar_options.motion = sim::LidarMotion::kDeskewed;
  const sim::LidarSimulator lidar = sim::LidarSimulator::Create(lidar_options).value();
  const sim::RobotTrajectory robot = sim::RobotTrajectory::Create(sim::OfficeRobotPath(1)).value();
  for (uint64_t index = 5; index < 7; ++index) {
    ASSERT_TRUE((*source)->HasNext());
    Result<ScanFrame> scan = (*source)->Next();
    ASSERT_TRUE(scan.ok()) << scan.status().ToString();
    EXPECT_EQ(scan->index, index);
    EXPECT_FLOAT_EQ(scan->sensor_height_m, 0.4f);
    const Eigen::Isometry3d truth = lidar.SensorPose(robot, lidar.ScanStartS(index));
    EXPECT_LT((scan->T_W_S.matrix() - truth.matrix()).norm(), 1e-9);
    EXPECT_EQ(scan->scan.points.size(), lidar.points_per_scan());
    EXPECT_EQ(scan->scan.stamp_ns, lidar.ScanStampNs(index));
  }
  EXPECT_FALSE((*source)->HasNext());
  EXPECT_EQ((*source)->Next().status().code(), StatusCode::kNotFound);
}

TEST(ScanSourceTest, PcapGivesTheRecordingsRevolutionsAtTheConfiguredPose) {
  SKIP_WITHOUT_VLP16(pcap);
  proto::SourceOptions options = Options("pcap");
  options.set_dataset_dir("lidar/vlp16-outdoor.pcap");
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.translation() = Eigen::Vector3d(1, 2, 0.4);
  *options.mutable_sensor_pose() = PoseToProto(T_W_S);
  Result<std::unique_ptr<ScanSource>> source = CreateScanSource(options);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  int scans = 0;
  size_t points = 0;
  while ((*source)->HasNext()) {
    Result<ScanFrame> scan = (*source)->Next();
    ASSERT_TRUE(scan.ok()) << scan.status().ToString();
    EXPECT_LT((scan->T_W_S.matrix() - T_W_S.matrix()).norm(), 1e-12);
    points += scan->scan.points.size();
    ++scans;
  }
  // About 1.1 revolutions: a full one and its partial end (no-returns dropped).
  EXPECT_GE(scans, 1);
  EXPECT_GT(points, 10000u);
}

TEST(ScanSourceTest, UnknownKindsMissingFilesAndBadPosesAreRefused) {
  EXPECT_EQ(CreateScanSource(Options("street")).status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(CheckScanSourceKind(Options("room")).message().find("office_lidar, pcap"),
            std::string::npos);
  proto::SourceOptions missing = Options("pcap");
  missing.set_dataset_dir("lidar/no-such-file.pcap");
  EXPECT_EQ(CreateScanSource(missing).status().code(), StatusCode::kNotFound);
  proto::SourceOptions bad_pose = Options("pcap");
  bad_pose.set_dataset_dir("lidar/vlp16-outdoor.pcap");
  bad_pose.mutable_sensor_pose()->add_matrix_row_major(1.0);
  EXPECT_EQ(CreateScanSource(bad_pose).status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(ScanSourceKindsHelp("  ").find("  office_lidar  "), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::client::sources
