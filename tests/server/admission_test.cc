// The cost model at the edge: messages that are well formed but would cost the server without
// bound (a focal length near zero, a huge field of view, a principal point far off the image,
// oversized images and views) are refused before any work, counted, and leave the map as it was.
#include "server/admission.h"

#include <chrono>
#include <thread>

#include <gtest/gtest.h>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "server/map_server.h"
#include "tests/watchdog.h"

namespace paintbrush::server {
namespace {

using paintbrush::testing::WithWatchdog;

proto::ServerOptions TestOptions() {
  proto::ServerOptions options = DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  return options;
}

class AdmissionTest : public ::testing::Test {
 protected:
  AdmissionTest() : server_(TestOptions()), source_(client::sim::RoomCamera(160, 120, 130), 3) {}

  proto::DepthFrame NextFrame() {
    Result<RgbdFrame> frame = source_.Next();
    EXPECT_TRUE(frame.ok());
    return FrameToProto(*frame, FrameEncoding{});
  }

  void FuseFrames(int count) {
    for (int i = 0; i < count; ++i)
      ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
  }

  proto::ViewRequest RequestFor(const PinholeCamera& camera) const {
    proto::ViewRequest request;
    request.set_request_id(7);
    *request.mutable_intrinsics() = CameraToProto(camera);
    *request.mutable_t_w_c() = PoseToProto(source_.trajectory().PoseAt(0.1));
    return request;
  }

  uint64_t ErrorCount(const char* code) const {
    const proto::ServerStats stats = server_.Stats();
    const auto it = stats.errors().find(code);
    return it == stats.errors().end() ? 0 : it->second;
  }

  uint64_t RefusalCount(const std::string& limit) const {
    const proto::ServerStats stats = server_.Stats();
    const auto it = stats.refusals().find(limit);
    return it == stats.refusals().end() ? 0 : it->second;
  }

  // The view request is refused with INVALID_FRAME_SIZE naming `limit`, within the watchdog.
  void ExpectViewRefused(const proto::ViewRequest& request, const std::string& limit) {
    const uint64_t before = ErrorCount("INVALID_FRAME_SIZE");
    const uint64_t limit_before = RefusalCount(limit);
    const Result<proto::RaycastView> view =
        WithWatchdog(20.0, "RenderView", [&] { return server_.RenderView(alice_, request); });
    ASSERT_FALSE(view.ok());
    EXPECT_EQ(view.status().code(), StatusCode::kInvalidFrameSize);
    EXPECT_NE(view.status().message().find(limit), std::string::npos) << view.status().message();
    EXPECT_EQ(ErrorCount("INVALID_FRAME_SIZE"), before + 1);
    EXPECT_EQ(RefusalCount(limit), limit_before + 1);
  }

  // The frame is refused with INVALID_FRAME_SIZE naming `limit`; the map is unchanged.
  void ExpectFrameRefused(const proto::DepthFrame& frame, const std::string& limit) {
    const proto::ServerStats before = server_.Stats();
    const FrameReply reply =
        WithWatchdog(20.0, "SubmitFrame", [&] { return server_.SubmitFrame(alice_, frame); });
    EXPECT_EQ(reply.status.code(), StatusCode::kInvalidFrameSize) << reply.status.ToString();
    EXPECT_NE(reply.status.message().find(limit), std::string::npos) << reply.status.message();
    const proto::ServerStats after = server_.Stats();
    EXPECT_EQ(after.frames_fused(), before.frames_fused());
    EXPECT_EQ(after.active_voxels(), before.active_voxels());
    EXPECT_EQ(after.memory_bytes(), before.memory_bytes());
  }

  MapServer server_;
  client::sim::RoomSequence source_;
  const ClientKey alice_{"session-a", "alice"};
};

TEST_F(AdmissionTest, ZeroFocalLengthViewIsRefusedBeforeAnyRay) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(3));
  PinholeCamera camera = source_.camera();
  camera.fx = camera.fy = 1e-6;
  ExpectViewRefused(RequestFor(camera), "admission.max_fov_deg");
  // The server still renders a sane view afterwards.
  const Result<proto::RaycastView> view = server_.RenderView(alice_, RequestFor(source_.camera()));
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_GT(view->hit_fraction(), 0.9f);
}

TEST_F(AdmissionTest, ZeroFocalLengthFrameIsRefusedAndTheMapUnchanged) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(2));
  proto::DepthFrame frame = NextFrame();
  frame.mutable_intrinsics()->set_fx(1e-6);
  frame.mutable_intrinsics()->set_fy(1e-6);
  ExpectFrameRefused(frame, "admission.max_fov_deg");
  frame.set_want_view(true);
  ExpectFrameRefused(frame, "admission.max_fov_deg");
}

