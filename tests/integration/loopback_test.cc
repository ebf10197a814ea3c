// Loopback integration: a real paintbrush-server process, real paintbrush-client processes and
// this test as a further DDS client, on private domains.
#include <fcntl.h>

#include <cmath>
#include <limits>

#include <gtest/gtest.h>
#include <google/protobuf/text_format.h>
#include <opencv2/imgcodecs.hpp>

#include "client/room_source.h"
#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/remote_map_service.h"
#include "proto/status.pb.h"
#include "tests/integration/child_process.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/" + name; }

std::unique_ptr<ChildProcess> StartServer(int domain, const std::string& name) {
  auto server = std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-server"), "--domain", std::to_string(domain),
                               "--run-for", "120", "--stats-out", TempPath(name + ".stats.txt")},
      TempPath(name + ".server.log"));
  EXPECT_TRUE(server->started());
  return server;
}

proto::TransportOptions Transport(int domain) {
  proto::TransportOptions t;
  t.set_domain_id(domain);
  return t;
}

std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& session,
                                          const std::string& client) {
  auto service = RemoteMapService::Connect(Transport(domain), session, client, 20.0);
  EXPECT_TRUE(service.ok()) << service.status().ToString();
  return service.ok() ? std::move(service).value() : nullptr;
}

TEST(LoopbackTest, ServerAndClientProcessesExchangeFramesAndViews) {
  constexpr int kDomain = 101;
  constexpr int kFrames = 30;
  auto server = StartServer(kDomain, "exchange");
  const std::string views = TempPath("exchange_views");
  ChildProcess client({BinaryPath("paintbrush-client"), "--domain", std::to_string(kDomain),
                       "--source", "room", "--frames", std::to_string(kFrames), "--rate", "0",
                       "--views-out", views},
                      TempPath("exchange.client.log"));
  const std::optional<int> client_exit = client.Wait(120);
  ASSERT_TRUE(client_exit.has_value()) << client.Log();
  ASSERT_EQ(*client_exit, 0) << client.Log() << server->Log();

  // The last view answers the last frame: compare it with the room's exact depth from that pose.
  const cv::Mat depth_mm = cv::imread(views + "/view_depth.png", cv::IMREAD_UNCHANGED);
  const cv::Mat colour = cv::imread(views + "/view_colour.png", cv::IMREAD_COLOR);
  ASSERT_EQ(depth_mm.type(), CV_16UC1);
  ASSERT_EQ(colour.size(), depth_mm.size());
  client::RoomSource room(client::RoomCamera(640, 480, 525), 1, 0);
  const Eigen::Isometry3d T_W_C =
      room.trajectory().PoseAt(client::RoomSource::FrameTimeS(kFrames - 1));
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
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                           "seed: 3 }\nrate_hz: 0\nview_encoding: IMAGE_PNG\n";
  const std::string views = TempPath("street_views");
  ChildProcess client({BinaryPath("paintbrush-client"), "--config", config, "--domain",
                       std::to_string(kDomain), "--frames", std::to_string(kFrames),
                       "--views-out", views},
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

  client::RoomSource room(client::RoomCamera(320, 240, 262.5), 2, 0);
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
    Result<proto::Status> status = probe->SendRawAndWait(transport::Stream::kFrames, e);
    EXPECT_TRUE(status.ok()) << status.status().ToString();
    return status.ok() ? status->code() : proto::INTERNAL;
  };
  const int32_t frame_kind = static_cast<int32_t>(transport::MessageKind::kDepthFrame);
  EXPECT_EQ(raw(99, good.SerializeAsString()), proto::MALFORMED_ENVELOPE);
  EXPECT_EQ(raw(static_cast<int32_t>(transport::MessageKind::kViewRequest), good.SerializeAsString()),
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
  const auto count = [&](const char* code) {
    const auto it = stats->errors().find(code);
    return it == stats->errors().end() ? 0u : it->second;
  };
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
  std::ofstream(config) << "source { kind: \"room\" width: 320 height: 240 focal_px: 262.5 }\n";
  const auto start_client = [&](const std::string& id, const std::string& seed_dir) {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-client"), "--config", config, "--domain",
                                 std::to_string(kDomain), "--frames", "12", "--rate", "0",
                                 "--client-id", id, "--session-id", "session-" + id,
                                 "--views-out", TempPath(seed_dir)},
        TempPath("two_clients." + id + ".log"));
  };
  auto a = start_client("glasses-a", "views_a");
  auto b = start_client("glasses-b", "views_b");
  ASSERT_EQ(a->Wait(120), 0) << a->Log();
  ASSERT_EQ(b->Wait(120), 0) << b->Log();
  // A third client that only asks for a view sees the shared map.
  auto viewer = Connect(kDomain, "session-viewer", "viewer");
  ASSERT_TRUE(viewer);
  client::RoomSource room(client::RoomCamera(320, 240, 262.5), 1, 0);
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

// The loopback profile must carry 30+ processes on one domain (participant indices, ports).
TEST(LoopbackTest, ThirtyClientProcessesAreServedOnOneDomain) {
  constexpr int kDomain = 105;
  constexpr int kClients = 32;
  auto server = StartServer(kDomain, "many");
  const std::string config = TempPath("many_client.pbtxt");
  std::ofstream(config) << "source { kind: \"room\" width: 64 height: 48 focal_px: 52 }\n"
                           "rate_hz: 0\n"
                           "connect_timeout_s: 60\n";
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
