// Loopback integration: a real paintbrush-server process, real paintbrush-client processes and
// this test as a further DDS client, on private domains.
#include <fcntl.h>

#include <cmath>
#include <limits>

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/room_sequence.h"
#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/transport/dds_transport.h"
#include "common/transport/remote_map_service.h"
#include "proto/status.pb.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::Connect;
using testing::StartServer;
using testing::TempPath;
using testing::Transport;

TEST(LoopbackTest, ServerAndClientProcessesExchangeFramesAndViews) {
  constexpr int kDomain = 101;
  constexpr int kFrames = 30;
  auto server = StartServer(kDomain, "exchange");
  const std::string views = TempPath("exchange_views");
  ChildProcess client({BinaryPath("paintbrush-client"), "--domain", std::to_string(kDomain),
                       "--source", "room", "--pipeline", "direct", "--frames",
                       std::to_string(kFrames), "--rate", "0", "--views-out", views},
                      TempPath("exchange.client.log"));
  const std::optional<int> client_exit = client.Wait(120);
  ASSERT_TRUE(client_exit.has_value()) << client.Log();
  ASSERT_EQ(*client_exit, 0) << client.Log() << server->Log();

  // The last view answers the last frame: compare it with the room's exact depth from that pose.
  const cv::Mat depth_mm = cv::imread(views + "/view_depth.png", cv::IMREAD_UNCHANGED);
  const cv::Mat colour = cv::imread(views + "/view_colour.png", cv::IMREAD_COLOR);
  ASSERT_EQ(depth_mm.type(), CV_16UC1);
  ASSERT_EQ(colour.size(), depth_mm.size());
  client::sim::RoomSequence room(client::sim::RoomCamera(640, 480, 525), 1);
  const Eigen::Isometry3d T_W_C =
      room.trajectory().PoseAt(client::sim::RoomSequence::FrameTimeS(kFrames - 1));
  const client::RoomRender truth = room.scene().Render(room.camera(), T_W_C);
  int hits = 0, within_voxel = 0;
  cv::Scalar view_sum(0, 0, 0), truth_sum(0, 0, 0);
  for (int v = 0; v < depth_mm.rows; ++v) {
    for (int u = 0; u < depth_mm.cols; ++u) {
      const int mm = depth_mm.at<uint16_t>(v, u);
      if (mm == 0) continue;
      ++hits;
      within_voxel += std::abs(mm * 0.001 - truth.depth_m.at<float>(v, u)) <= 0.04;
      for (int c = 0; c < 3; ++c) {
        view_sum[c] += colour.at<cv::Vec3b>(v, u)[c];
        truth_sum[c] += truth.colour_bgr.at<cv::Vec3b>(v, u)[c];
      }
    }
  }
  const int pixels = depth_mm.rows * depth_mm.cols;
  EXPECT_GT(hits, 0.95 * pixels);
  // After only 30 frames some silhouette and grazing-floor pixels are still off; the map's
  // accuracy has its own tests (tests/server/map/). Here: the view is the room, from that pose.
  EXPECT_GE(within_voxel, 0.95 * hits);
  // The view shows the room's colours (shaded, so somewhat darker).
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(view_sum[c] / hits, truth_sum[c] / hits, 60.0) << "channel " << c;
  }
  cv::Scalar mean, stddev;
  cv::meanStdDev(colour, mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 30.0);

  ASSERT_EQ(server->Stop(), 0) << server->Log();
  proto::ServerStats stats;
  std::ifstream in(TempPath("exchange.stats.txt"));
  std::stringstream text;
  text << in.rdbuf();
  ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(text.str(), &stats)) << text.str();
  EXPECT_EQ(stats.frames_fused(), static_cast<uint64_t>(kFrames));
  EXPECT_EQ(stats.views_rendered(), static_cast<uint64_t>(kFrames));
  EXPECT_GT(stats.active_voxels(), 100000u);
  EXPECT_TRUE(stats.errors().empty());
}

