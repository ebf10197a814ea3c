// Robots on the shared map, between real processes: a paintbrush-server, a robot
// paintbrush-client driving the simulated office (its VLP-16 through the object detectors), and
// this test as a second client that reads the object layer and queries it; malformed detections
// and detections from a member whose role does not allow them are refused and counted.
#include <cmath>
#include <limits>
#include <vector>

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include "client/object_layer_subscriber.h"
#include "client/sim/office_world.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/transport/remote_map_service.h"
#include "proto/objects.pb.h"
#include "proto/status.pb.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"
#include "tests/recordings.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::Connect;
using testing::StartServer;
using testing::TempPath;
using testing::Transport;

// A layer object matches a true one within this distance (the objects eval's criterion).
constexpr double kMatchM = 0.3;
// Scans the robot drives: the corridor's first doors and the first visited room's chairs. It
// sends them at 25 a second, within admission's detection rate (30 a second).
constexpr int kRobotScans = 150;

double Nearest(const std::vector<Eigen::Vector2d>& points, const Eigen::Vector2d& p) {
  double best = std::numeric_limits<double>::infinity();
  for (const Eigen::Vector2d& q : points) best = std::min(best, (q - p).norm());
  return best;
}

struct OfficeTruth {
  std::vector<Eigen::Vector2d> doors, chairs;
};

OfficeTruth TruthOf(uint32_t seed) {
  const client::sim::OfficeScene scene = client::sim::BuildOfficeScene(seed, 0);
  OfficeTruth truth;
  for (size_t i = 0; i < scene.world.objects().size(); ++i) {
    const client::sim::WorldObject& o = scene.world.objects()[i];
    if (o.class_id == client::sim::kOfficeDoor) {
      truth.doors.push_back(scene.info[i].door_opening_centre_W);
    }
    if (o.class_id == client::sim::kOfficeChairStarBase ||
        o.class_id == client::sim::kOfficeChairFourLegs) {
      truth.chairs.push_back(o.centre_W.head<2>());
    }
  }
  return truth;
}

Eigen::Vector2d PositionOf(const proto::LayerObject& o) {
  return o.position_w_size() >= 2 ? Eigen::Vector2d(o.position_w(0), o.position_w(1))
                                  : Eigen::Vector2d::Constant(1e9);
}