TEST_F(AdmissionTest, FieldOfViewAndPrincipalPointMustBeSane) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(2));
  const PinholeCamera good = source_.camera();  // 160x120, f = 130: 63 degrees across
  PinholeCamera wide = good;
  wide.fx = wide.fy = 0.5 * good.width / std::tan(0.5 * 175.0 * M_PI / 180.0);
  ExpectViewRefused(RequestFor(wide), "admission.max_fov_deg");
  PinholeCamera narrow = good;
  narrow.fx = narrow.fy = 1e7;
  ExpectViewRefused(RequestFor(narrow), "admission.min_fov_deg");
  PinholeCamera off = good;
  off.cx = 20.0 * good.width;
  ExpectViewRefused(RequestFor(off), "admission.max_principal_point_outside");
  off = good;
  off.cy = -5.0 * good.height;
  ExpectViewRefused(RequestFor(off), "admission.max_principal_point_outside");
  // A wide but sane lens (150 degrees) is fine.
  PinholeCamera fisheye_ish = good;
  fisheye_ish.fx = fisheye_ish.fy = 0.5 * good.width / std::tan(0.5 * 150.0 * M_PI / 180.0);
  EXPECT_TRUE(server_.RenderView(alice_, RequestFor(fisheye_ish)).ok());
}

TEST_F(AdmissionTest, OversizedViewsAndFramesAreRefusedBySize) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(1));
  const PinholeCamera big = PinholeCamera::Centred(8192, 8192, 6000.0);
  ExpectViewRefused(RequestFor(big), "admission.max_view_pixels");
  proto::DepthFrame frame = NextFrame();
  *frame.mutable_intrinsics() = CameraToProto(big);
  ExpectFrameRefused(frame, "admission.max_frame_pixels");
}

TEST_F(AdmissionTest, PosesFarFromTheMapAreRefused) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(1));
  proto::DepthFrame frame = NextFrame();
  frame.mutable_t_w_c()->set_matrix_row_major(3, 1e12);  // x of the translation
  const FrameReply reply = server_.SubmitFrame(alice_, frame);
  EXPECT_EQ(reply.status.code(), StatusCode::kInvalidPose) << reply.status.ToString();
  EXPECT_NE(reply.status.message().find("admission.max_abs_coordinate_m"), std::string::npos);
}

// A stroke of `points` points `spacing_m` apart along x from (0, 0, 2), with this brush radius.
proto::Command LineStroke(uint64_t id, int points, double spacing_m, float radius_m) {
  proto::Command c;
  proto::LaserStroke* stroke = c.mutable_stroke();
  stroke->set_stroke_id(id);
  stroke->set_brush_radius_m(radius_m);
  for (int i = 0; i < points; ++i) {
    stroke->add_points_w(static_cast<float>(i * spacing_m));
    stroke->add_points_w(0.0f);
    stroke->add_points_w(2.0f);
  }
  return c;
}

// The brush bomb: strokes whose label would visit millions of voxels are refused when they
// arrive, naming the limit; the label command then finds no stroke. A modest stroke is kept.
TEST_F(AdmissionTest, BrushBombsAreRefusedWhenTheStrokeArrives) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(1));
  const auto expect_refused = [&](const proto::Command& stroke, const std::string& limit) {
    const uint64_t before = ErrorCount("INVALID_ARGUMENT");
    const Status s = server_.ApplyCommand(alice_, stroke);
    EXPECT_EQ(s.code(), StatusCode::kInvalidArgument) << s.ToString();
    EXPECT_NE(s.message().find(limit), std::string::npos) << s.message();
    EXPECT_EQ(ErrorCount("INVALID_ARGUMENT"), before + 1);
    EXPECT_EQ(RefusalCount(limit), 1u);
  };
  // The trial's bomb: points 10 m apart with a 2 m brush (refused for the brush), and points
  // farther apart than a laser dot jumps.
  expect_refused(LineStroke(1, 40, 50.0, 0.5f), "admission.max_stroke_spacing_m");
  expect_refused(LineStroke(2, 4, 0.5, 2.0f), "admission.max_brush_radius_m");
  expect_refused(LineStroke(3, 2000, 0.3, 0.5f), "admission.max_stroke_length_m");
  // 100 000 points 1 mm apart with a 1 m brush: each point's cube holds 51^3 voxels.
  expect_refused(LineStroke(4, 100000, 0.001, 1.0f), "admission.max_label_voxel_visits");
  proto::Command far = LineStroke(5, 3, 0.1, 0.1f);
  far.mutable_stroke()->set_points_w(0, 3e8f);
  expect_refused(far, "admission.max_abs_coordinate_m");
  proto::Command label;
  label.mutable_label()->set_stroke_id(1);
  label.mutable_label()->set_class_name("bomb");
  EXPECT_EQ(server_.ApplyCommand(alice_, label).code(), StatusCode::kNotFound);
  EXPECT_TRUE(server_.ApplyCommand(alice_, LineStroke(6, 50, 0.02, 0.08f)).ok());
}

