// Shared sessions over loopback DDS: a real server process, a mapper and a pose-only client
// process in one session, and this test as a further member. Each test has its own domain.
#include <fcntl.h>

#include <chrono>
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/transport/remote_map_service.h"
#include "tests/integration/child_process.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/" + name; }

// A server publishing its statistics every 100 ms, so that a test sees changes quickly.
std::unique_ptr<ChildProcess> StartServer(int domain, const std::string& name) {
  const std::string config = TempPath(name + ".server.pbtxt");
  std::ofstream(config) << "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n";
  auto server = std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-server"), "--config", config, "--domain",
                               std::to_string(domain), "--run-for", "150"},
      TempPath(name + ".server.log"));
  EXPECT_TRUE(server->started());
  return server;
}

// Street frames at quarter size, seed 3: the helper's map and the user's walk.
std::string StreetConfig(const std::string& name) {
  const std::string config = TempPath(name + ".client.pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                           "seed: 3 }\nview_encoding: IMAGE_PNG\nsession_id: \"walk\"\n";
  return config;
}

std::unique_ptr<ChildProcess> StartClient(int domain, const std::string& name,
                                          std::vector<std::string> extra) {
  std::vector<std::string> args = {BinaryPath("paintbrush-client"), "--config", StreetConfig(name),
                                   "--domain", std::to_string(domain)};
  args.insert(args.end(), extra.begin(), extra.end());
  return std::make_unique<ChildProcess>(args, TempPath(name + ".log"));
}

std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& client) {
  proto::TransportOptions transport;
  transport.set_domain_id(domain);
  auto service = RemoteMapService::Connect(transport, "walk", client, 20.0);
  EXPECT_TRUE(service.ok()) << service.status().ToString();
  return service.ok() ? std::move(service).value() : nullptr;
}

const proto::MemberInfo* FindMember(const proto::ServerStats& stats, const std::string& client) {
  for (const proto::MemberInfo& m : stats.members()) {
    if (m.session_id() == "walk" && m.client_id() == client) return &m;
  }
  return nullptr;
}

// Polls the stats until `done` holds for them or `timeout_s` passes; the last stats seen.
template <typename Done>
proto::ServerStats StatsWhen(RemoteMapService& service, double timeout_s, Done done) {
  const auto start = std::chrono::steady_clock::now();
  proto::ServerStats stats;
  while (std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() <
         timeout_s) {
    Result<proto::ServerStats> got = service.GetStats();
    if (got.ok()) {
      stats = *got;
      if (done(stats)) break;
    }
  }
  return stats;
}

client::sim::StreetSimOptions StreetOptions() {
  client::sim::StreetSimOptions options;
  options.seed = 3;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 250;
  return options;
}

