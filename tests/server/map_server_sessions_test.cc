// MapServer's shared sessions: members join with roles, a role refuses what it may not send (with
// a status, counted, the map untouched), a vanished client's resources are freed while its
// membership and view settings wait for its rejoin.
#include <gtest/gtest.h>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "server/map_server.h"

namespace paintbrush::server {
namespace {

proto::ServerOptions TestOptions() {
  proto::ServerOptions options = DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  return options;
}

proto::Membership Join(proto::MemberRole role) {
  proto::Membership m;
  m.set_role(role);
  return m;
}

const proto::MemberInfo* FindMember(const proto::ServerStats& stats, const std::string& client) {
  for (const proto::MemberInfo& m : stats.members()) {
    if (m.client_id() == client) return &m;
  }
  return nullptr;
}

class MapServerSessionsTest : public ::testing::Test {
 protected:
  MapServerSessionsTest()
      : server_(TestOptions()), room_(client::sim::RoomCamera(160, 120, 130), 3) {}

  proto::DepthFrame NextFrame() {
    Result<RgbdFrame> frame = room_.Next();
    EXPECT_TRUE(frame.ok());
    return FrameToProto(*frame, FrameEncoding{});
  }

  proto::ViewRequest Request() const {
    proto::ViewRequest request;
    request.set_encoding(proto::IMAGE_RAW);
    *request.mutable_intrinsics() = CameraToProto(room_.camera());
    *request.mutable_t_w_c() = PoseToProto(room_.trajectory().PoseAt(0.05));
    return request;
  }

  static proto::Command Stroke(uint64_t id) {
    proto::Command c;
    c.mutable_stroke()->set_stroke_id(id);
    c.mutable_stroke()->set_brush_radius_m(0.1f);
    for (float v : {0.1f, 0.2f, 1.5f, 0.2f, 0.2f, 1.5f}) c.mutable_stroke()->add_points_w(v);
    return c;
  }

  uint64_t ErrorCount(const char* code) const {
    const proto::ServerStats stats = server_.Stats();
    const auto it = stats.errors().find(code);
    return it == stats.errors().end() ? 0 : it->second;
  }

