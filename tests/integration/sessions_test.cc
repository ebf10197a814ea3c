// Shared sessions over loopback DDS: a real server process, a mapper and a pose-only client
// process in one session, and this test as a further member. Each test has its own domain.
#include <fcntl.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <map>
#include <optional>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/street_simulator.h"
#include "common/frame_codec.h"
#include "common/transport/remote_map_service.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::StatsWhen;
using testing::TempPath;

// A server publishing its statistics every 100 ms, so that a test sees changes quickly.
std::unique_ptr<ChildProcess> StartSessionServer(int domain, const std::string& name) {
  return StartServer(domain, name, "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n", 150);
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

// This test as member `client` of the session "walk".
std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& client) {
  return testing::Connect(domain, "walk", client);
}

const proto::MemberInfo* FindMember(const proto::ServerStats& stats, const std::string& client) {
  for (const proto::MemberInfo& m : stats.members()) {
    if (m.session_id() == "walk" && m.client_id() == client) return &m;
  }
  return nullptr;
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
  auto server = StartSessionServer(kDomain, "sessions_views");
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
  auto server = StartSessionServer(kDomain, "sessions_roles");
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
  auto server = StartSessionServer(kDomain, "sessions_vanish");
  auto probe = Connect(kDomain, "probe");
  ASSERT_TRUE(probe);
  ASSERT_TRUE(probe->Join(proto::MEMBER_ROLE_MAPPER).ok());
  auto user =
      StartClient(kDomain, "sessions_vanish.user",
                  {"--client-id", "user", "--role", "pose-only", "--pipeline", "direct", "--rate",
                   "10", "--run-for", std::to_string(static_cast<int>(100 * testing::kTimeScale)),
                   "--command", "show labels"});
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
  // The lease is 1 s (times kTimeScale); the stats come every 100 ms.
  EXPECT_LE(noticed_s, 2.0 * testing::kTimeScale);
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

// What the helper painted for the view-mode test: two classes of the street, each with its
// pixels in the view from `frame`'s pose.
struct PaintedStreet {
  client::sim::SimFrame frame;
  std::string names[2];
};

// The helper fuses exact street frames, then paints the two classes with most near pixels in the
// last frame (every 4th pixel each way) and names them.
void PaintTwoClasses(RemoteMapService& helper, PaintedStreet* painted) {
  auto sim = client::sim::StreetSimulator::Create(StreetOptions());
  ASSERT_TRUE(sim.ok());
  for (uint64_t i = 0; i <= 20; i += 2) {
    ASSERT_TRUE(helper.SubmitFrame(FrameToProto((*sim)->LeftRgbd(i), FrameEncoding{})).status.ok());
  }
  painted->frame = (*sim)->Frame(20);
  const client::sim::SimFrame& frame = painted->frame;
  std::map<uint8_t, int> near_pixels;
  for (int v = 0; v < frame.depth_m.rows; ++v) {
    for (int u = 0; u < frame.depth_m.cols; ++u) {
      const float z = frame.depth_m.at<float>(v, u);
      if (z > 0.5f && z < 12.0f) ++near_pixels[frame.class_id.at<uint8_t>(v, u)];
    }
  }
  std::vector<std::pair<int, uint8_t>> ranked;
  for (const auto& [id, count] : near_pixels) ranked.emplace_back(count, id);
  std::sort(ranked.rbegin(), ranked.rend());
  ASSERT_GE(ranked.size(), 2u);
  for (int k = 0; k < 2; ++k) {
    const uint8_t id = ranked[k].second;
    for (const auto& c : (*sim)->world().classes()) {
      if (c.id == id) painted->names[k] = c.name;
    }
    proto::Command stroke;
    stroke.mutable_stroke()->set_stroke_id(k + 1);
    stroke.mutable_stroke()->set_brush_radius_m(0.15f);
    for (int v = 0; v < frame.depth_m.rows; v += 4) {
      for (int u = 0; u < frame.depth_m.cols; u += 4) {
        const float z = frame.depth_m.at<float>(v, u);
        if (frame.class_id.at<uint8_t>(v, u) != id || !(z > 0.5f && z < 12.0f)) continue;
        const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, v, z);
        for (int c = 0; c < 3; ++c) stroke.mutable_stroke()->add_points_w(static_cast<float>(p[c]));
      }
    }
    ASSERT_TRUE(helper.SendCommand(stroke).ok());
    proto::Command label;
    label.mutable_label()->set_class_name(painted->names[k]);
    const Status labelled = helper.SendCommand(label);
    ASSERT_TRUE(labelled.ok()) << labelled.ToString();
  }
}

