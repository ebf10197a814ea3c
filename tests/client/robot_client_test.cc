// The robot's detections message: each detection in the map frame through the sensor's pose,
// with the scan's stamp, pose and height, and a confidence from the parts matched.
#include "client/robot_client.h"

#include <cmath>

#include <gtest/gtest.h>

#include "common/frame_codec.h"

namespace paintbrush::client {
namespace {

TEST(RobotClientTest, DetectionsArePlacedInTheMapFrameWithTheSensorPose) {
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T_W_S.translation() = Eigen::Vector3d(10, 5, 0.4);
  std::vector<objects::Detection> found(3);
  found[0].label = "door";
  found[0].position_S = {2.0f, 0.0f};  // 2 m ahead: along the map's +y
  found[0].width_m = 0.95f;
  found[1].label = "person";
  found[1].position_S = {1.0f, 1.0f};  // ahead and left: +y and -x
  found[1].parts = 1;
  found[2].label = "chair";
  found[2].parts = 3;
  found[2].top_layer_hit = true;
  const proto::Detections d = DetectionsToProto(found, T_W_S, 0.4f, 123456789, 17);
  EXPECT_EQ(d.stamp_ns(), 123456789);
  EXPECT_EQ(d.scan_index(), 17u);
  EXPECT_FLOAT_EQ(d.sensor_height_m(), 0.4f);
  EXPECT_LT((PoseFromProto(d.t_w_s()).value().matrix() - T_W_S.matrix()).norm(), 1e-12);
  ASSERT_EQ(d.detections_size(), 3);
  EXPECT_EQ(d.detections(0).class_name(), "door");
  EXPECT_NEAR(d.detections(0).position_w(0), 10.0, 1e-5);
  EXPECT_NEAR(d.detections(0).position_w(1), 7.0, 1e-5);
  EXPECT_NEAR(d.detections(0).position_w(2), 0.4, 1e-5);
  EXPECT_FLOAT_EQ(d.detections(0).size_m(), 0.95f);
  EXPECT_FLOAT_EQ(d.detections(0).confidence(), 1.0f);  // a gap has no parts
  EXPECT_NEAR(d.detections(1).position_w(0), 9.0, 1e-5);
  EXPECT_NEAR(d.detections(1).position_w(1), 6.0, 1e-5);
  EXPECT_FLOAT_EQ(d.detections(1).confidence(), 0.75f);  // one leg
  EXPECT_EQ(d.detections(2).parts(), 3);
  EXPECT_TRUE(d.detections(2).top_layer_hit());
  EXPECT_FLOAT_EQ(d.detections(2).confidence(), 1.0f);
}

}  // namespace
}  // namespace paintbrush::client
