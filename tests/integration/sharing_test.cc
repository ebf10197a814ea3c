// Two users at once over loopback DDS: a real server process, a mapper client process and a
// pose-only client process (her own glasses pipeline, so her odometry is her own and her relative
// pose is estimated from her keyframes). Her view is checked against a view rendered here, from a
// map fused here out of the very frames the mapper sent (same encoding, same map options), at the
// corrected pose the view says it was rendered at; and that pose against her true pose.
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "client/sim/street_simulator.h"
#include "client/sources/frame_source.h"
#include "client/sources/source_registry.h"
#include "common/frame_codec.h"
#include "server/map_server.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::TempPath;

constexpr int kDomain = 197;
constexpr int kMapperFrames = 30;
constexpr int kUserFrames = 12;  // a keyframe pair at frames 0 and 5, then corrected views

proto::SourceOptions Street() {
  proto::SourceOptions source;
  source.set_kind("street");
  source.set_width(320);
  source.set_height(240);
  source.set_focal_px(250);
  source.set_seed(3);
  source.set_depth("truth");
  return source;
}

// A client on the quarter-size street; `config_extra` adds options to its file.
std::unique_ptr<ChildProcess> StartClient(const std::string& name,
                                          const std::vector<std::string>& extra,
                                          const std::string& config_extra = "") {
  const std::string config = TempPath(name + ".client.pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                           "seed: 3 depth: \"truth\" }\nview_encoding: IMAGE_PNG\n"
                           "session_id: \"walk\"\n"
                        << config_extra;
  std::vector<std::string> args = {BinaryPath("paintbrush-client"), "--config", config, "--domain",
                                   std::to_string(kDomain)};
  args.insert(args.end(), extra.begin(), extra.end());
  return std::make_unique<ChildProcess>(args, TempPath(name + ".log"));
}

// The map the mapper built, fused here: its frames as the direct pipeline encodes them.
std::unique_ptr<map::TsdfMap> FuseMappersFrames(const proto::ServerOptions& server) {
  Result<map::TsdfMapOptions> options = server::MapOptionsFromProto(server.map());
  EXPECT_TRUE(options.ok());
  auto map = std::make_unique<map::TsdfMap>(*options);
  auto source = client::sources::CreateFrameSource(Street(), /*stereo_pairs=*/false);
  EXPECT_TRUE(source.ok());
  for (int i = 0; i < kMapperFrames && (*source)->HasNext(); ++i) {
    Result<client::sources::Frame> frame = (*source)->Next();
    EXPECT_TRUE(frame.ok());
    Result<RgbdFrame> rgbd = client::sources::ToRgbdFrame(*frame);
    EXPECT_TRUE(rgbd.ok());
    Result<RgbdFrame> sent = FrameFromProto(FrameToProto(*rgbd, FrameEncoding{}));
    EXPECT_TRUE(sent.ok());
    map->Fuse(*sent);
  }
  return map;
}

Result<Eigen::Isometry3d> ReadPose(const std::string& path) {
  std::ifstream in(path);
  double values[12];
  for (double& v : values) {
    if (!(in >> v)) return Status(StatusCode::kNotFound, "no pose in " + path);
  }
  return RigidFromRowMajor(values, 12);
}

// The mapper maps the street first; then the user walks it pose-only with her own odometry,
// asking for views at half her cameras' size (view_width, view_height). Her last view, rendered
// at her corrected pose, is the local map's view from that pose at that size, and that pose is her
// true one.
TEST(SharingTest, PoseOnlyViewMatchesTheMapRenderedAtHerCorrectedPose) {
  auto server = StartServer(kDomain, "sharing_corrected",
                            "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n", 120);
  auto mapper = StartClient("sharing_corrected.mapper",
                            {"--client-id", "helper", "--pipeline", "direct", "--frames",
                             std::to_string(kMapperFrames), "--rate", "0", "--view-every", "0"});
  ASSERT_EQ(mapper->Wait(90), 0) << mapper->Log();
  const std::string views = TempPath("sharing_corrected_user");
  auto user =
      StartClient("sharing_corrected.user",
                  {"--client-id", "user", "--role", "pose-only", "--pipeline", "glasses",
                   "--frames", std::to_string(kUserFrames), "--rate", "0", "--views-out", views},
                  "view_width: 160\nview_height: 120\n");
  ASSERT_EQ(user->Wait(90), 0) << user->Log();
  EXPECT_NE(user->Log().find("alignment corrected"), std::string::npos) << user->Log();

  Result<Eigen::Isometry3d> T_W_C = ReadPose(views + "/view_pose.txt");
  ASSERT_TRUE(T_W_C.ok()) << T_W_C.status().ToString();
  auto sim = client::sim::StreetSimulator::Create([] {
    client::sim::StreetSimOptions o;
    o.seed = 3;
    o.rig.width = 320;
    o.rig.height = 240;
    o.rig.focal_px = 250;
    return o;
  }());
  ASSERT_TRUE(sim.ok());
  const RgbdFrame truth = (*sim)->LeftRgbd(kUserFrames - 1);
  EXPECT_LT((T_W_C->translation() - truth.T_W_C.translation()).norm(), 0.05);
  EXPECT_LT(Eigen::AngleAxisd(T_W_C->linear().transpose() * truth.T_W_C.linear()).angle(),
            1.0 * M_PI / 180);

  const proto::ServerOptions options = server::DefaultServerOptions();
  const std::unique_ptr<map::TsdfMap> map = FuseMappersFrames(options);
  const map::RenderedView local =
      map->Raycast(truth.camera.Resized(160, 120), *T_W_C,
                   {options.raycast().max_range_m(), options.raycast().min_weight(),
                    options.raycast().predict_from_neighbours()});
  const cv::Mat depth_mm = cv::imread(views + "/view_depth.png", cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth_mm.size(), cv::Size(160, 120));
  ASSERT_EQ(depth_mm.size(), local.depth_m.size());
  int surface = 0, same = 0;
  for (int v = 0; v < depth_mm.rows; ++v) {
    for (int u = 0; u < depth_mm.cols; ++u) {
      const double hers_m = depth_mm.at<uint16_t>(v, u) * 0.001;
      const double here_m = local.depth_m.at<float>(v, u);
      if (!(hers_m > 0 || here_m > 0)) continue;
      ++surface;
      same += hers_m > 0 && here_m > 0 && std::abs(hers_m - here_m) <= 0.01;
    }
  }
  ASSERT_GT(surface, depth_mm.rows * depth_mm.cols / 2);
  EXPECT_GE(same, 0.99 * surface) << same << " of " << surface;
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace paintbrush
