// paintbrush-viewer: joins a session as a viewer member, keeps the merged mesh of the map's
// blocks (Draco over DDS), and writes it as PLY and Draco files and PNG renders.
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>

#include <opencv2/imgcodecs.hpp>

#include "client/viewer/map_subscriber.h"
#include "client/viewer/mesh_output.h"
#include "client/viewer/web_server.h"
#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/member_role.h"
#include "common/options.h"
#include "common/transport/remote_map_service.h"
#include "proto/viewer_options.pb.h"
#include "server/mesh/viewer_streams.h"

namespace paintbrush {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

constexpr char kDefaultViewerOptionsText[] = R"pb(
  transport { domain_id: 0 partition: "tile-0" max_payload_bytes: 33554432 }
  client_id: "viewer-1"
  session_id: "session-1"
  run_for_s: 0
  connect_timeout_s: 10
  png: false
  png_width: 960
  png_height: 720
  follow: ""
  exit_after_blocks: 0
  settle_s: 1
  http_port: 0
  http_address: "127.0.0.1"
  max_kbps: 0
)pb";

CommandLine MakeCommandLine() {
  CommandLine cli("paintbrush-viewer",
                  "Follows the shared map as a viewer member: merges the server's Draco mesh "
                  "blocks and writes the map as PLY, Draco and PNG renders.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.ViewerOptions)",
                ProjectRoot() + "/deploy/viewer.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides transport.domain_id");
  cli.AddOption("session", "session to join, overrides session_id");
  cli.AddOption("id", "this viewer's client id, overrides client_id");
  cli.AddOption("run-for", "seconds to run, overrides run_for_s (0 = until SIGINT/SIGTERM)");
  cli.AddOption("out", "write map.ply, map.drc (and with --png the renders) here on exit");
  cli.AddOption("exit-after-blocks",
                "exit once this many blocks are merged and quiet for "
                "settle_s, overrides exit_after_blocks");
  cli.AddOption("http", "serve the live map page on this port, overrides http_port");
  cli.AddOption("follow", "render perspective.png from this member's camera, overrides follow");
  cli.AddOption("max-kbps",
                "bandwidth limit of this viewer's map blocks, kbit/s (0 = none), overrides "
                "max_kbps");
  cli.AddFlag("png", "render top_down.png and perspective.png into --out on exit");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  return cli;
}

Result<proto::ViewerOptions> LoadOptions(const CommandLine& cli) {
  proto::ViewerOptions options;
  if (Status s = MergeOptionsText(kDefaultViewerOptionsText, "built-in viewer defaults", &options);
      !s.ok()) {
    return s;
  }
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok()) return s;
  if (cli.Has("domain")) {
    Result<int> domain = cli.GetInt("domain");
    if (!domain.ok()) return domain.status();
    options.mutable_transport()->set_domain_id(*domain);
  }
  if (cli.Has("session")) options.set_session_id(cli.Get("session"));
  if (cli.Has("id")) options.set_client_id(cli.Get("id"));
  if (cli.Has("out")) options.set_out_dir(cli.Get("out"));
  if (cli.Has("png")) options.set_png(true);
  if (cli.Has("follow")) options.set_follow(cli.Get("follow"));
  if (cli.Has("http")) {
    Result<int> port = cli.GetInt("http");
    if (!port.ok()) return port.status();
    options.set_http_port(*port);
  }
  if (Status s = cli.OverrideNumber("max-kbps", [&](double v) { options.set_max_kbps(v); });
      !s.ok()) {
    return s;
  }
  if (Status s = cli.OverrideNumber("run-for", [&](double v) { options.set_run_for_s(v); });
      !s.ok()) {
    return s;
  }
  if (Status s =
          cli.OverrideNumber("exit-after-blocks",
                             [&](double v) { options.set_exit_after_blocks(static_cast<int>(v)); });
      !s.ok()) {
    return s;
  }
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "viewer option " + field + " " + why);
  };
  if (options.transport().domain_id() < 0 || options.transport().domain_id() > 232)
    return bad("transport.domain_id", "must be in 0..232");
  if (options.client_id().empty() || options.session_id().empty())
    return bad("client_id / session_id", "must not be empty");
  if (!(options.run_for_s() >= 0)) return bad("run_for_s", "must be >= 0");
  if (options.png_width() < 16 || options.png_height() < 16 || options.png_width() > 8192 ||
      options.png_height() > 8192)
    return bad("png_width / png_height", "must be in 16..8192");
  if (options.png() && options.out_dir().empty()) return bad("png", "needs out_dir (--out)");
  if (!options.follow().empty() && !options.png() && !(options.max_kbps() > 0))
    return bad("follow", "needs png (--png) or max_kbps (--max-kbps)");
  if (!(options.max_kbps() >= 0 && options.max_kbps() <= 1e7))
    return bad("max_kbps", "must be in 0..1e7");
  if (options.exit_after_blocks() < 0) return bad("exit_after_blocks", "must be >= 0");
  if (options.http_port() < 0 || options.http_port() > 65535)
    return bad("http_port", "must be in 0..65535");
  return options;
}