// View requests are rate-limited per client (a one-second burst), counted per limit; another
// client keeps its own budget.
TEST_F(AdmissionTest, ViewRequestFloodsAreRateLimitedPerClient) {
  ASSERT_NO_FATAL_FAILURE(FuseFrames(1));
  // Small views, so that the flood is quick.
  const proto::ViewRequest request = RequestFor(PinholeCamera::Centred(32, 24, 26.0));
  int rendered = 0, limited = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 100; ++i) {
    const StatusCode code = server_.RenderView(alice_, request).status().code();
    rendered += code == StatusCode::kOk;
    limited += code == StatusCode::kRateLimited;
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double rate = DefaultAdmissionOptions().max_view_requests_per_s_per_client();
  EXPECT_GE(rendered, rate);
  // The burst, plus what refills while the loop runs.
  EXPECT_LE(rendered, rate + rate * elapsed_s + 1);
  EXPECT_GT(limited, 0);
  EXPECT_EQ(rendered + limited, 100);
  EXPECT_EQ(RefusalCount("admission.max_view_requests_per_s_per_client"),
            static_cast<uint64_t>(limited));
  EXPECT_TRUE(server_.RenderView({"session-b", "bob"}, request).ok());
}

proto::Command ColourViewCommand() {
  proto::Command command;
  command.mutable_view()->set_content(proto::VIEW_CONTENT_COLOUR);
  return command;
}

// The rotating-id flood: new client ids are admitted at a bounded global rate, so that a flood
// under ever new ids cannot pass every per-id limit; clients already known are served throughout.
TEST(FairSharingTest, NewClientIdsAreAdmittedAtABoundedRate) {
  proto::ServerOptions options = TestOptions();
  MapServer server(options);
  const ClientKey alice{"session-a", "alice"};
  ASSERT_TRUE(server.ApplyCommand(alice, ColourViewCommand()).ok());
  int admitted = 0, limited = 0, alice_ok = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 300; ++i) {
    const std::string id = "mallory-" + std::to_string(i);
    const StatusCode code = server.ApplyCommand({"s-" + id, id}, ColourViewCommand()).code();
    admitted += code == StatusCode::kOk;
    limited += code == StatusCode::kRateLimited;
    if (i % 2 == 0) alice_ok += server.ApplyCommand(alice, ColourViewCommand()).ok();
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double rate = DefaultAdmissionOptions().max_new_clients_per_s();
  EXPECT_LE(admitted, rate + rate * elapsed_s + 1);
  EXPECT_EQ(admitted + limited, 300);
  EXPECT_EQ(alice_ok, 150);  // within alice's own command budget (200 a second)
  const proto::ServerStats stats = server.Stats();
  EXPECT_EQ(stats.refusals().at("admission.max_new_clients_per_s"), static_cast<uint64_t>(limited));
  EXPECT_LE(stats.clients_seen(), static_cast<uint64_t>(admitted) + 1);
}

// The refusal of an unseen client over the new-id budget is told apart (the DDS side counts it
// without answering); other refusals, rate limits among them, are not.
TEST(FairSharingTest, UnadmittedClientRefusalsAreToldApart) {
  proto::AdmissionOptions options = DefaultAdmissionOptions();
  options.set_max_new_clients_per_s(1);
  Admission admission(options);
  std::vector<std::string> forgotten;
  ASSERT_TRUE(admission.AdmitClient("first", "", &forgotten).ok());
  Status refused = Status::Ok();
  for (int i = 0; i < 5 && refused.ok(); ++i) {
    refused = admission.AdmitClient("new-" + std::to_string(i), "", &forgotten);
  }
  ASSERT_EQ(refused.code(), StatusCode::kRateLimited);
  EXPECT_TRUE(Admission::IsUnadmittedClient(refused)) << refused.message();
  EXPECT_TRUE(admission.AdmitClient("first", "", &forgotten).ok());  // seen clients still pass
  Status views = Status::Ok();
  for (int i = 0; i < 1000 && views.ok(); ++i) views = admission.AdmitViewRequest("first");
  ASSERT_EQ(views.code(), StatusCode::kRateLimited);
  EXPECT_FALSE(Admission::IsUnadmittedClient(views)) << views.message();
  EXPECT_FALSE(Admission::IsUnadmittedClient(Status::Ok()));
  EXPECT_FALSE(Admission::IsUnadmittedClient(
      Status(StatusCode::kInvalidArgument, "x (limit admission.max_new_clients_per_s)")));
}

