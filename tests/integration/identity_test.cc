// Identity bound to the transport, over loopback without DDS Security: a real server process, the
// owner of a session (this test, one DDS participant) and impostors on other participants (another
// participant in this process, and a paintbrush-client process) that claim the owner's session and
// client ids, squat its session before it joins, switch global settings without the role, or
// write the server's streams. DDS domains 187 and 188.
#include <signal.h>

#include <chrono>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "common/transport/dds_transport.h"
#include "common/transport/remote_map_service.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::StatsWhen;
using testing::TempPath;
using transport::Envelope;
using transport::MessageKind;

std::unique_ptr<ChildProcess> StartIdentityServer(int domain, const std::string& name) {
  return StartServer(domain, name, "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n", 60);
}

std::unique_ptr<client::sim::StreetSimulator> Street() {
  client::sim::StreetSimOptions options;
  options.seed = 3;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 250;
  auto sim = client::sim::StreetSimulator::Create(options);
  EXPECT_TRUE(sim.ok());
  return sim.ok() ? std::move(sim).value() : nullptr;
}

proto::Command StrokeOfClass(const client::sim::SimFrame& frame, uint8_t class_id) {
  proto::Command stroke;
  stroke.mutable_stroke()->set_stroke_id(1);
  stroke.mutable_stroke()->set_brush_radius_m(0.15f);
  for (int v = 0; v < frame.depth_m.rows; v += 4) {
    for (int u = 0; u < frame.depth_m.cols; u += 4) {
      const float z = frame.depth_m.at<float>(v, u);
      if (frame.class_id.at<uint8_t>(v, u) != class_id || !(z > 0.5f && z < 12.0f)) continue;
      const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, v, z);
      for (int c = 0; c < 3; ++c) stroke.mutable_stroke()->add_points_w(static_cast<float>(p[c]));
    }
  }
  return stroke;
}

proto::Command Label(const std::string& name) {
  proto::Command c;
  c.mutable_label()->set_class_name(name);
  return c;
}

proto::Command View(proto::ViewContent content) {
  proto::Command c;
  c.mutable_view()->set_content(content);
  return c;
}

proto::Command Mode(proto::SemanticMode mode) {
  proto::Command c;
  c.mutable_mode()->set_mode(mode);
  return c;
}

proto::ViewRequest RequestAt(const RgbdFrame& frame, uint64_t id) {
  proto::ViewRequest request;
  request.set_request_id(id);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(frame.camera);
  *request.mutable_t_w_c() = PoseToProto(frame.T_W_C);
  return request;
}

// A second DDS participant claiming `client` of `session`: its messages are not answered, so it
// waits only briefly.
std::unique_ptr<RemoteMapService> Impostor(int domain, const std::string& session,
                                           const std::string& client) {
  auto impostor = testing::Connect(domain, session, client);
  if (impostor) impostor->set_reply_timeout_s(0.5);
  return impostor;
}