// A view request at `position` (looking along +x) makes it the member's newest camera position.
void StandAt(RemoteMapService& member, const Eigen::Vector3d& position) {
  proto::ViewRequest request;
  request.set_request_id(1);
  *request.mutable_intrinsics() = CameraToProto(PinholeCamera{160, 120, 100, 100, 80, 60});
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() << 0, 0, 1, -1, 0, 0, 0, -1, 0;  // optical axis along +x, image y down
  T_W_C.translation() = position;
  *request.mutable_t_w_c() = PoseToProto(T_W_C);
  Result<proto::RaycastView> view = member.RequestView(request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
}

// A command sent as it is, answered with the whole Status (an object query's objects in it).
proto::Status SendQuery(RemoteMapService& member, const proto::Command& command,
                        const std::string& session, const std::string& client, uint64_t seq) {
  transport::Envelope e{session,
                        client,
                        seq,
                        0,
                        static_cast<int32_t>(transport::MessageKind::kCommand),
                        command.SerializeAsString()};
  Result<proto::Status> answer = member.SendRawAndWait(transport::MessageKind::kCommand, e);
  EXPECT_TRUE(answer.ok()) << answer.status().ToString();
  return answer.ok() ? *answer : proto::Status();
}

TEST(RobotTest, RobotOnTheOfficeFillsTheLayerThatASecondClientReadsAndQueries) {
  constexpr int kDomain = 190;
  const std::string session = "office";
  auto server = StartServer(kDomain, "robot_office");
  ChildProcess robot(
      {BinaryPath("paintbrush-client"), "--domain", std::to_string(kDomain), "--role", "robot",
       "--source", "office_lidar", "--frames", std::to_string(kRobotScans), "--rate", "25",
       "--client-id", "robot-1", "--session-id", session, "--command", "nearest door"},
      TempPath("robot_office.client.log"));
  const std::optional<int> robot_exit = robot.Wait(120);
  ASSERT_TRUE(robot_exit.has_value()) << robot.Log();
  ASSERT_EQ(*robot_exit, 0) << robot.Log() << server->Log();
  // The robot's own query after its scans was answered and printed.
  EXPECT_NE(robot.Log().find("nearest door -> nearest door to robot-1: door "), std::string::npos)
      << robot.Log();

  // A second client that starts after the robot is gone still gets the layer (transient-local).
  auto objects = client::ObjectLayerSubscriber::Create(Transport(kDomain));
  ASSERT_TRUE(objects.ok()) << objects.status().ToString();
  ASSERT_TRUE((*objects)->WaitForLayer(1, 10.0));
  const proto::ObjectLayer layer = *(*objects)->latest();
  EXPECT_EQ(layer.detections_applied(), static_cast<uint64_t>(kRobotScans));

  // Objects of the layer stand where the office's truth has doors and chairs.
  const OfficeTruth truth = TruthOf(1);
  int doors_matched = 0, chairs_matched = 0;
  std::vector<Eigen::Vector2d> matched_doors;
  for (const proto::LayerObject& o : layer.objects()) {
    const Eigen::Vector2d p = PositionOf(o);
    if (o.class_name() == "door" && Nearest(truth.doors, p) <= kMatchM) {
      ++doors_matched;
      matched_doors.push_back(p);
    }
    if (o.class_name() == "chair" && Nearest(truth.chairs, p) <= kMatchM) ++chairs_matched;
  }
  EXPECT_GE(doors_matched, 3) << layer.DebugString();
  EXPECT_GE(chairs_matched, 1) << layer.DebugString();
  ASSERT_FALSE(matched_doors.empty());

  // "nearest door" from a point half a metre off a door the layer found: that door, with its
  // distance, as the layer's nearest door to the point.
  auto member = Connect(kDomain, session, "glasses-2");
  ASSERT_NE(member, nullptr);
  ASSERT_TRUE(member->Join(proto::MEMBER_ROLE_VIEWER).ok());
  const Eigen::Vector2d door = matched_doors.front();
  const Eigen::Vector2d at = door + Eigen::Vector2d(0.0, 0.5);
  ASSERT_NO_FATAL_FAILURE(StandAt(*member, {at.x(), at.y(), 1.6}));
  double layer_nearest = std::numeric_limits<double>::infinity();
  for (const proto::LayerObject& o : layer.objects()) {
    if (o.class_name() == "door")
      layer_nearest = std::min(layer_nearest, (PositionOf(o) - at).norm());
  }
  proto::Command nearest;
  nearest.mutable_query()->mutable_nearest()->set_class_name("door");
  const proto::Status answer = SendQuery(*member, nearest, session, "glasses-2", 1u << 20);
  ASSERT_EQ(answer.code(), proto::OK) << answer.message();
  ASSERT_EQ(answer.objects_size(), 1) << answer.message();
  EXPECT_EQ(answer.objects(0).class_name(), "door");
  EXPECT_NEAR(answer.objects(0).distance_m(), layer_nearest, 1e-6);
  EXPECT_LE(answer.objects(0).distance_m(), 0.5 + 1e-6);
  EXPECT_LE(Nearest(truth.doors, PositionOf(answer.objects(0))), kMatchM);

  // "objects of class chair within R" lists only chairs within R, nearest first.
  proto::Command within;
  within.mutable_query()->mutable_within()->set_class_name("chair");
  within.mutable_query()->mutable_within()->set_radius_m(50);
  const proto::Status chairs = SendQuery(*member, within, session, "glasses-2", (1u << 20) + 1);
  ASSERT_EQ(chairs.code(), proto::OK) << chairs.message();
  EXPECT_GE(chairs.objects_size(), 1);
  for (int i = 0; i < chairs.objects_size(); ++i) {
    EXPECT_EQ(chairs.objects(i).class_name(), "chair");
    EXPECT_LE(chairs.objects(i).distance_m(), 50.0);
    if (i > 0) {
      EXPECT_GE(chairs.objects(i).distance_m(), chairs.objects(i - 1).distance_m());
    }
  }
  // A class the detectors do not know is an error, not an empty answer.
  proto::Command unknown;
  unknown.mutable_query()->mutable_nearest()->set_class_name("unicorn");
  EXPECT_EQ(SendQuery(*member, unknown, session, "glasses-2", (1u << 20) + 2).code(),
            proto::INVALID_ARGUMENT);
  ASSERT_EQ(server->Stop(), 0) << server->Log();
}

// One valid detections message of `client` at `scan`: a door 2 m ahead of a sensor at (5, 7).
proto::Detections OneDoor(uint64_t scan) {
  proto::Detections d;
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.translation() = Eigen::Vector3d(5, 7, 0.4);
  *d.mutable_t_w_s() = PoseToProto(T_W_S);
  d.set_stamp_ns(static_cast<int64_t>(scan) * 100000000);
  d.set_sensor_height_m(0.4f);
  d.set_scan_index(scan);
  proto::Detection* door = d.add_detections();
  door->set_class_name("door");
  for (const float v : {7.0f, 7.0f, 0.4f}) door->add_position_w(v);
  door->set_size_m(0.95f);
  door->set_confidence(1.0f);
  return d;
}

TEST(RobotTest, MalformedDetectionsAndDetectionsOfOtherRolesAreRefusedAndCounted) {
  constexpr int kDomain = 191;
  const std::string session = "office";
  auto server = StartServer(kDomain, "robot_bad_input");
  auto robot = Connect(kDomain, session, "robot-1");
  auto user = Connect(kDomain, session, "glasses-1");
  ASSERT_NE(robot, nullptr);
  ASSERT_NE(user, nullptr);
  ASSERT_TRUE(robot->Join(proto::MEMBER_ROLE_ROBOT).ok());
  ASSERT_TRUE(user->Join(proto::MEMBER_ROLE_POSE_ONLY).ok());
  uint64_t seq = 1u << 20;
  const auto send = [&](RemoteMapService& from, const std::string& client,
                        const std::string& payload) {
    transport::Envelope e{
        session, client, ++seq, 0, static_cast<int32_t>(transport::MessageKind::kDetections),
        payload};
    Result<proto::Status> answer = from.SendRawAndWait(transport::MessageKind::kDetections, e);
    EXPECT_TRUE(answer.ok()) << answer.status().ToString();
    return answer.ok() ? answer->code() : proto::INTERNAL;
  };
  const auto robot_sends = [&](const proto::Detections& d) {
    return send(*robot, "robot-1", d.SerializeAsString());
  };

  EXPECT_EQ(robot_sends(OneDoor(1)), proto::OK);
  proto::Detections nan_position = OneDoor(2);
  nan_position.mutable_detections(0)->set_position_w(1, std::nanf(""));
  EXPECT_EQ(robot_sends(nan_position), proto::INVALID_ARGUMENT);
  proto::Detections huge = OneDoor(3);
  for (int i = 0; i < 1000; ++i) *huge.add_detections() = huge.detections(0);
  EXPECT_EQ(robot_sends(huge), proto::INVALID_ARGUMENT);
  proto::Detections unknown_class = OneDoor(4);
  unknown_class.mutable_detections(0)->set_class_name("unicorn");
  EXPECT_EQ(robot_sends(unknown_class), proto::INVALID_ARGUMENT);
  proto::Detections far = OneDoor(5);
  far.mutable_detections(0)->set_position_w(0, 500.0f);
  EXPECT_EQ(robot_sends(far), proto::INVALID_ARGUMENT);
  proto::Detections bad_confidence = OneDoor(6);
  bad_confidence.mutable_detections(0)->set_confidence(3.0f);
  EXPECT_EQ(robot_sends(bad_confidence), proto::INVALID_ARGUMENT);
  proto::Detections nan_pose = OneDoor(7);
  nan_pose.mutable_t_w_s()->set_matrix_row_major(3, std::nan(""));
  EXPECT_EQ(robot_sends(nan_pose), proto::INVALID_POSE);
  EXPECT_EQ(send(*robot, "robot-1", "\xff\xff\xff not a protobuf"), proto::UNPARSABLE_PAYLOAD);
  // A pose-only member (the glasses of the visually impaired user) may not send detections.
  EXPECT_EQ(send(*user, "glasses-1", OneDoor(8).SerializeAsString()), proto::PERMISSION_DENIED);

  const proto::ServerStats stats = testing::StatsWhen(
      *robot, 10.0,
      [](const proto::ServerStats& s) { return s.errors().count("PERMISSION_DENIED") > 0; });
  EXPECT_EQ(stats.detections_applied(), 1u);
  EXPECT_EQ(stats.layer_objects(), 0u);  // one sighting is not yet an object (min_hits)
  EXPECT_EQ(stats.errors().at("INVALID_ARGUMENT"), 5u);
  EXPECT_EQ(stats.errors().at("INVALID_POSE"), 1u);
  EXPECT_EQ(stats.errors().at("UNPARSABLE_PAYLOAD"), 1u);
  EXPECT_EQ(stats.errors().at("PERMISSION_DENIED"), 1u);
  EXPECT_EQ(stats.refusals().at("detections.position_w"), 1u);
  EXPECT_EQ(stats.refusals().at("admission.max_detections_per_message"), 1u);
  EXPECT_EQ(stats.refusals().at("detections.class_name"), 1u);
  EXPECT_EQ(stats.refusals().at("admission.max_detection_range_m"), 1u);
  EXPECT_EQ(stats.refusals().at("detections.ranges"), 1u);
  EXPECT_EQ(stats.refusals().at("detections.t_w_s"), 1u);

  // More messages a second than admission allows: the excess is dropped as RATE_LIMITED.
  int rate_limited = 0;
  for (uint64_t scan = 10; scan < 50; ++scan) {
    rate_limited += robot_sends(OneDoor(scan)) == proto::RATE_LIMITED;
  }
  EXPECT_GT(rate_limited, 0);
  ASSERT_EQ(server->Stop(), 0) << server->Log();
}

TEST(RobotTest, RobotRunsTheDetectorsOnTheVlp16Recording) {
  SKIP_WITHOUT_VLP16(pcap);
  constexpr int kDomain = 192;
  auto server = StartServer(kDomain, "robot_pcap");
  ChildProcess robot({BinaryPath("paintbrush-client"), "--domain", std::to_string(kDomain),
                      "--role", "robot", "--source", "pcap", "--dataset",
                      "lidar/vlp16-outdoor.pcap", "--rate", "0", "--client-id", "robot-pcap"},
                     TempPath("robot_pcap.client.log"));
  const std::optional<int> robot_exit = robot.Wait(60);
  ASSERT_TRUE(robot_exit.has_value()) << robot.Log();
  ASSERT_EQ(*robot_exit, 0) << robot.Log() << server->Log();
  auto probe = Connect(kDomain, "probe", "probe");
  ASSERT_NE(probe, nullptr);
  const proto::ServerStats stats = testing::StatsWhen(
      *probe, 10.0, [](const proto::ServerStats& s) { return s.detections_applied() > 0; });
  // The recording holds about one revolution and its partial ends: each one sent and applied.
  EXPECT_GE(stats.detections_applied(), 1u);
  EXPECT_EQ(robot.Log().find("refused"), std::string::npos) << robot.Log();
  ASSERT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace paintbrush