// The merged map's files: map.ply, map.drc, blocks.txt ("x y z map_version lod faces" per block)
// and, with png, the two renders.
Status WriteOutputs(const proto::ViewerOptions& options, const mesh::BlockMesh& merged,
                    const std::vector<viewer::BlockSummary>& blocks,
                    const std::optional<viewer::MemberView>& followed, double voxel_size_m) {
  const std::filesystem::path dir(options.out_dir());
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return {StatusCode::kInternal, "cannot create " + dir.string()};
  {
    std::ofstream list(dir / "blocks.txt");
    for (const viewer::BlockSummary& b : blocks) {
      list << b.block.x() << ' ' << b.block.y() << ' ' << b.block.z() << ' ' << b.map_version << ' '
           << b.lod << ' ' << b.faces << '\n';
    }
    if (!list) return {StatusCode::kInternal, "cannot write blocks.txt in " + dir.string()};
  }
  if (Status s = viewer::WritePly(merged, (dir / "map.ply").string()); !s.ok()) return s;
  if (!merged.empty()) {
    if (Status s = viewer::WriteDraco(merged, voxel_size_m, (dir / "map.drc").string()); !s.ok())
      return s;
  }
  if (!options.png()) return Status::Ok();
  const int w = options.png_width(), h = options.png_height();
  const cv::Mat top = viewer::RenderTopDown(merged, w, h);
  // The followed member's view (its field of view across the width), else the overview.
  const double focal =
      followed ? w / (2 * std::tan(followed->fov_x_deg * M_PI / 360)) : viewer::PngFocalPx(w);
  const PinholeCamera camera = PinholeCamera::Centred(w, h, focal);
  const Eigen::Isometry3d T_W_C =
      followed ? followed->T_W_C : viewer::PoseOf(viewer::OverviewLookAt(merged));
  const cv::Mat perspective = viewer::RenderPerspective(merged, camera, T_W_C);
  if (!cv::imwrite((dir / "top_down.png").string(), top) ||
      !cv::imwrite((dir / "perspective.png").string(), perspective)) {
    return {StatusCode::kInternal, "cannot write the PNGs in " + dir.string()};
  }
  return Status::Ok();
}

bool Done(const proto::ViewerOptions& options, const viewer::MapSubscriber& subscriber,
          std::chrono::steady_clock::time_point deadline) {
  if (g_stop) return true;
  if (options.run_for_s() > 0 && std::chrono::steady_clock::now() >= deadline) return true;
  return options.exit_after_blocks() > 0 &&
         subscriber.WaitForBlocks(static_cast<size_t>(options.exit_after_blocks()),
                                  options.settle_s(), 0.0);
}

// The page, when asked for: served from the source tree's client/viewer/web.
Result<std::unique_ptr<viewer::WebServer>> StartPage(const proto::ViewerOptions& options,
                                                     const viewer::MapSubscriber& subscriber) {
  if (options.http_port() == 0) return std::unique_ptr<viewer::WebServer>();
  viewer::WebServerOptions web;
  web.address = options.http_address();
  web.port = options.http_port();
  web.web_root = ProjectRoot() + "/client/viewer/web";
  web.fov_y_deg = viewer::PngFovYDeg(options.png_width(), options.png_height());
  return viewer::WebServer::Start(web, &subscriber);
}

// The session's members with a camera, from the server's stats.
std::vector<viewer::MemberView> MembersOf(const proto::ServerStats& stats,
                                          const std::string& session_id, bool present_only) {
  std::vector<viewer::MemberView> out;
  for (const proto::MemberInfo& m : stats.members()) {
    if (m.session_id() != session_id || (present_only && !m.present()) || !m.has_t_w_c_latest())
      continue;
    Result<Eigen::Isometry3d> pose = PoseFromProto(m.t_w_c_latest());
    Result<PinholeCamera> camera = CameraFromProto(m.camera_latest());
    if (!pose.ok() || !camera.ok()) continue;
    viewer::MemberView view;
    view.client_id = m.client_id();
    view.role = RoleName(m.role());
    view.T_W_C = *pose;
    view.fov_x_deg = 2 * std::atan(camera->width / (2 * camera->fx)) * 180 / M_PI;
    view.fov_y_deg = 2 * std::atan(camera->height / (2 * camera->fy)) * 180 / M_PI;
    out.push_back(view);
  }
  return out;
}

