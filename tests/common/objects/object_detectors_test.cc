#include "common/objects/object_detectors.h"

#include <gtest/gtest.h>

#include <cstring>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>

#include "client/datasets/velodyne_pcap.h"
#include "common/objects/detector_options.h"
#include "common/options.h"
#include "tests/common/objects/test_scenes.h"
#include "tests/recordings.h"
#include "tests/temp_dir.h"

namespace paintbrush::objects {
namespace {

using testing::SceneBuilder;
namespace sim = client::sim;

// deploy/objects.pbtxt holds the built-in defaults (the paper's Table 2), field for field.
TEST(ObjectDetectorsTest, DeployFileIsTheDefaults) {
  Result<proto::ObjectsOptions> loaded =
      LoadObjectsOptions(std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/objects.pbtxt");
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  EXPECT_EQ(OptionsToText(*loaded), OptionsToText(DefaultObjectsOptions()));
  const proto::ObjectsOptions& o = *loaded;
  ASSERT_EQ(o.height_size(), 1);
  EXPECT_DOUBLE_EQ(o.height(0).s1_m(), 0.25);
  EXPECT_DOUBLE_EQ(o.height(0).hs_max_width_m(), 0.65);
  EXPECT_DOUBLE_EQ(o.angle(0).reference_distance_m(), 2.3);
  EXPECT_DOUBLE_EQ(o.angle(0).leg_angle_deg(), -5);
  EXPECT_DOUBLE_EQ(o.depth(0).min_width_m(), 0.92);
  EXPECT_DOUBLE_EQ(o.depth(0).max_width_m(), 0.98);
}

// A file entry that sets one field keeps the defaults for the rest; a misspelt field is an
// error naming it; a bad value is an error naming the entry and field.
TEST(ObjectDetectorsTest, FileEntriesCompleteAndUnknownFieldsAreErrors) {
  paintbrush::testing::TempDir dir("objects_options");
  const std::string path = dir.path() + "/objects.pbtxt";
  std::ofstream(path) << "depth { label: \"cabinet\" min_width_m: 0.5 max_width_m: 0.7 }\n"
                         "depth { }\n";
  Result<proto::ObjectsOptions> o = LoadObjectsOptions(path);
  ASSERT_TRUE(o.ok()) << o.status().ToString();
  ASSERT_EQ(o->depth_size(), 2);
  EXPECT_EQ(o->depth(0).label(), "cabinet");
  EXPECT_DOUBLE_EQ(o->depth(0).cluster_max_gap_m(), 0.5);
  EXPECT_EQ(o->depth(1).label(), "door");
  EXPECT_EQ(o->height_size(), 1);  // lists not given keep their default entry
  std::ofstream(path) << "depth { min_widht_m: 0.5 }\n";
  Result<proto::ObjectsOptions> bad = LoadObjectsOptions(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.status().message().find("min_widht_m"), std::string::npos);
  std::ofstream(path) << "angle { } angle { top_angle_deg: 5 }\n";
  bad = LoadObjectsOptions(path);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("angle[1]"), std::string::npos);
}

// A person, a chair of each type and an open door in one scene: all three detectors together
// find each exactly once, sequentially and in parallel alike.
TEST(ObjectDetectorsTest, AllDetectorsTogetherFindEachObject) {
  SceneBuilder scene;
  scene.Person({-4.0, 1.0}, -0.245);  // facing the sensor
  scene.Chair(sim::kOfficeChairStarBase, {0.0, 2.3}, -0.5 * M_PI);
  scene.Chair(sim::kOfficeChairFourLegs, {0.0, -2.3}, 0.5 * M_PI);
  scene.DoorWall(3.0, 0.2, 0.95, /*open=*/true);
  const LevelCloud cloud = scene.Scan();
  for (bool parallel : {false, true}) {
    proto::ObjectsOptions options;
    options.set_parallel(parallel);
    Result<ObjectDetectors> detectors = ObjectDetectors::Create(options);
    ASSERT_TRUE(detectors.ok()) << detectors.status().ToString();
    const std::vector<Detection> found = detectors->Detect(cloud);
    std::map<std::string, std::vector<Eigen::Vector2f>> by_label;
    for (const Detection& d : found) {
      if (!d.top_layer_hit) by_label[d.label].push_back(d.position_S);
    }
    ASSERT_EQ(by_label["person"].size(), 1u);
    EXPECT_LT((by_label["person"][0] - Eigen::Vector2f(-4.0f, 1.0f)).norm(), 0.1);
    ASSERT_EQ(by_label["chair"].size(), 2u);
    ASSERT_EQ(by_label["door"].size(), 1u);
    EXPECT_LT((by_label["door"][0] - Eigen::Vector2f(3.0f, 0.2f)).norm(), 0.08);
    EXPECT_EQ(found.size(), 4u);
  }
}

// Two configurations of one detector run side by side, each with its own label and widths: a
// 95 cm opening is a door and not a "narrow door" (0.6–0.8 m).
TEST(ObjectDetectorsTest, SeveralConfigurationsOfOneDetector) {
  SceneBuilder scene;
  scene.DoorWall(2.5, 0.0, 0.95, /*open=*/true);
  proto::ObjectsOptions options;
  options.add_depth();
  proto::DepthSegmentationOptions* narrow = options.add_depth();
  narrow->set_label("narrow door");
  narrow->set_min_width_m(0.6);
  narrow->set_max_width_m(0.8);
  Result<ObjectDetectors> detectors = ObjectDetectors::Create(options);
  ASSERT_TRUE(detectors.ok());
  int doors = 0, narrow_doors = 0;
  for (const Detection& d : detectors->Detect(scene.Scan())) {
    doors += d.label == "door";
    narrow_doors += d.label == "narrow door";
  }
  EXPECT_EQ(doors, 1);
  EXPECT_EQ(narrow_doors, 0);
}

// A copy of the pcap at `from` in `to` with every VLP-16 data payload's return-mode byte (the
// payload's last but one: the frames carry no FCS) set to `mode`. The count of payloads changed.
int RewriteReturnMode(const std::string& from, const std::string& to, uint8_t mode) {
  std::ifstream in(from, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  int changed = 0;
  for (size_t offset = 24; offset + 16 <= bytes.size();) {  // classic pcap, little endian
    uint32_t length = 0;
    std::memcpy(&length, bytes.data() + offset + 8, 4);
    const size_t end = offset + 16 + length;
    if (end > bytes.size()) break;
    const auto product = static_cast<uint8_t>(bytes[end - 1]);
    if (length >= 1206 && static_cast<uint8_t>(bytes[end - 2]) == 0x37 &&
        (product == 0x21 || product == 0x22)) {
      bytes[end - 2] = static_cast<char>(mode);
      ++changed;
    }
    offset = end;
  }
  std::ofstream(to, std::ios::binary) << bytes;
  return changed;
}

// The real VLP-16 capture as recorded (strongest return) and rewritten as last-return and
// dual-return captures: every revolution goes through all detectors; detections are finite and
// lie where the cloud has points; the dual capture holds both returns.
TEST(ObjectDetectorsTest, RealRecordingRunsThroughAllDetectors) {
  SKIP_WITHOUT_VLP16(path);
  proto::ObjectsOptions options;
  options.add_height()->set_horizontal_resolution_deg(0.2);  // the capture's 10 Hz resolution
  options.add_angle()->set_horizontal_resolution_deg(0.2);
  options.add_depth()->set_horizontal_resolution_deg(0.2);
  Result<ObjectDetectors> detectors = ObjectDetectors::Create(options);
  ASSERT_TRUE(detectors.ok());
  paintbrush::testing::TempDir dir("objects_pcap");
  for (const client::VelodyneReturnMode mode :
       {client::VelodyneReturnMode::kStrongest, client::VelodyneReturnMode::kLast,
        client::VelodyneReturnMode::kDual}) {
    const std::string copy = dir.File("capture.pcap");
    ASSERT_GT(RewriteReturnMode(path, copy, static_cast<uint8_t>(mode)), 0);
    Result<client::VelodynePcapReader> reader = client::VelodynePcapReader::Open(copy);
    ASSERT_TRUE(reader.ok()) << reader.status().ToString();
    int scans = 0;
    size_t points = 0, last_returns = 0;
    for (;;) {
      Result<std::optional<LidarScan>> scan = reader->NextScan();
      ASSERT_TRUE(scan.ok()) << scan.status().ToString();
      if (!scan->has_value()) break;
      for (const LidarPoint& p : (*scan)->points) last_returns += p.last_return;
      const LevelCloud cloud = MakeLevelCloud(**scan, 0.4f);
      points += cloud.points.size();
      float max_range = 0;
      for (const CloudPoint& p : cloud.points) max_range = std::max(max_range, p.range_xy_m);
      for (const Detection& d : detectors->Detect(cloud)) {
        EXPECT_TRUE(d.position_S.allFinite());
        EXPECT_LE(d.position_S.norm(), max_range + 1.0f);
      }
      ++scans;
    }
    const int m = static_cast<int>(mode);
    EXPECT_GE(scans, 1) << m;
    EXPECT_GT(points, 10000u) << m;
    EXPECT_EQ(last_returns > 0, mode == client::VelodyneReturnMode::kDual) << m;
  }
}

TEST(ObjectDetectorsTest, DegenerateCloudsGiveNothing) {
  Result<ObjectDetectors> detectors = ObjectDetectors::Create({});
  ASSERT_TRUE(detectors.ok());
  EXPECT_TRUE(detectors->Detect(LevelCloud{}).empty());
  LidarScan no_returns;
  no_returns.points.resize(28800);  // range 0 everywhere
  EXPECT_TRUE(MakeLevelCloud(no_returns, 0.4f).points.empty());
  EXPECT_TRUE(detectors->Detect(MakeLevelCloud(no_returns, 0.4f)).empty());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  LidarScan nans;
  nans.points.resize(1000);
  for (LidarPoint& p : nans.points) {
    p.range_m = nan;
    p.p_S = Eigen::Vector3f::Constant(nan);
  }
  EXPECT_TRUE(detectors->Detect(MakeLevelCloud(nans, 0.4f)).empty());
  // A single ring (the −15° beam, all round on the floor): nothing stands there.
  std::vector<Eigen::Vector3f> ring;
  for (int i = 0; i < 3600; ++i) {
    const double a = i * 0.1 * M_PI / 180;
    ring.push_back(Eigen::Vector3f(1.49 * std::cos(a), 1.49 * std::sin(a), -0.4f));
  }
  EXPECT_TRUE(detectors->Detect(MakeLevelCloud(ring, 0.4f)).empty());
}

}  // namespace
}  // namespace paintbrush::objects

namespace paintbrush::objects {
namespace {

// The cloud's azimuths (counter-clockwise, [0, 360)), elevations and heights.
TEST(LevelCloudTest, AnglesAndHeights) {
  std::vector<Eigen::Vector3f> points;
  for (int i = 0; i < 720; ++i) {
    const double a = (i * 0.5 + 0.123) * M_PI / 180, e = (i % 31 - 15) * M_PI / 180;
    points.push_back(Eigen::Vector3f(3 * std::cos(e) * std::cos(a), 3 * std::cos(e) * std::sin(a),
                                     3 * std::sin(e)));
  }
  const LevelCloud cloud = MakeLevelCloud(points, 0.4f);
  ASSERT_EQ(cloud.points.size(), points.size());
  for (int i = 0; i < 720; ++i) {
    const CloudPoint& p = cloud.points[i];
    EXPECT_NEAR(p.azimuth_deg, i * 0.5 + 0.123, 0.015) << i;
    EXPECT_NEAR(p.elevation_deg, i % 31 - 15, 0.015) << i;
    EXPECT_NEAR(p.height_m, points[i].z() + 0.4f, 1e-5);
    EXPECT_NEAR(p.range_xy_m, points[i].head<2>().norm(), 1e-5);
  }
}

}  // namespace
}  // namespace paintbrush::objects
namespace paintbrush::objects {
namespace {
// Unflagged chairs of `found` within 30 cm of a walking person of the office (world frame).
int ChairsOnWalkers(const testing::OfficeView& view, const std::vector<Detection>& found) {
  int count = 0;
  for (const Detection& d : found) {
    if (d.label != "chair" || d.top_layer_hit) continue;
    const Eigen::Vector2d p_W =
        (view.T_W_S * Eigen::Vector3d(d.position_S.x(), d.position_S.y(), 0)).head<2>();
    for (size_t k = 0; k < view.scene.world.objects().size(); ++k) {
      const sim::WorldObject& o = view.scene.world.objects()[k];
      count += view.scene.info[k].person_state == sim::PersonState::kWalking &&
               (o.centre_W.head<2>() - p_W).norm() <= 0.3;
    }
  }
  return count;
}

// In the office (scans 477-481 of the eval's walk) a walker at D shows legs on the θl ring and
// hips and hands on the θm ring below the θh ring's reach: a chair to the angle segmentation
// alone. The height segmentation finds the person there, and the chair yields to it; without
// yield_to_label ("") the walker is also a chair.
TEST(ObjectDetectorsTest, OfficeWalkerAtDIsNoChair) {
  proto::ObjectsOptions no_yield;
  no_yield.add_angle()->set_yield_to_label("");
  Result<ObjectDetectors> detectors = ObjectDetectors::Create({});
  Result<ObjectDetectors> plain = ObjectDetectors::Create(no_yield);
  ASSERT_TRUE(detectors.ok() && plain.ok());
  int yielding = 0, not_yielding = 0;
  for (uint64_t i = 477; i <= 481; ++i) {
    const testing::OfficeView view = testing::ScanOfficeWalk(i);
    yielding += ChairsOnWalkers(view, detectors->Detect(view.cloud));
    not_yielding += ChairsOnWalkers(view, plain->Detect(view.cloud));
  }
  EXPECT_EQ(yielding, 0);
  EXPECT_GE(not_yielding, 2);
}

// The options added for people, chairs and the layer reject values out of range, naming them.
TEST(ObjectDetectorsTest, RejectsBadNewOptions) {
  const auto expect_bad = [](const proto::ObjectsOptions& o, const std::string& field) {
    Result<ObjectDetectors> d = ObjectDetectors::Create(o);
    ASSERT_FALSE(d.ok()) << field;
    EXPECT_EQ(d.status().code(), StatusCode::kInvalidArgument) << field;
    EXPECT_NE(d.status().message().find(field), std::string::npos) << d.status().ToString();
  };
  proto::ObjectsOptions o;
  o.add_height()->set_trunk_core_bottom_m(-1);
  expect_bad(o, "trunk_core_bottom_m");
  o.Clear();
  o.add_angle()->set_yield_radius_m(-0.1);
  expect_bad(o, "yield_radius_m");
  o.Clear();
  o.mutable_layer()->set_min_spacing_m(std::numeric_limits<double>::quiet_NaN());
  expect_bad(o, "min_spacing_m");
}

}  // namespace
}  // namespace paintbrush::objects