// The helper maps the street; the user, a pose-only member of the same session, streams only her
// poses and gets views of the helper's map from them: her last view is the street at her pose.
TEST(SessionsTest, PoseOnlyUserSeesTheMappersMapFromHerPoses) {
  constexpr int kDomain = 111;
  constexpr int kFrames = 20;
  auto server = StartServer(kDomain, "sessions_views");
  auto helper = StartClient(kDomain, "sessions_views.helper",
                            {"--client-id", "helper", "--pipeline", "direct", "--frames",
                             std::to_string(kFrames), "--rate", "0", "--view-every", "0"});
  ASSERT_EQ(helper->Wait(120), 0) << helper->Log();
  const std::string views = TempPath("sessions_views_user");
  auto user =
      StartClient(kDomain, "sessions_views.user",
                  {"--client-id", "user", "--role", "pose-only", "--pipeline", "direct", "--frames",
                   std::to_string(kFrames), "--rate", "0", "--views-out", views});
  ASSERT_EQ(user->Wait(120), 0) << user->Log();
  EXPECT_NE(user->Log().find("\"role\": \"pose-only\""), std::string::npos) << user->Log();

  auto sim = client::sim::StreetSimulator::Create(StreetOptions());
  ASSERT_TRUE(sim.ok());
  const RgbdFrame truth = (*sim)->LeftRgbd(kFrames - 1);
  const cv::Mat depth_mm = cv::imread(views + "/view_depth.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth_mm.size(), truth.depth_m.size());
  int near = 0, within = 0;
  for (int v = 0; v < depth_mm.rows; ++v) {
    for (int u = 0; u < depth_mm.cols; ++u) {
      const float z = truth.depth_m.at<float>(v, u);
      if (!(z > 0.3f && z < 15.0f)) continue;
      ++near;
      const int mm = depth_mm.at<uint16_t>(v, u);
      within += mm > 0 && std::abs(mm * 0.001 - z) <= 0.08;
    }
  }
  ASSERT_GT(near, depth_mm.rows * depth_mm.cols / 4);
  EXPECT_GE(within, 0.9 * near) << within << " of " << near;

  auto probe = Connect(kDomain, "probe");
  ASSERT_TRUE(probe);
  ASSERT_TRUE(probe->Join(proto::MEMBER_ROLE_VIEWER).ok());
  Result<proto::ServerStats> stats = probe->GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->frames_fused(), static_cast<uint64_t>(kFrames));  // the user fused nothing
  EXPECT_EQ(stats->views_rendered(), static_cast<uint64_t>(kFrames));
  EXPECT_EQ(FindMember(*stats, "user"), nullptr);  // both clients left at their end
  EXPECT_EQ(FindMember(*stats, "helper"), nullptr);
  EXPECT_TRUE(stats->errors().empty());
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// A pose-only member's frames and strokes are refused with PERMISSION_DENIED, counted, and the
// map stays as it was; its view requests are served.
TEST(SessionsTest, PoseOnlyMemberCannotSendFramesOrStrokes) {
  constexpr int kDomain = 112;
  auto server = StartServer(kDomain, "sessions_roles");
  auto helper = Connect(kDomain, "helper");
  auto user = Connect(kDomain, "user");
  ASSERT_TRUE(helper && user);
  ASSERT_TRUE(helper->Join(proto::MEMBER_ROLE_MAPPER).ok());
  const Status joined = user->Join(proto::MEMBER_ROLE_POSE_ONLY);
  ASSERT_TRUE(joined.ok()) << joined.ToString();

  auto sim = client::sim::StreetSimulator::Create(StreetOptions());
  ASSERT_TRUE(sim.ok());
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(
        helper->SubmitFrame(FrameToProto((*sim)->LeftRgbd(i), FrameEncoding{})).status.ok());
  }
  proto::ViewRequest request;
  request.set_request_id(1);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto((*sim)->LeftRgbd(2).camera);
  *request.mutable_t_w_c() = PoseToProto((*sim)->LeftRgbd(2).T_W_C);
  Result<proto::RaycastView> before = user->RequestView(request);
  ASSERT_TRUE(before.ok()) << before.status().ToString();

  const FrameReply frame = user->SubmitFrame(FrameToProto((*sim)->LeftRgbd(3), FrameEncoding{}));
  EXPECT_EQ(frame.status.code(), StatusCode::kPermissionDenied) << frame.status.ToString();
  proto::Command stroke;
  stroke.mutable_stroke()->set_stroke_id(1);
  stroke.mutable_stroke()->set_brush_radius_m(0.1f);
  for (float v : {1.0f, 0.0f, 5.0f}) stroke.mutable_stroke()->add_points_w(v);
  EXPECT_EQ(user->SendCommand(stroke).code(), StatusCode::kPermissionDenied);

  request.set_request_id(2);
  Result<proto::RaycastView> after = user->RequestView(request);
  ASSERT_TRUE(after.ok()) << after.status().ToString();
  EXPECT_EQ(after->depth(), before->depth());
  EXPECT_EQ(after->colour(), before->colour());
  Result<proto::ServerStats> stats = helper->GetStats();
  ASSERT_TRUE(stats.ok());
  EXPECT_EQ(stats->frames_fused(), 3u);
  EXPECT_EQ(stats->strokes_received(), 0u);
  EXPECT_EQ(stats->errors().at("PERMISSION_DENIED"), 2u);
  const proto::MemberInfo* member = FindMember(*stats, "user");
  ASSERT_NE(member, nullptr);
  EXPECT_EQ(member->refused_for_role(), 2u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// A pose-only client process killed mid-walk is noticed within 2 s through the membership lease:
// it is marked away and its cursor freed, its membership kept; the same identity rejoining gets
// its membership and its view settings back.
TEST(SessionsTest, KilledClientIsNoticedAndItsRejoinGetsItsSettingsBack) {
  constexpr int kDomain = 113;
  auto server = StartServer(kDomain, "sessions_vanish");
  auto probe = Connect(kDomain, "probe");
  ASSERT_TRUE(probe);
  ASSERT_TRUE(probe->Join(proto::MEMBER_ROLE_MAPPER).ok());
  auto user = StartClient(kDomain, "sessions_vanish.user",
                          {"--client-id", "user", "--role", "pose-only", "--pipeline", "direct",
                           "--rate", "10", "--run-for", "100", "--command", "show labels"});
  proto::ServerStats stats = StatsWhen(*probe, 60.0, [](const proto::ServerStats& s) {
    const proto::MemberInfo* m = FindMember(s, "user");
    return m != nullptr && m->present() && s.views_rendered() >= 5;
  });
  const proto::MemberInfo* member = FindMember(stats, "user");
  ASSERT_NE(member, nullptr) << user->Log();
  ASSERT_TRUE(member->present());
  EXPECT_EQ(member->role(), proto::MEMBER_ROLE_POSE_ONLY);

  ASSERT_TRUE(user->started());
  user->Stop();  // SIGTERM: the client has no handler, so it dies without a goodbye
  const auto killed = std::chrono::steady_clock::now();
  stats = StatsWhen(*probe, 10.0, [](const proto::ServerStats& s) {
    const proto::MemberInfo* m = FindMember(s, "user");
    return m != nullptr && !m->present();
  });
  const double noticed_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count();
  member = FindMember(stats, "user");
  ASSERT_NE(member, nullptr);  // the session keeps the member
  EXPECT_FALSE(member->present());
  EXPECT_EQ(member->vanished(), 1u);
  EXPECT_EQ(member->cursor_points(), 0u);
  // The lease is 1 s; the stats come every 100 ms.
  EXPECT_LE(noticed_s, 2.0);
  RecordProperty("vanished_noticed_after_ms", static_cast<int>(noticed_s * 1000));

  // The same identity from another process: a rejoin, with the views it had chosen.
  auto again = Connect(kDomain, "user");
  ASSERT_TRUE(again);
  const Status rejoined = again->Join(proto::MEMBER_ROLE_POSE_ONLY);
  ASSERT_TRUE(rejoined.ok()) << rejoined.ToString();
  EXPECT_NE(rejoined.message().find("rejoined"), std::string::npos) << rejoined.message();
  auto sim = client::sim::StreetSimulator::Create(StreetOptions());
  ASSERT_TRUE(sim.ok());
  proto::ViewRequest request;
  request.set_request_id(1);
  *request.mutable_intrinsics() = CameraToProto((*sim)->LeftRgbd(0).camera);
  *request.mutable_t_w_c() = PoseToProto((*sim)->LeftRgbd(0).T_W_C);
  Result<proto::RaycastView> view = again->RequestView(request);
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->content(), proto::VIEW_CONTENT_LABELS);
  stats = *probe->GetStats();
  member = FindMember(stats, "user");
  ASSERT_NE(member, nullptr);
  EXPECT_TRUE(member->present());
  EXPECT_EQ(member->joins(), 2u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace paintbrush