// Follows the map until done: the page's camera frames the map as it grows, and every second
// the members' cameras go to the page. The newest camera of the followed member, if any.
std::optional<viewer::MemberView> Follow(const proto::ViewerOptions& options,
                                         const viewer::MapSubscriber& subscriber,
                                         RemoteMapService* service, viewer::WebServer* page) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options.run_for_s() * 1000));
  size_t framed_blocks = 0;
  std::optional<viewer::MemberView> followed;
  auto next_poll = std::chrono::steady_clock::now();
  while (!Done(options, subscriber, deadline)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    if (std::chrono::steady_clock::now() < next_poll) continue;
    // A followed member's camera is looked for five times a second (a short walk is over in a
    // few statistics periods); the page's members once a second.
    next_poll = std::chrono::steady_clock::now() +
                std::chrono::milliseconds(options.follow().empty() ? 1000 : 200);
    if (page != nullptr) {
      if (const size_t blocks = subscriber.Stats().blocks; blocks != framed_blocks) {
        framed_blocks = blocks;
        const viewer::LookAt look = viewer::OverviewLookAt(subscriber.Combined());
        page->SetCamera(look.eye_W, look.target_W);
      }
    }
    if (page == nullptr && options.follow().empty()) continue;
    Result<proto::ServerStats> stats = service->GetStats();
    if (!stats.ok()) continue;
    // The followed member's newest camera, also once it has left (its last view of the map).
    for (const viewer::MemberView& m : MembersOf(*stats, options.session_id(), false)) {
      if (m.client_id == options.follow()) followed = m;
    }
    if (page != nullptr) page->SetMembers(MembersOf(*stats, options.session_id(), true));
  }
  return followed;
}

int Run(const proto::ViewerOptions& options) {
  auto service = RemoteMapService::Connect(options.transport(), options.session_id(),
                                           options.client_id(), options.connect_timeout_s());
  if (!service.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: %s\n", service.status().ToString().c_str());
    return 1;
  }
  proto::Membership request;  // a limited viewer's stream, ordered around the followed member
  request.set_max_kbps(options.max_kbps());
  if (options.max_kbps() > 0) request.set_follow(options.follow());
  if (Status s = (*service)->Join(proto::MEMBER_ROLE_VIEWER, request); !s.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: join refused: %s\n", s.ToString().c_str());
    return 1;
  }
  auto participant = transport::Participant::Create(options.transport().domain_id(),
                                                    options.transport().cyclonedds_config());
  if (!participant.ok()) return 1;
  // A limited viewer reads only its own partition: the shared stream's bytes never reach it.
  const std::string partition =
      options.max_kbps() > 0
          ? mesh::ViewerStreams::PartitionOf(options.transport().partition(), options.client_id())
          : options.transport().partition();
  // Only the server that answered the join may write the map (its blocks come from the same
  // participant as its answers).
  if ((*service)->server_writer().empty()) {
    std::fprintf(stderr, "paintbrush-viewer: the join's answer named no server participant\n");
    return 1;
  }
  auto subscriber =
      viewer::MapSubscriber::Create(**participant, partition, (*service)->server_writer());
  if (!subscriber.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: %s\n", subscriber.status().ToString().c_str());
    return 1;
  }
  auto page = StartPage(options, **subscriber);
  if (!page.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: %s\n", page.status().ToString().c_str());
    return 1;
  }
  std::printf("paintbrush-viewer: joined %s as %s (viewer)\n", options.session_id().c_str(),
              options.client_id().c_str());
  if (*page) {
    std::printf("paintbrush-viewer: map page on http://%s:%d/\n", options.http_address().c_str(),
                options.http_port());
  }
  std::fflush(stdout);
  const std::optional<viewer::MemberView> followed =
      Follow(options, **subscriber, service->get(), page->get());

  const viewer::SubscriberStats stats = (*subscriber)->Stats();
  const mesh::BlockMesh merged = (*subscriber)->Combined();
  const std::vector<viewer::BlockSummary> blocks = (*subscriber)->Blocks();
  std::printf(
      "paintbrush-viewer: %zu blocks, %zu vertices, %zu faces, %llu bytes, %llu refused, "
      "%llu forged ignored\n",
      stats.blocks, merged.vertex_count(), merged.face_count(),
      static_cast<unsigned long long>(stats.bytes), static_cast<unsigned long long>(stats.refused),
      static_cast<unsigned long long>(stats.forged_ignored));
  if (*page) {
    const viewer::WebServerStats web = (*page)->Stats();
    std::printf(
        "paintbrush-viewer: page: %llu opened, %llu blocks sent, page reported %lld "
        "blocks, %llu malformed messages refused\n",
        static_cast<unsigned long long>(web.pages_opened),
        static_cast<unsigned long long>(web.blocks_sent), static_cast<long long>(web.page_blocks),
        static_cast<unsigned long long>(web.malformed_messages));
  }
  page->reset();
  subscriber->reset();
  (void)(*service)->Leave();
  if (!options.out_dir().empty()) {
    // The voxel size only sets the whole map's Draco quantisation (a quarter voxel at 4 cm).
    if (Status s = WriteOutputs(options, merged, blocks, followed, 0.04); !s.ok()) {
      std::fprintf(stderr, "paintbrush-viewer: %s\n", s.ToString().c_str());
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace paintbrush

int main(int argc, char** argv) {
  using namespace paintbrush;
  CommandLine cli = MakeCommandLine();
  if (Status s = cli.Parse(argc, argv); !s.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: %s\n", s.message().c_str());
    return 2;
  }
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  Result<proto::ViewerOptions> options = LoadOptions(cli);
  if (!options.ok()) {
    std::fprintf(stderr, "paintbrush-viewer: %s\n", options.status().message().c_str());
    return 2;
  }
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(*options).c_str());
    return 0;
  }
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  return Run(*options);
}