// The user's view from the painted frame's pose, decoded: images and class ids.
struct UserView {
  proto::RaycastView message;
  ViewImages images;
  cv::Mat class_id;
};

UserView ViewOf(RemoteMapService& user, const client::sim::SimFrame& frame, uint64_t id,
                const std::optional<Eigen::Vector3d>& laser_W = std::nullopt) {
  proto::ViewRequest request;
  request.set_request_id(id);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(frame.camera);
  *request.mutable_t_w_c() = PoseToProto(frame.T_W_C);
  if (laser_W) {
    for (int k = 0; k < 3; ++k) request.add_laser_points_w(static_cast<float>((*laser_W)[k]));
  }
  UserView out;
  Result<proto::RaycastView> view = user.RequestView(request);
  EXPECT_TRUE(view.ok()) << view.status().ToString();
  if (!view.ok()) return out;
  out.message = *view;
  out.images = DecodeViewImages(*view).value();
  if (!view->class_ids().empty()) {
    out.class_id =
        cv::imdecode(std::vector<uint8_t>(view->class_ids().begin(), view->class_ids().end()),
                     cv::IMREAD_UNCHANGED);
  }
  return out;
}

uint32_t ClassIdOf(const proto::RaycastView& view, const std::string& name) {
  for (const proto::ClassInfo& c : view.classes()) {
    if (c.name() == name) return c.id();
  }
  return 0;
}

// Of the pixels of class `id` (away from the laser cursor's dots), those in grey and in colour.
void CountGrey(const UserView& view, uint32_t id, const std::vector<Eigen::Vector2d>& dots,
               int* grey, int* colour) {
  *grey = *colour = 0;
  for (int v = 0; v < view.class_id.rows; ++v) {
    for (int u = 0; u < view.class_id.cols; ++u) {
      if (view.class_id.at<uint16_t>(v, u) != id) continue;
      bool near_dot = false;
      for (const Eigen::Vector2d& d : dots) near_dot |= (d - Eigen::Vector2d(u, v)).norm() < 6.0;
      if (near_dot) continue;
      const cv::Vec3b px = view.images.shaded_bgr.at<cv::Vec3b>(v, u);
      const bool g = px[0] == px[1] && px[1] == px[2];
      *grey += g;
      *colour += !g;
    }
  }
}

// A surface point of class `id` in `view` near the image centre, in the world frame.
std::optional<Eigen::Vector3d> PointOfClass(const UserView& view, uint32_t id,
                                            const client::sim::SimFrame& frame,
                                            Eigen::Vector2d* pixel) {
  double best = 1e9;
  std::optional<Eigen::Vector3d> point;
  for (int v = 10; v < view.class_id.rows - 10; ++v) {
    for (int u = 10; u < view.class_id.cols - 10; ++u) {
      const float z = view.images.depth_m.at<float>(v, u);
      if (view.class_id.at<uint16_t>(v, u) != id || !(z > 0)) continue;
      const double d = std::hypot(u - view.class_id.cols / 2.0, v - view.class_id.rows / 2.0);
      if (d >= best) continue;
      best = d;
      point = frame.T_W_C * frame.camera.Unproject(u, v, z);
      *pixel = Eigen::Vector2d(u, v);
    }
  }
  return point;
}