// The simulated street streamed by a real client process: the server's view from the last
// frame's pose is the street (the simulator's exact depth), so sky, facades and road all arrive.
TEST(LoopbackTest, StreetSimulationStreamsIntoTheSharedMap) {
  constexpr int kDomain = 106;
  constexpr int kFrames = 20;
  auto server = StartServer(kDomain, "street");
  const std::string config = TempPath("street_client.pbtxt");
  std::ofstream(config)
      << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
         "seed: 3 }\nrate_hz: 0\nview_encoding: IMAGE_PNG\npipeline: \"direct\"\n";
  const std::string views = TempPath("street_views");
  ChildProcess client(
      {BinaryPath("paintbrush-client"), "--config", config, "--domain", std::to_string(kDomain),
       "--frames", std::to_string(kFrames), "--views-out", views},
      TempPath("street.client.log"));
  const std::optional<int> client_exit = client.Wait(120);
  ASSERT_TRUE(client_exit.has_value()) << client.Log();
  ASSERT_EQ(*client_exit, 0) << client.Log() << server->Log();

  client::sim::StreetSimOptions options;
  options.seed = 3;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 250;
  auto sim = client::sim::StreetSimulator::Create(options);
  ASSERT_TRUE(sim.ok());
  const RgbdFrame truth = (*sim)->LeftRgbd(kFrames - 1);
  const cv::Mat depth_mm = cv::imread(views + "/view_depth.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth_mm.size(), truth.depth_m.size());
  int near = 0, within = 0;
  for (int v = 0; v < depth_mm.rows; ++v) {
    for (int u = 0; u < depth_mm.cols; ++u) {
      const float z = truth.depth_m.at<float>(v, u);
      if (!(z > 0.3f && z < 15.0f)) continue;  // well inside the fusion range
      ++near;
      const int mm = depth_mm.at<uint16_t>(v, u);
      within += mm > 0 && std::abs(mm * 0.001 - z) <= 0.08;
    }
  }
  ASSERT_GT(near, depth_mm.rows * depth_mm.cols / 4);
  EXPECT_GE(within, 0.9 * near) << within << " of " << near;
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// Sends bad input of every kind over DDS to a real server process; each gets its error back, is
// counted, leaves the map as it was, and good clients are served throughout.
TEST(LoopbackTest, BadInputIsRefusedCountedAndHarmless) {
  constexpr int kDomain = 102;
  auto server = StartServer(kDomain, "bad_input");
  auto alice = Connect(kDomain, "session-alice", "alice");
  auto probe = Connect(kDomain, "session-probe", "probe");
  ASSERT_TRUE(alice && probe);

  client::sim::RoomSequence room(client::sim::RoomCamera(320, 240, 262.5), 2);
  const auto next_frame = [&](bool want_view) {
    proto::DepthFrame m = FrameToProto(*room.Next(), FrameEncoding{});
    m.set_want_view(want_view);
    return m;
  };
  for (int i = 0; i < 3; ++i) ASSERT_TRUE(alice->SubmitFrame(next_frame(false)).status.ok());
  proto::ViewRequest request;
  request.set_request_id(7);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(room.camera());
  *request.mutable_t_w_c() = PoseToProto(room.trajectory().PoseAt(0.07));
  Result<proto::RaycastView> before = alice->RequestView(request);
  ASSERT_TRUE(before.ok()) << before.status().ToString();
  EXPECT_GT(before->hit_fraction(), 0.9f);

  const proto::DepthFrame good = next_frame(false);
  uint64_t seq = 1000;
  const auto raw = [&](int32_t kind, const std::string& payload) {
    transport::Envelope e;
    e.session_id = "session-probe";
    e.client_id = "probe";
    e.seq = ++seq;
    e.kind = kind;
    e.payload = payload;
    Result<proto::Status> status = probe->SendRawAndWait(transport::MessageKind::kDepthFrame, e);
    EXPECT_TRUE(status.ok()) << status.status().ToString();
    return status.ok() ? status->code() : proto::INTERNAL;
  };
  const int32_t frame_kind = static_cast<int32_t>(transport::MessageKind::kDepthFrame);
  EXPECT_EQ(raw(99, good.SerializeAsString()), proto::MALFORMED_ENVELOPE);
  EXPECT_EQ(
      raw(static_cast<int32_t>(transport::MessageKind::kViewRequest), good.SerializeAsString()),
      proto::MALFORMED_ENVELOPE);
  EXPECT_EQ(raw(frame_kind, ""), proto::MALFORMED_ENVELOPE);
  EXPECT_EQ(raw(frame_kind, "\xff\xff\xff\xff not a protobuf"), proto::UNPARSABLE_PAYLOAD);

  proto::DepthFrame m = good;
  m.mutable_intrinsics()->set_width(321);
  EXPECT_EQ(raw(frame_kind, m.SerializeAsString()), proto::INVALID_FRAME_SIZE);
  m = good;
  m.mutable_t_w_c()->set_matrix_row_major(3, std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(raw(frame_kind, m.SerializeAsString()), proto::INVALID_POSE);
  m = good;
  m.mutable_t_w_c()->set_matrix_row_major(0, 3.0);
  EXPECT_EQ(raw(frame_kind, m.SerializeAsString()), proto::INVALID_POSE);
  m = good;
  m.set_depth_encoding(static_cast<proto::DepthEncoding>(12));
  EXPECT_EQ(raw(frame_kind, m.SerializeAsString()), proto::UNKNOWN_ENCODING);

  // A new client id in alice's session.
  auto mallory = Connect(kDomain, "session-alice", "mallory");
  ASSERT_TRUE(mallory);
  EXPECT_EQ(mallory->SubmitFrame(good).status.code(), StatusCode::kClientIdMismatch);

  // The map is exactly as it was, and alice is still served.
  Result<proto::RaycastView> after = alice->RequestView(request);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_EQ(after->depth(), before->depth());
  EXPECT_EQ(after->colour(), before->colour());
  const FrameReply reply = alice->SubmitFrame(next_frame(true));
  ASSERT_TRUE(reply.status.ok()) << reply.status.ToString();
  ASSERT_TRUE(reply.view.has_value());
  EXPECT_GT(reply.view->hit_fraction(), 0.9f);

  // Every refusal was counted by kind.
  Result<proto::ServerStats> stats = alice->GetStats();
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->frames_fused(), 4u);
  const auto count = [&](const char* code) { return testing::CountOf(stats->errors(), code); };
  EXPECT_EQ(count("MALFORMED_ENVELOPE"), 3u);
  EXPECT_EQ(count("UNPARSABLE_PAYLOAD"), 1u);
  EXPECT_EQ(count("INVALID_FRAME_SIZE"), 1u);
  EXPECT_EQ(count("INVALID_POSE"), 2u);
  EXPECT_EQ(count("UNKNOWN_ENCODING"), 1u);
  EXPECT_EQ(count("CLIENT_ID_MISMATCH"), 1u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

TEST(LoopbackTest, TwoClientProcessesShareOneMap) {
  constexpr int kDomain = 103;
  auto server = StartServer(kDomain, "two_clients");
  // Quarter-size frames: the test is about sharing, and stays quick on a busy machine.
  const std::string config = TempPath("two_clients.pbtxt");
  std::ofstream(config) << "source { kind: \"room\" width: 320 height: 240 focal_px: 262.5 }\n"
                           "pipeline: \"direct\"\n";
  const auto start_client = [&](const std::string& id, const std::string& seed_dir) {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-client"), "--config", config, "--domain",
                                 std::to_string(kDomain), "--frames", "12", "--rate", "0",
                                 "--client-id", id, "--session-id", "session-" + id, "--views-out",
                                 TempPath(seed_dir)},
        TempPath("two_clients." + id + ".log"));
  };
  auto a = start_client("glasses-a", "views_a");
  auto b = start_client("glasses-b", "views_b");
  ASSERT_EQ(a->Wait(120), 0) << a->Log();
  ASSERT_EQ(b->Wait(120), 0) << b->Log();
  // A third client that only asks for a view sees the shared map.
  auto viewer = Connect(kDomain, "session-viewer", "viewer");
  ASSERT_TRUE(viewer);
  client::sim::RoomSequence room(client::sim::RoomCamera(320, 240, 262.5), 1);
  proto::ViewRequest request;
  request.set_request_id(1);
  *request.mutable_intrinsics() = CameraToProto(room.camera());
  *request.mutable_t_w_c() = PoseToProto(room.trajectory().PoseAt(0.3));
  Result<proto::RaycastView> view = viewer->RequestView(request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_GT(view->hit_fraction(), 0.9f);
  Result<proto::ServerStats> stats = viewer->GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->frames_fused(), 24u);
  EXPECT_EQ(stats->clients_seen(), 3u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// Helpers of GlassesStrokesAndCommandsLabelTheSharedMap, in the order it runs them.

// The glasses pipeline in a real client process on the street, labelling strokes from the truth
// and training: its strokes and the labels it names reach the server.
void RunGlassesOnTheStreet(int domain, ChildProcess& server) {
  const std::string config = TempPath("semantics_client.pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 262.5 }\n"
                           "rate_hz: 0\nview_every: 0\npipeline: \"glasses\"\n"
                           "label_strokes_from_truth: true\ncommands: \"train\"\n";
  ChildProcess glasses({BinaryPath("paintbrush-client"), "--config", config, "--domain",
                        std::to_string(domain), "--frames", "125"},
                       TempPath("semantics.glasses.log"));
  ASSERT_EQ(glasses.Wait(300), 0) << glasses.Log() << server.Log();
  EXPECT_NE(glasses.Log().find("mode train -> mode train"), std::string::npos) << glasses.Log();
  EXPECT_NE(glasses.Log().find("stroke 1 kept"), std::string::npos) << glasses.Log();
  EXPECT_NE(glasses.Log().find("voxels labelled"), std::string::npos) << glasses.Log();
}

// The server's stats after the glasses: strokes received and voxels labelled, in train mode.
void ExpectTheGlassesLabelled(RemoteMapService& tester, proto::ServerStats* before_out) {
  Result<proto::ServerStats> before = tester.GetStats();
  ASSERT_TRUE(before.ok());
  EXPECT_GE(before->strokes_received(), 1u);
  EXPECT_GT(before->voxels_user_labelled(), 0u);
  EXPECT_EQ(before->semantic_mode(), proto::TRAIN);
  ASSERT_GE(before->classes_size(), 1);
  *before_out = *before;
}

// Exact frames of the street sent by the tester, then a stroke along the road seen in the last
// one (`frame`).
void StrokeAlongTheRoad(RemoteMapService& tester, client::sim::SimFrame* frame_out,
                        proto::Command* stroke) {
  client::sim::StreetSimOptions options;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 262.5;
  auto sim = client::sim::StreetSimulator::Create(options);
  ASSERT_TRUE(sim.ok());
  for (uint64_t i = 140; i <= 150; i += 2) {
    FrameReply reply = tester.SubmitFrame(FrameToProto((*sim)->LeftRgbd(i), FrameEncoding{}));
    ASSERT_TRUE(reply.status.ok()) << reply.status.ToString();
  }
  *frame_out = (*sim)->Frame(150);
  const client::sim::SimFrame& frame = *frame_out;
  uint8_t road = 0;
  for (const auto& c : (*sim)->world().classes()) road = c.name == "road" ? c.id : road;
  ASSERT_NE(road, 0);
  stroke->mutable_stroke()->set_stroke_id(1);
  stroke->mutable_stroke()->set_brush_radius_m(0.1f);
  // Over the road's near pixels, every 4th pixel each way.
  for (int v = frame.depth_m.rows / 2; v < frame.depth_m.rows; v += 4) {
    for (int u = 0; u < frame.depth_m.cols; u += 4) {
      const float z = frame.depth_m.at<float>(v, u);
      if (frame.class_id.at<uint8_t>(v, u) != road || !(z > 0 && z < 12)) continue;
      const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, v, z);
      for (int k = 0; k < 3; ++k) stroke->mutable_stroke()->add_points_w(static_cast<float>(p[k]));
    }
  }
  ASSERT_GE(stroke->stroke().points_w_size(), 30);
}

// A command in text format, sent by the tester: its answer.
Status SendText(RemoteMapService& tester, const std::string& text) {
  proto::Command c;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(text, &c)) << text;
  return tester.SendCommand(c);
}

// The stroke, sent and labelled "road": `labelled` is the label command's answer.
void LabelTheRoad(RemoteMapService& tester, const proto::Command& stroke, Status* labelled) {
  EXPECT_TRUE(tester.SendCommand(stroke).ok());
  *labelled = SendText(tester, "label { class_name: \"road\" }");  // the latest stroke
  ASSERT_TRUE(labelled->ok()) << labelled->ToString();
  EXPECT_NE(labelled->message().find("voxels labelled 'road'"), std::string::npos)
      << labelled->message();
}

// Bad commands: answered with the reason, counted, nothing applied.
void ExpectBadCommandsRefused(RemoteMapService& tester, const proto::Command& stroke) {
  const auto send = [&](const std::string& text) { return SendText(tester, text); };
  EXPECT_EQ(send("label { stroke_id: 99 class_name: \"tree\" }").code(), StatusCode::kNotFound);
  // A resent stroke is acknowledged again and changes nothing.
  const Status resent = tester.SendCommand(stroke);
  EXPECT_TRUE(resent.ok()) << resent.ToString();
  EXPECT_NE(resent.message().find("already kept"), std::string::npos) << resent.message();
  EXPECT_EQ(send("stroke { stroke_id: 2 brush_radius_m: 0.1 points_w: [1, 2] }").code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(send("stroke { stroke_id: 3 brush_radius_m: 0.1 points_w: [1, nan, 2] }").code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(send("stroke { stroke_id: 4 brush_radius_m: 9 points_w: [1, 1, 2] }").code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(send("").code(), StatusCode::kMalformedEnvelope);  // an empty command has no bytes
  EXPECT_EQ(send("mode { mode: 99 }").code(), StatusCode::kInvalidArgument);  // no such mode
  EXPECT_EQ(send("view { content: VIEW_CONTENT_HIGHLIGHT highlight_classes: \"unicorn\" }").code(),
            StatusCode::kNotFound);
  EXPECT_EQ(send("rename { from: \"unicorn\" to: \"horse\" }").code(), StatusCode::kNotFound);
  // A payload that is no Command at all.
  transport::Envelope junk{
      "session-tester", "tester", 9999, 0, static_cast<int32_t>(transport::MessageKind::kCommand),
      "\xff\xff\xff"};
  Result<proto::Status> junk_answer = tester.SendRawAndWait(transport::MessageKind::kCommand, junk);
  ASSERT_TRUE(junk_answer.ok());
  EXPECT_EQ(junk_answer->code(), proto::UNPARSABLE_PAYLOAD);
}

// The highlight view from the stroke's frame: road pixels in colour, everything else grey.
void ExpectHighlightShowsTheRoad(RemoteMapService& tester, const client::sim::SimFrame& frame,
                                 const Status& labelled) {
  ASSERT_TRUE(
      SendText(tester, "view { content: VIEW_CONTENT_HIGHLIGHT highlight_classes: \"road\" }")
          .ok());
  proto::ViewRequest request;
  request.set_request_id(7);
  request.set_encoding(proto::IMAGE_PNG);
  *request.mutable_intrinsics() = CameraToProto(frame.camera);
  *request.mutable_t_w_c() = PoseToProto(frame.T_W_C);
  Result<proto::RaycastView> view = tester.RequestView(request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->content(), proto::VIEW_CONTENT_HIGHLIGHT);
  const cv::Mat ids =
      cv::imdecode(std::vector<uint8_t>(view->class_ids().begin(), view->class_ids().end()),
                   cv::IMREAD_UNCHANGED);
  const cv::Mat colour = cv::imdecode(
      std::vector<uint8_t>(view->colour().begin(), view->colour().end()), cv::IMREAD_COLOR);
  ASSERT_EQ(ids.type(), CV_16UC1);
  ASSERT_EQ(colour.size(), ids.size());
  uint32_t road_id = 0;
  for (const proto::ClassInfo& c : view->classes()) road_id = c.name() == "road" ? c.id() : road_id;
  ASSERT_NE(road_id, 0u);
  int road_pixels = 0, grey_elsewhere = 0, elsewhere = 0;
  for (int v = 0; v < ids.rows; ++v) {
    for (int u = 0; u < ids.cols; ++u) {
      const cv::Vec3b& px = colour.at<cv::Vec3b>(v, u);
      const bool grey = px[0] == px[1] && px[1] == px[2];
      if (ids.at<uint16_t>(v, u) == road_id) {
        ++road_pixels;
        EXPECT_FALSE(grey) << "road pixel " << u << "," << v;
      } else if (ids.at<uint16_t>(v, u) != 0) {
        ++elsewhere;
        grey_elsewhere += grey;
      }
    }
  }
  EXPECT_GT(road_pixels, 300) << labelled.message();
  EXPECT_EQ(grey_elsewhere, elsewhere);
}

// A rename and the switch to test mode: the stats show both, more user-labelled voxels than
// `before`, and every refused command counted.
void ExpectRenameModeAndErrorCounts(RemoteMapService& tester, const proto::ServerStats& before) {
  ASSERT_TRUE(SendText(tester, "rename { from: \"road\" to: \"carriageway\" }").ok());
  ASSERT_TRUE(SendText(tester, "mode { mode: TEST }").ok());
  Result<proto::ServerStats> after = tester.GetStats();
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->semantic_mode(), proto::TEST);
  EXPECT_GT(after->voxels_user_labelled(), before.voxels_user_labelled());
  bool renamed = false;
  for (const proto::ClassInfo& c : after->classes()) renamed |= c.name() == "carriageway";
  EXPECT_TRUE(renamed);
  EXPECT_GE(after->errors().at("NOT_FOUND"), 3u);
  EXPECT_GE(after->errors().at("INVALID_ARGUMENT"), 4u);
  EXPECT_EQ(after->errors().at("UNPARSABLE_PAYLOAD"), 1u);
}

// The text command line: an unknown stroke is an error the client reports (exit 4).
void ExpectTheCommandLineReportsAnUnknownStroke(int domain) {
  ChildProcess voice({BinaryPath("paintbrush-client"), "--domain", std::to_string(domain),
                      "--client-id", "voice", "--session-id", "session-voice", "--no-stream",
                      "--command", "label stroke 42 as tree; show labels"},
                     TempPath("semantics.voice.log"));
  EXPECT_EQ(voice.Wait(60), 4) << voice.Log();
  EXPECT_NE(voice.Log().find("NOT_FOUND: no stroke 42"), std::string::npos) << voice.Log();
  EXPECT_NE(voice.Log().find("views show VIEW_CONTENT_LABELS"), std::string::npos) << voice.Log();
}

// The glasses pipeline in a real client process paints the street: its strokes and the labels
// it names reach the server. Then this test, as a further client, sends strokes on the street's
// exact road surface, labels, mode, view and rename commands, good and bad, over DDS: every one is
// answered, errors change nothing and are counted, and the highlight view shows the road.
TEST(LoopbackTest, GlassesStrokesAndCommandsLabelTheSharedMap) {
  constexpr int kDomain = 107;
  auto server = StartServer(kDomain, "semantics");
  ASSERT_NO_FATAL_FAILURE(RunGlassesOnTheStreet(kDomain, *server));

  auto tester = Connect(kDomain, "session-tester", "tester");
  ASSERT_TRUE(tester);
  proto::ServerStats before;
  ASSERT_NO_FATAL_FAILURE(ExpectTheGlassesLabelled(*tester, &before));
  client::sim::SimFrame frame;
  proto::Command stroke;
  ASSERT_NO_FATAL_FAILURE(StrokeAlongTheRoad(*tester, &frame, &stroke));
  Status labelled;
  ASSERT_NO_FATAL_FAILURE(LabelTheRoad(*tester, stroke, &labelled));
  ASSERT_NO_FATAL_FAILURE(ExpectBadCommandsRefused(*tester, stroke));
  ASSERT_NO_FATAL_FAILURE(ExpectHighlightShowsTheRoad(*tester, frame, labelled));
  ASSERT_NO_FATAL_FAILURE(ExpectRenameModeAndErrorCounts(*tester, before));
  ExpectTheCommandLineReportsAnUnknownStroke(kDomain);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// The loopback profile must carry 30+ processes on one domain (participant indices, ports).
TEST(LoopbackTest, ThirtyClientProcessesAreServedOnOneDomain) {
  constexpr int kDomain = 105;
  constexpr int kClients = 32;
  auto server = StartServer(kDomain, "many");
  const std::string config = TempPath("many_client.pbtxt");
  std::ofstream(config) << "source { kind: \"room\" width: 64 height: 48 focal_px: 52 }\n"
                           "rate_hz: 0\n"
                           "connect_timeout_s: 60\n"
                           "pipeline: \"direct\"\n";
  std::vector<std::unique_ptr<ChildProcess>> clients;
  for (int i = 0; i < kClients; ++i) {
    const std::string id = "glasses-" + std::to_string(i);
    clients.push_back(std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-client"), "--config", config, "--domain",
                                 std::to_string(kDomain), "--frames", "3", "--client-id", id,
                                 "--session-id", "session-" + id},
        TempPath("many." + id + ".log")));
  }
  for (auto& client : clients) EXPECT_EQ(client->Wait(180), 0) << client->Log();
  auto viewer = Connect(kDomain, "session-viewer", "viewer");
  ASSERT_TRUE(viewer);
  Result<proto::ServerStats> stats = viewer->GetStats();
  ASSERT_TRUE(stats.ok()) << stats.status().ToString();
  EXPECT_EQ(stats->frames_fused(), 3u * kClients);
  EXPECT_EQ(stats->clients_seen(), static_cast<uint64_t>(kClients));
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

TEST(LoopbackTest, ClientWithoutServerFailsClearly) {
  ChildProcess client({BinaryPath("paintbrush-client"), "--domain", "104", "--frames", "1",
                       "--config", std::string(PAINTBRUSH_SOURCE_DIR) + "/deploy/client.pbtxt"},
                      TempPath("no_server.client.log"));
  // connect_timeout_s is 10 s in deploy/client.pbtxt.
  const std::optional<int> code = client.Wait(60);
  ASSERT_TRUE(code.has_value());
  EXPECT_EQ(*code, 1);
  EXPECT_NE(client.Log().find("no paintbrush-server answered"), std::string::npos) << client.Log();
}

TEST(LoopbackTest, UnknownOptionFieldStopsTheServerWithItsName) {
  const std::string config = TempPath("typo_server.pbtxt");
  std::ofstream(config) << "map { voxel_size_m: 0.04 }\nstats_period: 10\n";
  ChildProcess server({BinaryPath("paintbrush-server"), "--config", config},
                      TempPath("typo.server.log"));
  EXPECT_EQ(server.Wait(30), 2);
  EXPECT_NE(server.Log().find("stats_period"), std::string::npos) << server.Log();
  EXPECT_NE(server.Log().find(config), std::string::npos) << server.Log();
}

}  // namespace
}  // namespace paintbrush