// A participant flooding under ever new ids spends its own new-client budget, not everyone's: a
// client of another participant is still admitted (with one global budget only, it was not).
TEST(FairSharingTest, OneParticipantsFloodOfNewIdsLeavesRoomForOthers) {
  proto::AdmissionOptions options = DefaultAdmissionOptions();
  options.set_max_new_clients_per_s(20);
  options.set_max_new_clients_per_s_per_participant(5);
  Admission admission(options);
  std::vector<std::string> forgotten;
  int admitted = 0;
  Status last = Status::Ok();
  for (int i = 0; i < 1000; ++i) {
    last = admission.AdmitClient("flood-" + std::to_string(i), "participant-a", &forgotten);
    admitted += last.ok();
  }
  EXPECT_LE(admitted, 6) << "at most the participant's one-second burst (and a refill)";
  EXPECT_TRUE(Admission::IsUnadmittedClient(last)) << last.message();
  EXPECT_NE(last.message().find("admission.max_new_clients_per_s_per_participant"),
            std::string::npos)
      << last.message();
  EXPECT_TRUE(admission.AdmitClient("alice", "participant-b", &forgotten).ok())
      << "another participant's new client gets in during the flood";
  EXPECT_GE(admission.Refusals().at("admission.max_new_clients_per_s_per_participant"), 990u);
  // In-process callers (no participant) still spend only the global budget.
  EXPECT_TRUE(admission.AdmitClient("local", "", &forgotten).ok());
}

// Idle clients' state is pruned after the timeout: their implicit memberships, buckets and strokes
// go, so a flood that stopped leaves nothing behind.
TEST(FairSharingTest, IdleClientStateIsPruned) {
  proto::ServerOptions options = TestOptions();
  options.mutable_admission()->set_client_idle_timeout_s(0.3);
  options.mutable_admission()->set_max_new_clients_per_s(1000);
  ASSERT_TRUE(ValidateServerOptions(options).ok());
  MapServer server(options);
  for (int i = 0; i < 50; ++i) {
    const std::string id = "visitor-" + std::to_string(i);
    ASSERT_TRUE(server.ApplyCommand({"s-" + id, id}, ColourViewCommand()).ok());
  }
  EXPECT_EQ(server.Stats().members_size(), 50);
  std::this_thread::sleep_for(std::chrono::milliseconds(700));
  const ClientKey late{"session-late", "late"};
  ASSERT_TRUE(server.ApplyCommand(late, ColourViewCommand()).ok());
  EXPECT_EQ(server.Stats().members_size(), 1);
  // A pruned client is a new client again, and its session is free.
  EXPECT_TRUE(server.ApplyCommand({"s-visitor-3", "visitor-3"}, ColourViewCommand()).ok());
  EXPECT_EQ(server.Stats().members_size(), 2);
  // clients_seen counts the (session, client) pairs ever bound, pruned or not.
  EXPECT_EQ(server.Stats().clients_seen(), 51u);
}

TEST(AdmissionOptionsTest, DeployFileHoldsTheDefaultsAndRangesAreChecked) {
  proto::ServerOptions deployed;
  ASSERT_TRUE(
      MergeOptionsFile(std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/server.pbtxt", &deployed)
          .ok());
  EXPECT_EQ(deployed.admission().SerializeAsString(),
            DefaultAdmissionOptions().SerializeAsString());
  EXPECT_TRUE(ValidateServerOptions(DefaultServerOptions()).ok());
  proto::ServerOptions bad = DefaultServerOptions();
  bad.mutable_admission()->set_max_fov_deg(179);
  EXPECT_NE(ValidateServerOptions(bad).message().find("admission.max_fov_deg"), std::string::npos);
  bad = DefaultServerOptions();
  bad.mutable_admission()->set_max_view_pixels(0);
  EXPECT_NE(ValidateServerOptions(bad).message().find("admission.max_view_pixels"),
            std::string::npos);
  bad = DefaultServerOptions();
  bad.mutable_admission()->set_views_wait_for_frame_pixels(-1);
  EXPECT_NE(ValidateServerOptions(bad).message().find("admission.views_wait_for_frame_pixels"),
            std::string::npos);
}

}  // namespace
}  // namespace paintbrush::server
