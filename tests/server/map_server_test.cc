// MapServer: frames from clients are fused and answered; every kind of bad input is refused
// with its code, counted, and leaves the map untouched while other clients are still served.
#include "server/map_server.h"

#include <chrono>
#include <cmath>
#include <functional>
#include <limits>

#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "server/local_map_service.h"

namespace paintbrush::server {
namespace {

proto::ServerOptions TestOptions() {
  proto::ServerOptions options = DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);  // rate limiting has its own test
  return options;
}

bool IsFloor(uint8_t id) { return id == client::kFloor; }
bool IsWall(uint8_t id) { return id >= client::kWallMinusX && id <= client::kWallPlusY; }

// The room seen from one pose, with its exact depth and surface ids.
struct RoomView {
  PinholeCamera camera;
  Eigen::Isometry3d T_W_C;
  client::RoomRender truth;
};

// A short stroke: 12 points on pixels of one surface kind, spread over the image.
proto::Command StrokeOn(const RoomView& room, uint64_t id,
                        const std::function<bool(uint8_t)>& kind) {
  const client::RoomRender& truth = room.truth;
  std::vector<cv::Point> pixels;
  for (int v = 0; v < truth.surface_id.rows; v += 3) {
    for (int u = 0; u < truth.surface_id.cols; u += 3) {
      if (kind(truth.surface_id.at<uint8_t>(v, u))) pixels.emplace_back(u, v);
    }
  }
  proto::Command c;
  c.mutable_stroke()->set_stroke_id(id);
  c.mutable_stroke()->set_brush_radius_m(0.1f);
  for (size_t i = 0; i < 12 && !pixels.empty(); ++i) {
    const cv::Point px = pixels[i * pixels.size() / 12];
    const Eigen::Vector3d p =
        room.T_W_C * room.camera.Unproject(px.x, px.y, truth.depth_m.at<float>(px.y, px.x));
    for (int k = 0; k < 3; ++k) c.mutable_stroke()->add_points_w(static_cast<float>(p[k]));
  }
  return c;
}

proto::Command LabelCommand(uint64_t id, const std::string& name) {
  proto::Command c;
  c.mutable_label()->set_stroke_id(id);
  c.mutable_label()->set_class_name(name);
  return c;
}

// Of the room's pixels of one surface kind, the share labelled with class `id` in `ids`.
double Share(const RoomView& room, const cv::Mat& ids, const std::function<bool(uint8_t)>& kind,
             uint16_t id) {
  int total = 0, hits = 0;
  for (int v = 0; v < ids.rows; ++v) {
    for (int u = 0; u < ids.cols; ++u) {
      if (!kind(room.truth.surface_id.at<uint8_t>(v, u))) continue;
      ++total;
      hits += ids.at<uint16_t>(v, u) == id;
    }
  }
  return total > 0 ? static_cast<double>(hits) / total : 0.0;
}

class MapServerTest : public ::testing::Test {
 protected:
  MapServerTest() : server_(TestOptions()), source_(client::sim::RoomCamera(160, 120, 130), 3) {}

  proto::DepthFrame NextFrame(bool want_view = false) {
    Result<RgbdFrame> frame = source_.Next();
    EXPECT_TRUE(frame.ok());
    proto::DepthFrame message = FrameToProto(*frame, FrameEncoding{});
    message.set_want_view(want_view);
    return message;
  }

  uint64_t ErrorCount(const char* code) const {
    const proto::ServerStats stats = server_.Stats();
    const auto it = stats.errors().find(code);
    return it == stats.errors().end() ? 0 : it->second;
  }

  // Refuses `message` from client `who` with `code`; the map and the frame count stay as they were.
  void ExpectRefused(const ClientKey& who, const proto::DepthFrame& message, StatusCode code) {
    const proto::ServerStats before = server_.Stats();
    const uint64_t errors_before = ErrorCount(StatusCodeName(code));
    const FrameReply reply = server_.SubmitFrame(who, message);
    EXPECT_EQ(reply.status.code(), code) << reply.status.ToString();
    EXPECT_FALSE(reply.status.message().empty());
    EXPECT_FALSE(reply.view.has_value());
    const proto::ServerStats after = server_.Stats();
    EXPECT_EQ(after.frames_fused(), before.frames_fused());
    EXPECT_EQ(after.active_voxels(), before.active_voxels());
    EXPECT_EQ(ErrorCount(StatusCodeName(code)), errors_before + 1);
  }

  // Helpers of AlwaysOnModeLabelsTheViewFromTwoStrokes, in the order it runs them.

