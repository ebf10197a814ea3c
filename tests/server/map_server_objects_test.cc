// MapServer's object layer in one process: a robot's repeated detections become a layer object
// at the detected position, which the layer's snapshot, the queries and the views' markers show.
#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "client/sim/office_world.h"
#include "common/frame_codec.h"
#include "server/map_server.h"
#include "server/view_render.h"

namespace paintbrush::server {
namespace {

proto::Membership Join(proto::MemberRole role) {
  proto::Membership m;
  m.set_role(role);
  return m;
}

// A door 2 m ahead of a sensor at (5, 7), 0.4 m up, seen in scan `scan`.
proto::Detections DoorAhead(uint64_t scan) {
  proto::Detections d;
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.translation() = Eigen::Vector3d(5, 7, 0.4);
  *d.mutable_t_w_s() = PoseToProto(T_W_S);
  d.set_stamp_ns(static_cast<int64_t>(scan + 1) * 100000000);
  d.set_sensor_height_m(0.4f);
  d.set_scan_index(scan);
  proto::Detection* door = d.add_detections();
  door->set_class_name("door");
  for (const float v : {7.0f, 7.0f, 0.4f}) door->add_position_w(v);
  door->set_size_m(0.95f);
  door->set_confidence(1.0f);
  return d;
}

// A camera 1.6 m up at (4, 7), looking along +x and 30 degrees down.
Eigen::Isometry3d CameraAt4m() {
  const Eigen::Matrix3d R_forward = (Eigen::Matrix3d() << 0, 0, 1, -1, 0, 0, 0, -1, 0).finished();
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(-M_PI / 6, Eigen::Vector3d::UnitX()).matrix();
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() = R_forward * tilt;
  T_W_C.translation() = Eigen::Vector3d(4, 7, 1.6);
  return T_W_C;
}

TEST(MapServerObjectsTest, RepeatedDetectionsBecomeAnObjectThatQueriesAndViewsShow) {
  MapServer server(DefaultServerOptions());
  const ClientKey robot{"office", "robot-1"}, glasses{"office", "glasses-1"};
  ASSERT_TRUE(server.ApplyMembership(robot, Join(proto::MEMBER_ROLE_ROBOT)).ok());
  ASSERT_TRUE(server.ApplyMembership(glasses, Join(proto::MEMBER_ROLE_VIEWER)).ok());
  for (uint64_t scan = 0; scan < 3; ++scan) {
    const Status s = server.ApplyDetections(robot, DoorAhead(scan));
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
  // The snapshot: one door where it was detected; nothing new until the layer changes again.
  std::optional<proto::ObjectLayer> layer = server.TakeObjectLayerUpdate();
  ASSERT_TRUE(layer.has_value());
  ASSERT_EQ(layer->objects_size(), 1);
  EXPECT_EQ(layer->objects(0).class_name(), "door");
  EXPECT_NEAR(layer->objects(0).position_w(0), 7.0, 1e-4);
  EXPECT_NEAR(layer->objects(0).position_w(1), 7.0, 1e-4);
  EXPECT_EQ(layer->objects(0).hits(), 3u);
  EXPECT_EQ(layer->detections_applied(), 3u);
  EXPECT_FALSE(server.TakeObjectLayerUpdate().has_value());

  // The viewer's view from 3 m before the door: its marker (green, half over the empty map's
  // black) where the door's floor point projects.
  proto::ViewRequest request;
  const PinholeCamera camera{160, 120, 100, 100, 80, 60};
  *request.mutable_intrinsics() = CameraToProto(camera);
  *request.mutable_t_w_c() = PoseToProto(CameraAt4m());
  request.set_encoding(proto::IMAGE_RAW);
  Result<proto::RaycastView> view = server.RenderView(glasses, request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  Result<ViewImages> images = DecodeViewImages(*view);
  ASSERT_TRUE(images.ok()) << images.status().ToString();
  const Eigen::Vector2d px = camera.Project(CameraAt4m().inverse() * Eigen::Vector3d(7, 7, 0.02));
  ASSERT_TRUE(px.x() >= 0 && px.x() < 160 && px.y() >= 0 && px.y() < 120) << px.transpose();
  const cv::Vec3b marker =
      images->shaded_bgr.at<cv::Vec3b>(static_cast<int>(px.y()), static_cast<int>(px.x()));
  EXPECT_GT(marker[1], 80) << marker;
  EXPECT_LT(marker[0], 40) << marker;
  EXPECT_LT(marker[2], 40) << marker;

  // Queries from the viewer's newest camera position (4, 7): the door 3 m away; no chairs.
  proto::Command nearest;
  nearest.mutable_query()->mutable_nearest()->set_class_name("door");
  std::vector<proto::LayerObject> found;
  const Status answer = server.ApplyCommand(glasses, nearest, &found);
  ASSERT_TRUE(answer.ok()) << answer.ToString();
  ASSERT_EQ(found.size(), 1u);
  EXPECT_NEAR(found[0].distance_m(), 3.0, 1e-4);
  EXPECT_NE(answer.message().find("nearest door to glasses-1: door"), std::string::npos)
      << answer.message();
  // About the robot: its sensor at (5, 7), 2 m from the door.
  nearest.mutable_query()->mutable_nearest()->set_member("robot-1");
  found.clear();
  ASSERT_TRUE(server.ApplyCommand(glasses, nearest, &found).ok());
  ASSERT_EQ(found.size(), 1u);
  EXPECT_NEAR(found[0].distance_m(), 2.0, 1e-4);
  proto::Command within;
  within.mutable_query()->mutable_within()->set_class_name("chair");
  within.mutable_query()->mutable_within()->set_radius_m(10);
  found.clear();
  ASSERT_TRUE(server.ApplyCommand(glasses, within, &found).ok());
  EXPECT_TRUE(found.empty());
  // A member that is not in the session, and an empty layer's nearest chair.
  nearest.mutable_query()->mutable_nearest()->set_member("nobody");
  EXPECT_EQ(server.ApplyCommand(glasses, nearest).code(), StatusCode::kNotFound);
  within.mutable_query()->mutable_within()->set_radius_m(-1);
  EXPECT_EQ(server.ApplyCommand(glasses, within).code(), StatusCode::kInvalidArgument);
  const proto::ServerStats stats = server.Stats();
  EXPECT_EQ(stats.detections_applied(), 3u);
  EXPECT_EQ(stats.layer_objects(), 1u);
  EXPECT_EQ(stats.layer_snapshots(), 1u);
}

TEST(MapServerObjectsTest, ViewersMayNotSendDetections) {
  MapServer server(DefaultServerOptions());
  const ClientKey viewer{"office", "viewer-1"};
  ASSERT_TRUE(server.ApplyMembership(viewer, Join(proto::MEMBER_ROLE_VIEWER)).ok());
  EXPECT_EQ(server.ApplyDetections(viewer, DoorAhead(0)).code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(server.Stats().detections_applied(), 0u);
}

// Markers: a disc in the class's colour, grey when a highlight view does not highlight its class,
// and none behind a nearer surface.
TEST(MapServerObjectsTest, MarkersAreColouredGreyOrHiddenBehindSurfaces) {
  const PinholeCamera camera{160, 120, 100, 100, 80, 60};
  const Eigen::Isometry3d T_W_C = CameraAt4m();
  const Eigen::Vector3d door_W(7, 7, 0.02);
  const Eigen::Vector2d px = camera.Project(T_W_C.inverse() * door_W);
  const cv::Point at(static_cast<int>(px.x()), static_cast<int>(px.y()));
  const auto draw = [&](bool grey, float surface_m) {
    cv::Mat bgr(120, 160, CV_8UC3, cv::Scalar(0, 0, 0));
    const cv::Mat depth(120, 160, CV_32FC1, cv::Scalar(surface_m));
    DrawObjectMarkers(camera, T_W_C, {ObjectMarker{"door", door_W, 0.45, grey}}, depth, &bgr);
    return bgr.at<cv::Vec3b>(at);
  };
  const cv::Vec3b colour = draw(false, 0.0f);  // no surface: nothing hides it
  EXPECT_GT(colour[1], 80);
  EXPECT_LT(colour[2], 40);
  const cv::Vec3b grey = draw(true, 0.0f);
  EXPECT_GT(grey[0], 50);
  EXPECT_EQ(grey[0], grey[1]);
  EXPECT_EQ(grey[1], grey[2]);
  const cv::Vec3b hidden = draw(false, 1.0f);  // a surface 1 m away, the door's floor beyond it
  EXPECT_EQ(hidden, cv::Vec3b(0, 0, 0));
}

// objects.detect_on_frames: a glasses frame of the office's corridor, looking at an open door
// across it, puts that door into the layer through the server's own detectors.
TEST(MapServerObjectsTest, TheServerDetectsDoorsInTheGlassesDepthFrames) {
  proto::ServerOptions options = DefaultServerOptions();
  options.mutable_objects()->set_detect_on_frames(true);
  options.mutable_objects()->set_frame_cloud_step_px(2);
  options.set_max_frames_per_s_per_client(0);
  MapServer server(options);
  const client::sim::OfficeScene office = client::sim::BuildOfficeScene(1, 0);
  // A south room's open door, seen from the corridor's far side.
  Eigen::Vector2d door = Eigen::Vector2d::Zero();
  for (const client::sim::OfficeObjectInfo& info : office.info) {
    if (info.class_id == client::sim::kOfficeDoor && info.door_open &&
        info.door_opening_centre_W.y() < client::sim::OfficeLayout::kCorridorSouthY + 0.5) {
      door = info.door_opening_centre_W;
      break;
    }
  }
  ASSERT_GT(door.norm(), 0.0);
  const PinholeCamera camera{320, 240, 160, 160, 160, 120};  // 90 degrees across
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.linear() << -1, 0, 0, 0, 0, -1, 0, -1, 0;  // optical axis along -y, image y down
  T_W_C.translation() =
      Eigen::Vector3d(door.x(), client::sim::OfficeLayout::kCorridorNorthY - 0.3, 1.2);
  const client::sim::ViewRender render = office.world.Render(camera, T_W_C);
  RgbdFrame frame;
  frame.camera = camera;
  frame.T_W_C = T_W_C;
  frame.depth_m = render.depth_m;
  frame.colour_bgr = cv::Mat(camera.height, camera.width, CV_8UC3, cv::Scalar(128, 128, 128));
  const ClientKey glasses{"office", "glasses-1"};
  for (int i = 0; i < 3; ++i) {  // three sightings make a static object
    frame.frame_index = i;
    frame.stamp_ns = (i + 1) * 100000000;
    const FrameReply reply = server.SubmitFrame(glasses, FrameToProto(frame, FrameEncoding{}));
    ASSERT_TRUE(reply.status.ok()) << reply.status.ToString();
  }
  std::optional<proto::ObjectLayer> layer = server.TakeObjectLayerUpdate();
  ASSERT_TRUE(layer.has_value());
  double nearest = std::numeric_limits<double>::infinity();
  for (const proto::LayerObject& o : layer->objects()) {
    if (o.class_name() != "door") continue;
    nearest = std::min(nearest, (Eigen::Vector2d(o.position_w(0), o.position_w(1)) - door).norm());
  }
  EXPECT_LE(nearest, 0.3) << layer->DebugString();
}

}  // namespace
}  // namespace paintbrush::server