// The owner maps and labels; an impostor with the owner's session and client ids (another DDS
// participant) sends a stroke, a label of a new class, a view setting, a leave and a join: every
// one is refused unanswered and counted, and the owner's map, labels, views and membership are as
// they were.
TEST(IdentityTest, ImpostorWithTheOwnersIdsChangesNothing) {
  constexpr int kDomain = 187;
  auto server = StartIdentityServer(kDomain, "identity_impostor");
  auto owner = testing::Connect(kDomain, "walk", "owner");
  ASSERT_TRUE(owner);
  ASSERT_TRUE(owner->Join(proto::MEMBER_ROLE_MAPPER).ok());
  ASSERT_FALSE(owner->server_writer().empty());
  auto sim = Street();
  ASSERT_TRUE(sim);
  for (int i = 0; i <= 10; i += 2) {
    ASSERT_TRUE(owner->SubmitFrame(FrameToProto(sim->LeftRgbd(i), FrameEncoding{})).status.ok());
  }
  const client::sim::SimFrame frame = sim->Frame(10);
  const uint8_t road =
      frame.class_id.at<uint8_t>(frame.class_id.rows - 10, frame.class_id.cols / 2);
  ASSERT_TRUE(owner->SendCommand(StrokeOfClass(frame, road)).ok());
  ASSERT_TRUE(owner->SendCommand(Label("road")).ok());
  ASSERT_TRUE(owner->SendCommand(View(proto::VIEW_CONTENT_LABELS)).ok());
  Result<proto::ServerStats> before = owner->GetStats();
  ASSERT_TRUE(before.ok());
  ASSERT_GT(before->voxels_user_labelled(), 0u);
  Result<proto::RaycastView> view_before = owner->RequestView(RequestAt(sim->LeftRgbd(10), 1));
  ASSERT_TRUE(view_before.ok()) << view_before.status().ToString();
  ASSERT_EQ(view_before->content(), proto::VIEW_CONTENT_LABELS);

  auto impostor = Impostor(kDomain, "walk", "owner");
  ASSERT_TRUE(impostor);
  proto::Command stroke = StrokeOfClass(frame, road);
  stroke.mutable_stroke()->set_stroke_id(2);
  EXPECT_EQ(impostor->SendCommand(stroke).code(), StatusCode::kTimeout);
  EXPECT_EQ(impostor->SendCommand(Label("graffiti")).code(), StatusCode::kTimeout);
  EXPECT_EQ(impostor->SendCommand(View(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS)).code(),
            StatusCode::kTimeout);
  EXPECT_FALSE(impostor->SubmitFrame(FrameToProto(sim->LeftRgbd(12), FrameEncoding{})).status.ok());
  EXPECT_EQ(impostor->Join(proto::MEMBER_ROLE_VIEWER).code(), StatusCode::kTimeout);
  EXPECT_EQ(impostor->Leave().code(), StatusCode::kTimeout);

  const proto::ServerStats after = StatsWhen(*owner, 10.0, [](const proto::ServerStats& s) {
    return s.impersonations_refused() >= 9;  // 3 commands, a frame, 4 join attempts, a leave
  });
  EXPECT_GE(after.impersonations_refused(), 9u);
  EXPECT_EQ(after.frames_fused(), before->frames_fused());
  EXPECT_EQ(after.strokes_received(), before->strokes_received());
  EXPECT_EQ(after.voxels_user_labelled(), before->voxels_user_labelled());
  EXPECT_EQ(after.classes_size(), before->classes_size());
  for (const proto::ClassInfo& c : after.classes()) EXPECT_NE(c.name(), "graffiti");
  ASSERT_EQ(after.members_size(), 1);
  EXPECT_EQ(after.members(0).client_id(), "owner");
  EXPECT_EQ(after.members(0).role(), proto::MEMBER_ROLE_MAPPER);
  EXPECT_EQ(after.members(0).joins(), 1u);
  Result<proto::RaycastView> view_after = owner->RequestView(RequestAt(sim->LeftRgbd(10), 2));
  ASSERT_TRUE(view_after.ok()) << view_after.status().ToString();
  EXPECT_EQ(view_after->content(), proto::VIEW_CONTENT_LABELS);
  EXPECT_EQ(view_after->depth(), view_before->depth());
  // Nothing of the impostor reached the owner as an answer.
  EXPECT_EQ(owner->ForgedIgnored(), 0u);
  EXPECT_TRUE(owner->SubmitFrame(FrameToProto(sim->LeftRgbd(12), FrameEncoding{})).status.ok());
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// Squatting: before the owner connects, an impostor sends commands under the owner's ids and
// under its own in the owner's session (binding them by sending). The owner's join takes the
// session: the squatters are displaced, the owner's frames are accepted, the squatters' next
// messages are refused. A member without the mapper role (a paintbrush-client process) cannot
// switch the semantic mode; a closed session refuses a join without its token.
TEST(IdentityTest, SquattersCannotLockOutTheOwnerAndGlobalSettingsNeedTheRole) {
  constexpr int kDomain = 188;
  auto server = StartIdentityServer(kDomain, "identity_squat");
  // One binds the owner's client id (in another session), one the owner's session (under its own
  // id), both by sending: each becomes an implicit mapper, as a single client without a join is.
  auto squatter = Impostor(kDomain, "elsewhere", "owner");
  auto squatter_own = Impostor(kDomain, "walk", "squatter");
  ASSERT_TRUE(squatter && squatter_own);
  squatter->set_reply_timeout_s(5.0);
  squatter_own->set_reply_timeout_s(5.0);
  EXPECT_TRUE(squatter->SendCommand(View(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS)).ok());
  EXPECT_TRUE(squatter_own->SendCommand(View(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS)).ok());

  proto::TransportOptions transport = testing::Transport(kDomain);
  auto owner = RemoteMapService::Connect(transport, "walk", "owner", 20.0);
  ASSERT_TRUE(owner.ok());
  (*owner)->set_session_token("owner's secret");
  const Status joined = (*owner)->Join(proto::MEMBER_ROLE_MAPPER);
  ASSERT_TRUE(joined.ok()) << joined.ToString();
  auto sim = Street();
  ASSERT_TRUE(sim);
  for (int i = 0; i < 3; ++i) {
    const FrameReply reply = (*owner)->SubmitFrame(FrameToProto(sim->LeftRgbd(i), FrameEncoding{}));
    EXPECT_TRUE(reply.status.ok()) << reply.status.ToString();
  }
  // The squatter's settings went with it: the owner's views are the default colour ones.
  Result<proto::RaycastView> view = (*owner)->RequestView(RequestAt(sim->LeftRgbd(2), 1));
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->content(), proto::VIEW_CONTENT_COLOUR);
  // Refused unanswered (its status reader sees the owner's answers, so its own result is moot).
  squatter->set_reply_timeout_s(0.5);
  squatter->SendCommand(Mode(proto::TRAIN));
  EXPECT_EQ(squatter_own->SendCommand(Mode(proto::TRAIN)).code(), StatusCode::kClientIdMismatch);

  // A second process joins the closed session without the token, then another one with it as
  // pose-only and asks for training: refused for its role.
  const std::string config = TempPath("identity_squat.client.pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                           "seed: 3 }\nsession_id: \"walk\"\n";
  ChildProcess no_token(
      {BinaryPath("paintbrush-client"), "--config", config, "--domain", std::to_string(kDomain),
       "--client-id", "intruder", "--role", "mapper", "--no-stream", "--command", "train"},
      TempPath("identity_squat.no_token.log"));
  EXPECT_NE(no_token.Wait(30.0).value_or(0), 0) << no_token.Log();
  EXPECT_NE(no_token.Log().find("session token"), std::string::npos) << no_token.Log();
  std::ofstream(config, std::ios::app) << "session_token: \"owner's secret\"\n";
  ChildProcess pose_only(
      {BinaryPath("paintbrush-client"), "--config", config, "--domain", std::to_string(kDomain),
       "--client-id", "user", "--role", "pose-only", "--no-stream", "--command", "train"},
      TempPath("identity_squat.pose_only.log"));
  pose_only.Wait(30.0);
  EXPECT_NE(pose_only.Log().find("PERMISSION_DENIED"), std::string::npos) << pose_only.Log();

  const proto::ServerStats stats = StatsWhen(**owner, 10.0, [](const proto::ServerStats& s) {
    return s.joins_refused_token() >= 1 && testing::CountOf(s.errors(), "PERMISSION_DENIED") >= 2;
  });
  EXPECT_EQ(stats.semantic_mode(), proto::ANNOTATE);
  EXPECT_EQ(stats.frames_fused(), 3u);
  EXPECT_GE(stats.implicit_members_displaced(), 1u);
  EXPECT_GE(stats.impersonations_refused(), 1u);
  EXPECT_GE(stats.joins_refused_token(), 1u);
  for (const proto::MemberInfo& m : stats.members()) {
    EXPECT_NE(m.client_id(), "squatter");
    EXPECT_NE(m.client_id(), "intruder");
    if (m.client_id() == "owner") {
      EXPECT_FALSE(m.implicit());
      EXPECT_EQ(m.writer().size(), 32u);  // bound to the owner's participant
    }
    if (m.client_id() == "user") {
      EXPECT_EQ(m.refused_for_role(), 1u);
    }
  }
  // The owner (a mapper) may switch the mode.
  EXPECT_TRUE((*owner)->SendCommand(Mode(proto::TRAIN)).ok());
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// Forgeries of the server's streams by another participant: RATE_LIMITED statuses for the
// owner's next messages, views, and a statistics writer that outlives the server. The owner
// pinned the server at its join: it ignores them (counted), every frame is acknowledged, and it
// notices the server's death although the forged statistics writer is alive.
TEST(IdentityTest, ClientIgnoresServerStreamsWrittenByAnotherParticipant) {
  constexpr int kDomain = 189;
  auto server = StartIdentityServer(kDomain, "identity_forged");
  auto owner = testing::Connect(kDomain, "walk", "owner");
  ASSERT_TRUE(owner);
  ASSERT_TRUE(owner->Join(proto::MEMBER_ROLE_MAPPER).ok());

  auto forger = transport::Participant::Create(kDomain);
  ASSERT_TRUE(forger.ok());
  // Without DDS Security anyone may write in the owner's partition.
  const std::string owners = transport::ClientPartition(transport::kDefaultPartition, "owner");
  auto statuses = transport::EnvelopeWriter::Create(**forger, MessageKind::kStatus, owners);
  auto views = transport::EnvelopeWriter::Create(**forger, MessageKind::kRaycastView, owners);
  auto stats = transport::EnvelopeWriter::Create(**forger, MessageKind::kServerStats);
  ASSERT_TRUE(statuses.ok() && views.ok() && stats.ok());
  ASSERT_TRUE((*statuses)->WaitForReaders(1, 10.0) && (*views)->WaitForReaders(1, 10.0));
  constexpr int kForged = 40;
  for (int i = 0; i < kForged; ++i) {
    proto::Status refused;
    refused.set_code(proto::RATE_LIMITED);
    refused.set_message("forged");
    refused.set_seq(i + 2);  // the owner's next messages (its join was 1)
    Envelope e;
    e.session_id = "walk";
    e.client_id = "owner";
    e.seq = i + 1;
    e.kind = static_cast<int32_t>(MessageKind::kStatus);
    e.payload = refused.SerializeAsString();
    ASSERT_TRUE((*statuses)->Write(e).ok());
  }
  proto::RaycastView fake;
  fake.set_request_id(1);
  fake.set_after_frame(true);
  Envelope view_envelope{"walk",
                         "owner",
                         1,
                         0,
                         static_cast<int32_t>(MessageKind::kRaycastView),
                         fake.SerializeAsString(),
                         ""};
  ASSERT_TRUE((*views)->Write(view_envelope).ok());
  proto::ServerStats alive;
  alive.set_frames_fused(999);
  Envelope stats_envelope{"server",
                          "server",
                          1,
                          WallClockNs() + 1'000'000'000'000,
                          static_cast<int32_t>(MessageKind::kServerStats),
                          alive.SerializeAsString(),
                          ""};
  ASSERT_TRUE((*stats)->Write(stats_envelope).ok());
  (*statuses)->Flush(5.0);

  auto sim = Street();
  ASSERT_TRUE(sim);
  for (int i = 0; i < 6; ++i) {
    proto::DepthFrame frame = FrameToProto(sim->LeftRgbd(i), FrameEncoding{});
    frame.set_want_view(i == 1);
    const FrameReply reply = owner->SubmitFrame(frame);
    EXPECT_TRUE(reply.status.ok()) << i << ": " << reply.status.ToString();
    if (i == 1) {
      ASSERT_TRUE(reply.view.has_value());
      EXPECT_GT(reply.view->depth().size(), 0u);  // the server's view, not the empty forgery
    }
  }
  Result<proto::ServerStats> real = owner->GetStats();
  ASSERT_TRUE(real.ok());
  EXPECT_EQ(real->frames_fused(), 6u);
  EXPECT_GE(owner->ForgedIgnored(), static_cast<uint64_t>(kForged));

  // The server dies; the forged statistics writer lives on and is not taken for it.
  server->Signal(SIGKILL);
  server->Wait(5.0);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  while (!owner->ServerVanished() && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  EXPECT_TRUE(owner->ServerVanished());
  EXPECT_GT((*stats)->MatchedReaders(), 0);
}

}  // namespace
}  // namespace paintbrush