  // Alice paints the floor (stroke 1) and the wall (stroke 2) and names them; labels of strokes
  // that are not there or not hers are refused. Then always-on mode, and label views.
  void PaintFloorAndWallInAlwaysOnMode(const RoomView& room) {
    ASSERT_TRUE(server_.ApplyCommand(alice_, StrokeOn(room, 1, IsFloor)).ok());
    ASSERT_TRUE(server_.ApplyCommand(alice_, StrokeOn(room, 2, IsWall)).ok());
    const Status floor = server_.ApplyCommand(alice_, LabelCommand(1, "floor"));
    ASSERT_TRUE(floor.ok()) << floor.ToString();
    ASSERT_TRUE(server_.ApplyCommand(alice_, LabelCommand(2, "wall")).ok());
    EXPECT_EQ(server_.ApplyCommand(alice_, LabelCommand(3, "wall")).code(), StatusCode::kNotFound);
    EXPECT_EQ(server_.ApplyCommand(bob_, LabelCommand(1, "wall")).code(),
              StatusCode::kNotFound);  // alice's
    proto::Command mode;
    mode.mutable_mode()->set_mode(proto::ALWAYS_ON);
    ASSERT_TRUE(server_.ApplyCommand(alice_, mode).ok());
    proto::Command view;
    view.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
    ASSERT_TRUE(server_.ApplyCommand(alice_, view).ok());
  }

  // Frames keep coming while the forest trains; the worker updates on the newest view.
  void LearnUntilLabelsArePredicted() {
    uint64_t predicted = 0;
    for (int i = 0; i < 60 && predicted == 0; ++i) {
      const uint64_t updates = server_.Stats().semantic_updates();
      ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
      server_.WaitForSemanticUpdates(updates + 1, 10.0);
      const proto::ServerStats stats = server_.Stats();
      predicted = stats.voxels_predicted() + stats.voxels_propagated();
    }
    ASSERT_GT(predicted, 0u);
    // A few more updates: the forest keeps learning and the CRF converges.
    for (int i = 0; i < 15; ++i) {
      const uint64_t updates = server_.Stats().semantic_updates();
      ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
      EXPECT_TRUE(server_.WaitForSemanticUpdates(updates + 1, 20.0));
    }
  }

  // Alice's view from the room's pose, a label view: its class ids.
  void RenderLabelIds(const RoomView& room, cv::Mat* ids) {
    proto::ViewRequest request;
    request.set_request_id(1);
    *request.mutable_intrinsics() = CameraToProto(source_.camera());
    *request.mutable_t_w_c() = PoseToProto(room.T_W_C);
    Result<proto::RaycastView> rendered = server_.RenderView(alice_, request);
    ASSERT_TRUE(rendered.ok()) << rendered.status().ToString();
    EXPECT_EQ(rendered->content(), proto::VIEW_CONTENT_LABELS);
    *ids = cv::imdecode(
        std::vector<uint8_t>(rendered->class_ids().begin(), rendered->class_ids().end()),
        cv::IMREAD_UNCHANGED);
    ASSERT_EQ(ids->type(), CV_16UC1);
  }