  MapServer server_;
  client::sim::RoomSequence room_;
  const ClientKey helper_{"street", "helper"};
  const ClientKey user_{"street", "user"};
  const ClientKey viewer_{"street", "viewer"};
};

TEST_F(MapServerSessionsTest, PoseOnlyMemberIsRefusedFramesAndStrokesAndTheMapIsUntouched) {
  ASSERT_TRUE(server_.ApplyMembership(helper_, Join(proto::MEMBER_ROLE_MAPPER)).ok());
  const Status joined = server_.ApplyMembership(user_, Join(proto::MEMBER_ROLE_POSE_ONLY));
  ASSERT_TRUE(joined.ok()) << joined.ToString();
  EXPECT_NE(joined.message().find("as pose-only, 2 members"), std::string::npos)
      << joined.message();
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(server_.SubmitFrame(helper_, NextFrame()).status.ok());
  const proto::RaycastView before = *server_.RenderView(helper_, Request());
  const proto::ServerStats stats_before = server_.Stats();

  const FrameReply frame = server_.SubmitFrame(user_, NextFrame());
  EXPECT_EQ(frame.status.code(), StatusCode::kPermissionDenied) << frame.status.ToString();
  EXPECT_NE(frame.status.message().find("pose-only"), std::string::npos);
  EXPECT_FALSE(frame.view.has_value());
  const Status stroke = server_.ApplyCommand(user_, Stroke(1));
  EXPECT_EQ(stroke.code(), StatusCode::kPermissionDenied) << stroke.ToString();
  proto::Command label;
  label.mutable_label()->set_class_name("tree");
  EXPECT_EQ(server_.ApplyCommand(user_, label).code(), StatusCode::kPermissionDenied);

  const proto::ServerStats stats = server_.Stats();
  EXPECT_EQ(stats.frames_fused(), stats_before.frames_fused());
  EXPECT_EQ(stats.active_voxels(), stats_before.active_voxels());
  EXPECT_EQ(stats.strokes_received(), 0u);
  EXPECT_EQ(ErrorCount("PERMISSION_DENIED"), 3u);
  const proto::MemberInfo* user = FindMember(stats, "user");
  ASSERT_NE(user, nullptr);
  EXPECT_EQ(user->role(), proto::MEMBER_ROLE_POSE_ONLY);
  EXPECT_EQ(user->refused_for_role(), 3u);
  EXPECT_EQ(user->strokes_held(), 0u);

  // What a pose-only member may do: views of the helper's map from its pose, its view settings.
  Result<proto::RaycastView> view = server_.RenderView(user_, Request());
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->depth(), before.depth());
  EXPECT_EQ(view->colour(), before.colour());
  proto::Command labels;
  labels.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
  EXPECT_TRUE(server_.ApplyCommand(user_, labels).ok());
  // The helper is served as before.
  EXPECT_TRUE(server_.SubmitFrame(helper_, NextFrame()).status.ok());
  EXPECT_TRUE(server_.ApplyCommand(helper_, Stroke(1)).ok());
}

TEST_F(MapServerSessionsTest, ViewerOnlyAsksForViews) {
  ASSERT_TRUE(server_.SubmitFrame(helper_, NextFrame()).status.ok());  // the implicit mapper
  ASSERT_TRUE(server_.ApplyMembership(viewer_, Join(proto::MEMBER_ROLE_VIEWER)).ok());
  EXPECT_TRUE(server_.RenderView(viewer_, Request()).ok());
  proto::Command mode;
  mode.mutable_mode()->set_mode(proto::TRAIN);
  EXPECT_EQ(server_.ApplyCommand(viewer_, mode).code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(server_.Stats().semantic_mode(), proto::ANNOTATE);
  EXPECT_EQ(server_.SubmitFrame(viewer_, NextFrame()).status.code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(server_.Stats().frames_fused(), 1u);
  const proto::ServerStats stats = server_.Stats();
  const proto::MemberInfo* helper = FindMember(stats, "helper");
  ASSERT_NE(helper, nullptr);
  EXPECT_TRUE(helper->implicit());
  EXPECT_EQ(helper->role(), proto::MEMBER_ROLE_MAPPER);
}

TEST_F(MapServerSessionsTest, OnlyMembersAreServedAndAJoinNeedsARole) {
  ASSERT_TRUE(server_.ApplyMembership(helper_, Join(proto::MEMBER_ROLE_MAPPER)).ok());
  ASSERT_TRUE(server_.ApplyMembership(user_, Join(proto::MEMBER_ROLE_POSE_ONLY)).ok());
  const ClientKey stranger{"street", "stranger"};
  Result<proto::RaycastView> refused = server_.RenderView(stranger, Request());
  EXPECT_EQ(refused.status().code(), StatusCode::kClientIdMismatch);
  EXPECT_NE(refused.status().message().find("has not joined"), std::string::npos);
  EXPECT_EQ(server_.ApplyMembership(stranger, proto::Membership()).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(
      server_.ApplyMembership({"street", std::string("bad\x01id")}, Join(proto::MEMBER_ROLE_VIEWER))
          .code(),
      StatusCode::kMalformedEnvelope);
  EXPECT_EQ(server_.Stats().members_size(), 2);

  // A leave drops the member: it is a stranger again.
  proto::Membership leave;
  leave.set_leave(true);
  EXPECT_TRUE(server_.ApplyMembership(user_, leave).ok());
  EXPECT_EQ(server_.ApplyMembership(user_, leave).code(), StatusCode::kNotFound);
  EXPECT_EQ(server_.RenderView(user_, Request()).status().code(), StatusCode::kClientIdMismatch);
  EXPECT_EQ(server_.Stats().members_size(), 1);
}

TEST_F(MapServerSessionsTest, AVanishedMemberIsFreedAndItsRejoinGetsItsSettingsBack) {
  ASSERT_TRUE(server_.ApplyMembership(helper_, Join(proto::MEMBER_ROLE_MAPPER)).ok());
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(server_.SubmitFrame(helper_, NextFrame()).status.ok());
  ASSERT_TRUE(server_.ApplyCommand(helper_, Stroke(1)).ok());
  proto::Command labels;
  labels.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
  ASSERT_TRUE(server_.ApplyCommand(helper_, labels).ok());
  proto::ViewRequest pointing = Request();
  for (float v : {0.0f, 0.0f, 2.0f}) pointing.add_laser_points_w(v);
  ASSERT_TRUE(server_.RenderView(helper_, pointing).ok());
  const proto::ServerStats holding = server_.Stats();
  const proto::MemberInfo* held = FindMember(holding, "helper");
  ASSERT_NE(held, nullptr);
  EXPECT_EQ(held->strokes_held(), 1u);
  EXPECT_EQ(held->cursor_points(), 1u);

  server_.MemberGone(helper_);
  server_.MemberGone(helper_);  // noticed once
  const proto::ServerStats gone = server_.Stats();
  const proto::MemberInfo* member = FindMember(gone, "helper");
  ASSERT_NE(member, nullptr);  // the session keeps it
  EXPECT_FALSE(member->present());
  EXPECT_EQ(member->vanished(), 1u);
  EXPECT_EQ(member->strokes_held(), 0u);
  EXPECT_EQ(member->cursor_points(), 0u);
  EXPECT_EQ(gone.frames_fused(), 3u);  // the map stays

  const Status rejoined = server_.ApplyMembership(helper_, Join(proto::MEMBER_ROLE_MAPPER));
  ASSERT_TRUE(rejoined.ok());
  EXPECT_NE(rejoined.message().find("rejoined"), std::string::npos) << rejoined.message();
  const proto::ServerStats back = server_.Stats();
  member = FindMember(back, "helper");
  ASSERT_NE(member, nullptr);
  EXPECT_TRUE(member->present());
  EXPECT_EQ(member->joins(), 2u);
  Result<proto::RaycastView> view = server_.RenderView(helper_, Request());
  ASSERT_TRUE(view.ok());
  EXPECT_EQ(view->content(), proto::VIEW_CONTENT_LABELS);  // its view settings came back
  proto::Command label;
  label.mutable_label()->set_stroke_id(1);
  label.mutable_label()->set_class_name("floor");
  EXPECT_EQ(server_.ApplyCommand(helper_, label).code(), StatusCode::kNotFound);  // freed
}

// A keyframe of the room at pose `T_W_C` (every 4th pixel, grey from colour) as the user's
// odometry `T_O_C` saw it.
proto::Command KeyframeAt(const client::sim::RoomSequence& room, const Eigen::Isometry3d& T_W_C,
                          const Eigen::Isometry3d& T_O_C, uint64_t index) {
  const client::RoomRender render = room.scene().Render(room.camera(), T_W_C);
  proto::Command c;
  proto::Keyframe* k = c.mutable_keyframe();
  k->set_frame_index(index);
  k->set_reason("join");
  *k->mutable_intrinsics() = CameraToProto(room.camera());
  *k->mutable_t_o_c() = PoseToProto(T_O_C);
  std::string grey;
  for (int v = 0; v < render.depth_m.rows; v += 4) {
    for (int u = 0; u < render.depth_m.cols; u += 4) {
      const float z = render.depth_m.at<float>(v, u);
      if (!(z > 0)) continue;
      const Eigen::Vector3d p = room.camera().Unproject(u, v, z);
      for (int i = 0; i < 3; ++i) k->add_points_c(static_cast<float>(p[i]));
      const cv::Vec3b px = render.colour_bgr.at<cv::Vec3b>(v, u);
      grey.push_back(static_cast<char>(0.114 * px[0] + 0.587 * px[1] + 0.299 * px[2]));
    }
  }
  k->set_grey(grey);
  return c;
}

double Metres(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm();
}
double Degrees(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return Eigen::AngleAxisd(a.linear().transpose() * b.linear()).angle() * 57.29577951308232;
}

// The user's odometry is off the map by a known offset; her keyframes are registered and, two
// agreeing, accepted; her views then come from her true pose, reached in steps of at most 2 cm
// and 0.5 degrees; a keyframe with the wrong appearance is rejected; her alignment survives her
// vanishing.
TEST_F(MapServerSessionsTest, KeyframesAlignAPoseOnlyMembersViewsInBoundedSteps) {
  ASSERT_TRUE(server_.ApplyMembership(helper_, Join(proto::MEMBER_ROLE_MAPPER)).ok());
  ASSERT_TRUE(server_.ApplyMembership(user_, Join(proto::MEMBER_ROLE_POSE_ONLY)).ok());
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(server_.SubmitFrame(helper_, NextFrame()).status.ok());
  const Eigen::Isometry3d T_W_C =
      room_.trajectory().PoseAt(client::sim::RoomSequence::FrameTimeS(9));
  Eigen::Isometry3d T_W_O = Eigen::Isometry3d::Identity();
  T_W_O.linear() =
      Eigen::AngleAxisd(0.026, Eigen::Vector3d(0.2, 1, 0.1).normalized()).toRotationMatrix();
  T_W_O.translation() = Eigen::Vector3d(0.06, -0.04, 0.03);
  const Eigen::Isometry3d T_O_C = T_W_O.inverse() * T_W_C;
  EXPECT_EQ(server_.ApplyCommand(helper_, KeyframeAt(room_, T_W_C, T_O_C, 9)).code(),
            StatusCode::kPermissionDenied);

  // The first keyframe waits for a second one that agrees (from another pose of her walk).
  const Status first = server_.ApplyCommand(user_, KeyframeAt(room_, T_W_C, T_O_C, 9));
  ASSERT_TRUE(first.ok()) << first.ToString();
  EXPECT_NE(first.message().find("awaiting"), std::string::npos) << first.message();
  const Eigen::Isometry3d T_W_C8 =
      room_.trajectory().PoseAt(client::sim::RoomSequence::FrameTimeS(8));
  const Status accepted =
      server_.ApplyCommand(user_, KeyframeAt(room_, T_W_C8, T_W_O.inverse() * T_W_C8, 8));
  ASSERT_TRUE(accepted.ok()) << accepted.ToString();
  EXPECT_NE(accepted.message().find("corrected"), std::string::npos) << accepted.message();
  proto::ViewRequest request = Request();
  *request.mutable_t_w_c() = PoseToProto(T_O_C);
  Eigen::Isometry3d previous = T_O_C;  // where her views were before: the alignment was identity
  int views = 0;
  for (; views < 20 && Metres(previous, T_W_C) + Degrees(previous, T_W_C) > 1e-6; ++views) {
    Result<proto::RaycastView> view = server_.RenderView(user_, request);
    ASSERT_TRUE(view.ok()) << view.status().ToString();
    const Eigen::Isometry3d at = PoseFromProto(view->t_w_c()).value();
    EXPECT_LE(Metres(previous, at), 0.02);
    EXPECT_LE(Degrees(previous, at), 0.5);
    previous = at;
  }
  EXPECT_GT(views, 2);  // the 8 cm correction takes several views
  EXPECT_LT(Metres(previous, T_W_C), 0.01);
  EXPECT_LT(Degrees(previous, T_W_C), 0.3);

  // The right geometry with the wrong appearance: rejected, the alignment stays.
  proto::Command wrong = KeyframeAt(room_, T_W_C, T_O_C, 10);
  std::string grey = wrong.keyframe().grey();
  for (size_t i = 0; i < grey.size(); ++i) grey[i] = static_cast<char>((i * 7919) % 251);
  wrong.mutable_keyframe()->set_grey(grey);
  const Status rejected = server_.ApplyCommand(user_, wrong);
  ASSERT_TRUE(rejected.ok());
  EXPECT_NE(rejected.message().find("rejected"), std::string::npos) << rejected.message();
  const proto::ServerStats stats = server_.Stats();
  const proto::MemberInfo* user = FindMember(stats, "user");
  ASSERT_NE(user, nullptr);
  EXPECT_EQ(user->alignments_accepted(), 1u);
  EXPECT_EQ(user->alignments_rejected(), 1u);
  ASSERT_EQ(user->alignment_history_size(), 3);
  EXPECT_FALSE(user->alignment_history(0).accepted());
  EXPECT_NE(user->alignment_history(0).verdict().find("awaiting"), std::string::npos);
  EXPECT_TRUE(user->alignment_history(1).accepted());
  EXPECT_FALSE(user->alignment_history(2).accepted());
  EXPECT_LT(Metres(PoseFromProto(user->t_w_o_applied()).value(), T_W_O), 0.01);

  // Vanished and back: the first view is already at her true pose.
  server_.MemberGone(user_);
  ASSERT_TRUE(server_.ApplyMembership(user_, Join(proto::MEMBER_ROLE_POSE_ONLY)).ok());
  Result<proto::RaycastView> again = server_.RenderView(user_, request);
  ASSERT_TRUE(again.ok());
  EXPECT_LT(Metres(PoseFromProto(again->t_w_c()).value(), T_W_C), 0.01);
}

}  // namespace
}  // namespace paintbrush::server