// The helper paints two classes; the user, a pose-only member, chooses her views by command: a
// highlight changes only the classes it names, interactive highlight follows her laser dot from
// one class to the other and names it, and depth to brightness is monotone in depth.
TEST(SessionsTest, PoseOnlyMembersViewModesOverLoopback) {
  constexpr int kDomain = 114;
  auto server = StartSessionServer(kDomain, "sessions_modes");
  auto helper = Connect(kDomain, "helper");
  auto user = Connect(kDomain, "user");
  ASSERT_TRUE(helper && user);
  ASSERT_TRUE(helper->Join(proto::MEMBER_ROLE_MAPPER).ok());
  ASSERT_TRUE(user->Join(proto::MEMBER_ROLE_POSE_ONLY).ok());
  PaintedStreet painted;
  ASSERT_NO_FATAL_FAILURE(PaintTwoClasses(*helper, &painted));
  const auto command = [&](const std::string& text) {
    proto::Command c;
    c.mutable_view()->set_content(proto::VIEW_CONTENT_HIGHLIGHT);
    c.mutable_view()->add_highlight_classes(text);
    return user->SendCommand(c);
  };

  // Highlight one class, then the other.
  ASSERT_TRUE(command(painted.names[0]).ok());
  const UserView first = ViewOf(*user, painted.frame, 1);
  ASSERT_TRUE(command(painted.names[1]).ok());
  const UserView second = ViewOf(*user, painted.frame, 2);
  const uint32_t a = ClassIdOf(first.message, painted.names[0]);
  const uint32_t b = ClassIdOf(first.message, painted.names[1]);
  ASSERT_TRUE(a != 0 && b != 0);
  int grey = 0, colour = 0;
  CountGrey(first, a, {}, &grey, &colour);
  EXPECT_GT(colour, 200);
  EXPECT_EQ(grey, 0);
  CountGrey(first, b, {}, &grey, &colour);
  EXPECT_GT(grey, 200);
  EXPECT_EQ(colour, 0);
  CountGrey(second, a, {}, &grey, &colour);
  EXPECT_EQ(colour, 0);
  CountGrey(second, b, {}, &grey, &colour);
  EXPECT_EQ(grey, 0);
  int unlabelled = 0, differ = 0;
  for (int v = 0; v < first.class_id.rows; ++v) {
    for (int u = 0; u < first.class_id.cols; ++u) {
      if (first.class_id.at<uint16_t>(v, u) != 0) continue;
      ++unlabelled;
      differ += first.images.shaded_bgr.at<cv::Vec3b>(v, u) !=
                second.images.shaded_bgr.at<cv::Vec3b>(v, u);
    }
  }
  EXPECT_GT(unlabelled, 0);
  EXPECT_EQ(differ, 0);

  // Interactive: the dot on one class, then on the other.
  proto::Command interactive;
  interactive.mutable_view()->set_content(proto::VIEW_CONTENT_HIGHLIGHT);
  interactive.mutable_view()->set_highlight_at_laser(true);
  ASSERT_TRUE(user->SendCommand(interactive).ok());
  std::vector<Eigen::Vector2d> dots(2);
  const std::optional<Eigen::Vector3d> on_a = PointOfClass(first, a, painted.frame, &dots[0]);
  const std::optional<Eigen::Vector3d> on_b = PointOfClass(first, b, painted.frame, &dots[1]);
  ASSERT_TRUE(on_a && on_b);
  const UserView pointing_a = ViewOf(*user, painted.frame, 3, on_a);
  EXPECT_EQ(pointing_a.message.pointed_class(), painted.names[0]);
  CountGrey(pointing_a, a, dots, &grey, &colour);
  EXPECT_GT(colour, 200);
  CountGrey(pointing_a, b, dots, &grey, &colour);
  EXPECT_EQ(colour, 0);
  const UserView pointing_b = ViewOf(*user, painted.frame, 4, on_b);
  EXPECT_EQ(pointing_b.message.pointed_class(), painted.names[1]);
  CountGrey(pointing_b, a, dots, &grey, &colour);
  EXPECT_EQ(colour, 0);
  CountGrey(pointing_b, b, dots, &grey, &colour);
  EXPECT_GT(colour, 200);

  // Depth to brightness: grey, non-increasing with depth (the cursor's dots left out).
  proto::Command depth;
  depth.mutable_view()->set_content(proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  depth.mutable_view()->set_near_m(1.0f);
  depth.mutable_view()->set_far_m(12.0f);
  ASSERT_TRUE(user->SendCommand(depth).ok());
  const UserView bright = ViewOf(*user, painted.frame, 5);
  std::vector<std::pair<float, int>> by_depth;
  for (int v = 0; v < bright.images.depth_m.rows; ++v) {
    for (int u = 0; u < bright.images.depth_m.cols; ++u) {
      const float z = bright.images.depth_m.at<float>(v, u);
      bool near_dot = false;
      for (const Eigen::Vector2d& d : dots) near_dot |= (d - Eigen::Vector2d(u, v)).norm() < 6.0;
      if (!(z > 0) || near_dot) continue;
      by_depth.emplace_back(z, bright.images.shaded_bgr.at<cv::Vec3b>(v, u)[1]);
    }
  }
  ASSERT_GT(by_depth.size(), 10000u);
  std::sort(by_depth.begin(), by_depth.end());
  for (size_t i = 1; i < by_depth.size(); ++i) {
    ASSERT_LE(by_depth[i].second, by_depth[i - 1].second) << "at depth " << by_depth[i].first;
  }
  EXPECT_GT(by_depth.front().second - by_depth.back().second, 100);
  EXPECT_EQ(bright.message.content(), proto::VIEW_CONTENT_DEPTH_BRIGHTNESS);
  EXPECT_EQ(bright.message.map_revision(), 11u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace paintbrush
