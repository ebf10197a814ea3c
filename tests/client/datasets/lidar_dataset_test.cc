// LiDAR datasets on disk: scans written as PLY with the manifest read back bit-exactly, with
// their poses and object ground truth; bad folders give clear errors.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "client/datasets/lidar_dataset.h"
#include "client/sim/office_world.h"
#include "tests/temp_dir.h"

namespace paintbrush::client::sim {
namespace {

using paintbrush::testing::TempDir;

TEST(LidarDatasetTest, ScansReplayBitExactlyWithPosesAndObjects) {
  TempDir dir("lidar_dataset");
  const std::string path = dir.File("office");
  Result<LidarSimulator> lidar = LidarSimulator::Create({});
  ASSERT_TRUE(lidar.ok());
  Result<RobotTrajectory> robot = RobotTrajectory::Create(OfficeRobotPath(2));
  ASSERT_TRUE(robot.ok());
  const OfficeScene first = BuildOfficeScene(2, 0);
  auto writer = LidarDatasetWriter::Open(path, "office", 2, first.world, lidar->options());
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  std::vector<SimLidarScan> written;
  std::vector<google::protobuf::RepeatedPtrField<proto::SimObject>> truth;
  for (uint64_t i : {0u, 7u, 31u}) {
    const OfficeScene scene = BuildOfficeScene(2, lidar->ScanStartS(i));
    written.push_back(lidar->Scan(scene.world, *robot, i, 2));
    truth.emplace_back();
    ExportOfficeObjects(scene, &truth.back());
    ASSERT_TRUE((*writer)->Add(written.back(), truth.back()).ok());
  }
  ASSERT_TRUE((*writer)->Finish().ok());

  auto reader = LidarDatasetReader::Open(path);
  ASSERT_TRUE(reader.ok()) << reader.status().ToString();
  ASSERT_EQ((*reader)->size(), 3u);
  EXPECT_EQ((*reader)->manifest().world(), "office");
  EXPECT_EQ((*reader)->manifest().azimuth_step_deg(), 0.2);
  EXPECT_EQ((*reader)->manifest().classes_size(), static_cast<int>(first.world.classes().size()));
  for (size_t k = 0; k < written.size(); ++k) {
    Result<SimLidarScan> back = (*reader)->Scan(k);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    const SimLidarScan& a = written[k];
    EXPECT_EQ(back->scan_index, a.scan_index);
    EXPECT_EQ(back->T_W_S.matrix(), a.T_W_S.matrix());
    EXPECT_EQ(back->scan.stamp_ns, a.scan.stamp_ns);
    EXPECT_EQ(back->scan.end_stamp_ns, a.scan.end_stamp_ns);
    EXPECT_EQ(back->scan.packets, a.scan.packets);
    ASSERT_EQ(back->scan.points.size(), a.scan.points.size());
    EXPECT_EQ(back->class_id, a.class_id);
    EXPECT_EQ(back->object_id, a.object_id);
    size_t returns = 0;
    for (size_t p = 0; p < a.scan.points.size(); ++p) {
      const LidarPoint &x = a.scan.points[p], &y = back->scan.points[p];
      ASSERT_TRUE(x.p_S == y.p_S && x.range_m == y.range_m && x.azimuth_deg == y.azimuth_deg &&
                  x.elevation_deg == y.elevation_deg && x.intensity == y.intensity &&
                  x.ring == y.ring && x.laser_id == y.laser_id && x.stamp_ns == y.stamp_ns)
          << "scan " << k << " point " << p;
      returns += x.range_m > 0;
    }
    EXPECT_GT(returns, a.scan.points.size() * 9 / 10);  // indoors almost every beam returns
    const auto& objects = (*reader)->manifest().scans(static_cast<int>(k)).objects();
    ASSERT_EQ(objects.size(), truth[k].size());
    for (int o = 0; o < objects.size(); ++o) {
      EXPECT_EQ(objects[o].SerializeAsString(), truth[k][o].SerializeAsString());
    }
  }
  // Walking people are where they were at each scan's time.
  bool moved = false;
  for (int o = 0; o < truth[0].size(); ++o) {
    moved |= truth[0][o].centre_w(0) != truth[2][o].centre_w(0);
  }
  EXPECT_TRUE(moved);
}

TEST(LidarDatasetTest, RejectsMissingAndCorruptFiles) {
  TempDir dir("lidar_dataset_bad");
  EXPECT_EQ(LidarDatasetReader::Open(dir.File("absent")).status().code(), StatusCode::kNotFound);
  EXPECT_EQ(LidarDatasetReader::Open(dir.path()).status().code(), StatusCode::kNotFound);
  const std::string path = dir.File("office");
  Result<LidarSimulator> lidar = LidarSimulator::Create({});
  const OfficeScene scene = BuildOfficeScene(1, 0);
  auto writer = LidarDatasetWriter::Open(path, "office", 1, scene.world, lidar->options());
  ASSERT_TRUE(writer.ok());
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.translation() = Eigen::Vector3d(3, 7.5, 0.4);
  for (uint64_t i : {0u, 1u}) {
    ASSERT_TRUE((*writer)->Add(lidar->ScanFrom(scene.world, T_W_S, i, 1), {}).ok());
  }
  ASSERT_TRUE((*writer)->Finish().ok());
  // A second dataset is never mixed into the same folder.
  EXPECT_EQ(
      LidarDatasetWriter::Open(path, "office", 1, scene.world, lidar->options()).status().code(),
      StatusCode::kInvalidArgument);
  // A truncated PLY is INVALID_ARGUMENT for its scan only; a missing one NOT_FOUND.
  std::filesystem::resize_file(path + "/scans/000000.ply", 1000);
  std::filesystem::remove(path + "/scans/000001.ply");
  auto reader = LidarDatasetReader::Open(path);
  ASSERT_TRUE(reader.ok());
  EXPECT_EQ((*reader)->Scan(0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ((*reader)->Scan(1).status().code(), StatusCode::kNotFound);
  EXPECT_EQ((*reader)->Scan(2).status().code(), StatusCode::kNotFound);
  std::ofstream(path + "/manifest.pbtxt", std::ios::app) << "\nnot_a_field: 1\n";
  Result<std::unique_ptr<LidarDatasetReader>> bad = LidarDatasetReader::Open(path);
  ASSERT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("not_a_field"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::client::sim