  MapServer server_;
  client::sim::RoomSequence source_;
  const ClientKey alice_{"session-a", "alice"};
  const ClientKey bob_{"session-b", "bob"};
};

TEST_F(MapServerTest, FusesFramesAndAnswersWithTheViewFromTheirPose) {
  LocalMapService alice(&server_, alice_);
  for (int i = 0; i < 5; ++i) {
    const FrameReply reply = alice.SubmitFrame(NextFrame(i == 4));
    ASSERT_TRUE(reply.status.ok()) << reply.status.ToString();
    EXPECT_EQ(reply.view.has_value(), i == 4);
  }
  const FrameReply last_reply = alice.SubmitFrame(NextFrame(true));
  ASSERT_TRUE(last_reply.view.has_value());
  const proto::RaycastView& view = *last_reply.view;
  EXPECT_TRUE(view.after_frame());
  EXPECT_EQ(view.request_id(), 5u);
  EXPECT_EQ(view.map_revision(), 6u);
  EXPECT_GT(view.hit_fraction(), 0.9f);
  Result<ViewImages> images = DecodeViewImages(view);
  ASSERT_TRUE(images.ok()) << images.status().ToString();
  EXPECT_EQ(images->depth_m.cols, 160);
  const proto::ServerStats stats = *alice.GetStats();
  EXPECT_EQ(stats.frames_fused(), 6u);
  EXPECT_EQ(stats.views_rendered(), 2u);
  EXPECT_GT(stats.active_voxels(), 10000u);
  EXPECT_TRUE(stats.errors().empty());
}

TEST_F(MapServerTest, ViewRequestsRenderFromTheRequestedPose) {
  LocalMapService alice(&server_, alice_), bob(&server_, bob_);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(alice.SubmitFrame(NextFrame()).status.ok());
  proto::ViewRequest request;
  request.set_request_id(41);
  *request.mutable_intrinsics() = CameraToProto(source_.camera());
  *request.mutable_t_w_c() = PoseToProto(source_.trajectory().PoseAt(0.1));
  Result<proto::RaycastView> view = bob.RequestView(request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->request_id(), 41u);
  EXPECT_FALSE(view->after_frame());
  EXPECT_GT(view->hit_fraction(), 0.9f);

  request.mutable_t_w_c()->set_matrix_row_major(0, std::numeric_limits<double>::infinity());
  EXPECT_EQ(bob.RequestView(request).status().code(), StatusCode::kInvalidPose);
  request = proto::ViewRequest();
  EXPECT_EQ(bob.RequestView(request).status().code(), StatusCode::kInvalidFrameSize);
}

TEST_F(MapServerTest, EveryBadFrameIsRefusedCountedAndHarmless) {
  ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
  const proto::DepthFrame good = NextFrame();

  proto::DepthFrame m = good;
  m.mutable_intrinsics()->set_height(121);
  ExpectRefused(alice_, m, StatusCode::kInvalidFrameSize);

  m = good;
  m.mutable_t_w_c()->set_matrix_row_major(7, std::numeric_limits<double>::quiet_NaN());
  ExpectRefused(alice_, m, StatusCode::kInvalidPose);

  m = good;
  m.mutable_t_w_c()->set_matrix_row_major(5, 1.7);  // shear: not a rotation
  ExpectRefused(alice_, m, StatusCode::kInvalidPose);

  m = good;
  m.set_depth_encoding(static_cast<proto::DepthEncoding>(17));
  ExpectRefused(alice_, m, StatusCode::kUnknownEncoding);

  m = good;
  m.set_depth(m.depth().substr(0, m.depth().size() / 2));
  ExpectRefused(alice_, m, StatusCode::kUnparsablePayload);

  m = good;
  for (float v : {1.0f, 2.0f, 3.0f, 4.0f}) m.add_laser_points_w(v);  // not x y z triples
  ExpectRefused(alice_, m, StatusCode::kInvalidArgument);
  m.set_laser_points_w(3, std::numeric_limits<float>::infinity());
  m.add_laser_points_w(1.0f);
  m.add_laser_points_w(1.0f);
  ExpectRefused(alice_, m, StatusCode::kInvalidArgument);

  // Another client id in alice's session.
  ExpectRefused({"session-a", "mallory"}, good, StatusCode::kClientIdMismatch);
  ExpectRefused({"", "nobody"}, good, StatusCode::kMalformedEnvelope);
  ExpectRefused({"session-z", std::string("bad\x01id")}, good, StatusCode::kMalformedEnvelope);

  // The others are still served, alice included.
  EXPECT_TRUE(server_.SubmitFrame(bob_, good).status.ok());
  EXPECT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
  EXPECT_EQ(server_.Stats().frames_fused(), 3u);
}

TEST_F(MapServerTest, RefusedFramesLeaveTheMapBitForBitUnchanged) {
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
  proto::ViewRequest request;
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(source_.camera());
  *request.mutable_t_w_c() = PoseToProto(source_.trajectory().PoseAt(0.05));
  const proto::RaycastView before = *server_.RenderView(alice_, request);
  proto::DepthFrame bad = NextFrame();
  bad.mutable_t_w_c()->set_matrix_row_major(0, 0.5);
  EXPECT_FALSE(server_.SubmitFrame(alice_, bad).status.ok());
  bad = NextFrame();
  bad.mutable_intrinsics()->set_fx(-1);
  EXPECT_FALSE(server_.SubmitFrame(alice_, bad).status.ok());
  const proto::RaycastView after = *server_.RenderView(alice_, request);
  EXPECT_EQ(before.depth(), after.depth());
  EXPECT_EQ(before.colour(), after.colour());
}

TEST_F(MapServerTest, FloodsAreRateLimitedPerClient) {
  proto::ServerOptions options = TestOptions();
  options.set_max_frames_per_s_per_client(5);
  MapServer server(options);
  // A frame without valid depth is admitted and counted like any other but costs no fusion, so
  // the flood's pace does not depend on how fast this build fuses (sanitizers are slow).
  Result<RgbdFrame> empty = source_.Next();
  ASSERT_TRUE(empty.ok());
  empty->depth_m.setTo(0.0f);
  const proto::DepthFrame frame = FrameToProto(*empty, FrameEncoding{});
  int accepted = 0, limited = 0;
  const auto start = std::chrono::steady_clock::now();
  for (int i = 0; i < 20; ++i) {
    const StatusCode code = server.SubmitFrame(alice_, frame).status.code();
    accepted += code == StatusCode::kOk;
    limited += code == StatusCode::kRateLimited;
  }
  const double elapsed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_GE(accepted, 5);
  // A burst of one second's worth, plus what refilled meanwhile.
  EXPECT_LE(accepted, 5 + static_cast<int>(std::ceil(5 * elapsed_s)) + 1) << elapsed_s << " s";
  EXPECT_LT(accepted, 20);
  EXPECT_EQ(accepted + limited, 20);
  EXPECT_TRUE(server.SubmitFrame(bob_, frame).status.ok());  // bob has his own budget
  EXPECT_EQ(server.Stats().errors().at("RATE_LIMITED"), static_cast<uint64_t>(limited));
}

// Strokes on the room's floor and wall (from its exact depth), labelled by name; in always-on
// mode the semantic worker learns from them and labels the rest of the view: the label view's
// floor rows show the floor class, its wall rows the wall class.
TEST_F(MapServerTest, AlwaysOnModeLabelsTheViewFromTwoStrokes) {
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(server_.SubmitFrame(alice_, NextFrame()).status.ok());
  const Eigen::Isometry3d T_W_C =
      source_.trajectory().PoseAt(client::sim::RoomSequence::FrameTimeS(9));
  const RoomView room{source_.camera(), T_W_C, source_.scene().Render(source_.camera(), T_W_C)};
  ASSERT_NO_FATAL_FAILURE(PaintFloorAndWallInAlwaysOnMode(room));
  ASSERT_NO_FATAL_FAILURE(LearnUntilLabelsArePredicted());
  const proto::ServerStats stats = server_.Stats();
  EXPECT_EQ(stats.semantic_mode(), proto::ALWAYS_ON);
  EXPECT_GT(stats.voxels_user_labelled(), 20u);
  EXPECT_GE(stats.semantic_updates(), 1u);
  ASSERT_EQ(stats.classes_size(), 2);

  cv::Mat ids;
  ASSERT_NO_FATAL_FAILURE(RenderLabelIds(room, &ids));
  EXPECT_GT(Share(room, ids, IsFloor, 1), 0.6);
  EXPECT_GT(Share(room, ids, IsWall, 2), 0.6);
  EXPECT_LT(Share(room, ids, IsFloor, 2), 0.1);
  EXPECT_LT(Share(room, ids, IsWall, 1), 0.1);

  // A resent stroke changes nothing; a new stroke under a used id (a restarted client) replaces it.
  const Status resent = server_.ApplyCommand(alice_, StrokeOn(room, 1, IsFloor));
  EXPECT_TRUE(resent.ok());
  EXPECT_NE(resent.message().find("already kept"), std::string::npos) << resent.message();
  const Status replaced = server_.ApplyCommand(alice_, StrokeOn(room, 1, IsWall));
  EXPECT_TRUE(replaced.ok());
  EXPECT_NE(replaced.message().find("replacing"), std::string::npos) << replaced.message();
}

TEST(ServerOptionsTest, DefaultsMatchDeployFileAndValidate) {
  const proto::ServerOptions defaults = DefaultServerOptions();
  EXPECT_TRUE(ValidateServerOptions(defaults).ok());
  proto::ServerOptions bad = defaults;
  bad.mutable_map()->set_voxel_size_m(-1);
  EXPECT_NE(ValidateServerOptions(bad).message().find("voxel_size_m"), std::string::npos);
  bad = defaults;
  bad.mutable_transport()->set_domain_id(300);
  EXPECT_NE(ValidateServerOptions(bad).message().find("domain_id"), std::string::npos);
  bad = defaults;
  bad.mutable_semantics()->set_mode(proto::SEMANTIC_MODE_UNSPECIFIED);
  EXPECT_NE(ValidateServerOptions(bad).message().find("semantics.mode"), std::string::npos);
  EXPECT_EQ(defaults.semantics().mode(), proto::ANNOTATE);
}

}  // namespace
}  // namespace paintbrush::server
