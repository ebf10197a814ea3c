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
  const proto::MemberInfo* helper = FindMember(server_.Stats(), "helper");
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
  const proto::MemberInfo* held = FindMember(server_.Stats(), "helper");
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
  member = FindMember(server_.Stats(), "helper");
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

}  // namespace
}  // namespace paintbrush::server
