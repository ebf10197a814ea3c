// paintbrush-load: many simulated clients against one paintbrush-server on loopback. It starts the
// server, then in this one process a mapper replaying the street walk's precomputed frames,
// pose-only users walking near it and asking for views, and viewers reading the map blocks (each
// client its own DDS participant and ids), runs them for a fixed time, prints a progress line every
// few seconds on stderr and a JSON report on the last line of stdout. The clients do no work of
// their own (no stereo, frames encoded once), so what is measured is the server. With --attach
// (attach in the options) it runs only the clients, against a server already running, until
// stopped or killed, logging what was acknowledged (the soak test's client groups).
#include <signal.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <fstream>
#include <thread>

#include "common/cli.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/transport/remote_map_service.h"
#include "proto/server_options.pb.h"
#include "server/map_server.h"
#include "tests/bench/glasses_walk.h"
#include "tests/bench/percentile.h"
#include "tests/bench/suite.h"
#include "tests/integration/child_process.h"
#include "tests/load/load_clients.h"
#include "tests/load/load_report.h"

namespace paintbrush::load {
namespace {

using bench::Progress;

constexpr char kDefaultLoadOptionsText[] = R"pb(
  domain_id: 195
  server_config: ""
  mappers: 1
  pose_only_users: 8
  viewers: 2
  duration_s: 60
  progress_every_s: 5
  walk_frames: 300
  mapper_rate_hz: 15
  user_rate_hz: 30
  view_width: 320
  view_height: 240
  command_every_s: 1
  reply_timeout_s: 5
  connect_timeout_s: 30
  attach: false
  acked_log: ""
  label_every_s: 0
)pb";

int Fail(const std::string& message, int code) {
  std::fprintf(stderr, "paintbrush-load: %s\n", message.c_str());
  return code;
}

CommandLine DeclareOptions() {
  CommandLine cli("paintbrush-load",
                  "Starts paintbrush-server and runs simulated mappers, pose-only users and "
                  "viewers against it on loopback for a fixed time; progress on stderr, a JSON "
                  "report on the last line of stdout.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.LoadOptions)",
                ProjectRoot() + "/deploy/load.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides domain_id");
  cli.AddOption("users", "pose-only users, overrides pose_only_users");
  cli.AddOption("mappers", "mappers, overrides mappers");
  cli.AddOption("viewers", "viewers, overrides viewers");
  cli.AddOption("duration", "measured seconds, overrides duration_s");
  cli.AddOption("walk-frames", "frames of the walk the mapper replays, overrides walk_frames");
  cli.AddFlag("attach", "clients only, against a server already running (sets attach)");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  return cli;
}

Status ValidateLoadOptions(const proto::LoadOptions& o) {
  const auto bad = [](const std::string& field, const std::string& why) {
    return Status(StatusCode::kInvalidArgument, "load option " + field + " " + why);
  };
  if (o.domain_id() < 0 || o.domain_id() > 232) return bad("domain_id", "must be in 0..232");
  if (o.mappers() < 0 || o.pose_only_users() < 0 || o.viewers() < 0)
    return bad("mappers, pose_only_users and viewers", "must be >= 0");
  if (o.mappers() + o.pose_only_users() + o.viewers() > 56)
    return bad("mappers + pose_only_users + viewers", "must be at most 56 (DDS participants)");
  if (o.pose_only_users() > 0 && o.mappers() == 0 && !o.attach())
    return bad("mappers", "must be at least 1 when there are pose-only users (they walk near it)");
  if (!(o.duration_s() > 0)) return bad("duration_s", "must be > 0");
  if (!(o.progress_every_s() > 0)) return bad("progress_every_s", "must be > 0");
  if (o.walk_frames() < 2 || o.walk_frames() > bench::kGlassesWalkFrames)
    return bad("walk_frames", "must be in 2.." + std::to_string(bench::kGlassesWalkFrames));
  if (!(o.mapper_rate_hz() > 0) || !(o.user_rate_hz() > 0) || !(o.command_every_s() > 0))
    return bad("mapper_rate_hz, user_rate_hz and command_every_s", "must be > 0");
  if (o.view_width() < 16 || o.view_height() < 16 || o.view_width() > 1920 ||
      o.view_height() > 1080)
    return bad("view_width x view_height", "must be within 16x16..1920x1080");
  if (!(o.reply_timeout_s() > 0) || !(o.connect_timeout_s() > 0))
    return bad("reply_timeout_s and connect_timeout_s", "must be > 0");
  if (!(o.label_every_s() >= 0)) return bad("label_every_s", "must be >= 0");
  return Status::Ok();
}

// The built-in defaults, then the options file, then the command line; validated.
Result<proto::LoadOptions> LoadOptions(const CommandLine& cli) {
  proto::LoadOptions options;
  if (Status s = MergeOptionsText(kDefaultLoadOptionsText, "built-in load defaults", &options);
      !s.ok())
    return s;
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok()) return s;
  for (const Status& s : {
           cli.OverrideNumber(
               "domain", [&](double v) { options.set_domain_id(static_cast<int>(v)); }, true),
           cli.OverrideNumber(
               "users", [&](double v) { options.set_pose_only_users(static_cast<int>(v)); }, true),
           cli.OverrideNumber(
               "mappers", [&](double v) { options.set_mappers(static_cast<int>(v)); }, true),
           cli.OverrideNumber(
               "viewers", [&](double v) { options.set_viewers(static_cast<int>(v)); }, true),
           cli.OverrideNumber(
               "duration", [&](double v) { options.set_duration_s(v); }, true),
           cli.OverrideNumber(
               "walk-frames", [&](double v) { options.set_walk_frames(static_cast<int>(v)); },
               true),
       }) {
    if (!s.ok()) return s;
  }
  if (cli.Has("attach")) options.set_attach(true);
  if (Status s = ValidateLoadOptions(options); !s.ok()) return s;
  return options;
}

// The walk's frames, each encoded once as the glasses client would send it.
Result<std::unique_ptr<ReplayWalk>> PrepareWalk(const proto::LoadOptions& options,
                                                double* depth_sigma_per_m2) {
  Result<std::unique_ptr<bench::GlassesWalk>> walk =
      bench::GlassesWalk::Open(1, options.walk_frames());
  if (!walk.ok()) return walk.status();
  std::vector<proto::DepthFrame> frames;
  std::vector<Eigen::Isometry3d> poses;
  PinholeCamera camera;
  const FrameEncoding encoding;  // depth 16-bit PNG, colour JPEG: the client's defaults
  for (int i = 0; i < (*walk)->size(); ++i) {
    Result<bench::GlassesWalkFrame> frame = (*walk)->Frame(i);
    if (!frame.ok()) return frame.status();
    if (frame->lost) continue;  // the glasses send no frame without a pose
    camera = frame->frame.camera;
    frames.push_back(FrameToProto(frame->frame, encoding));
    poses.push_back(frame->frame.T_W_C);
  }
  if (frames.size() < 2) return Status(StatusCode::kInternal, "the walk has no tracked frames");
  *depth_sigma_per_m2 = (*walk)->depth_sigma_per_m2();
  Progress("paintbrush-load: %zu frames of %s encoded\n", frames.size(),
           (*walk)->describe().c_str());
  return std::make_unique<ReplayWalk>(std::move(frames), std::move(poses), camera,
                                      options.mapper_rate_hz());
}

// The server's options file for this run: its config, the map set up for the walk (the stereo's
// noise model, free-space carving, as the street benchmarks have it) on the load's domain.
Result<std::string> WriteServerConfig(const proto::LoadOptions& options,
                                      double depth_sigma_per_m2) {
  proto::ServerOptions server = server::DefaultServerOptions();
  const std::string config = options.server_config().empty()
                                 ? ProjectRoot() + "/deploy/server.pbtxt"
                                 : options.server_config();
  if (Status s = MergeOptionsFile(config, &server); !s.ok()) return s;
  server.mutable_transport()->set_domain_id(options.domain_id());
  server.mutable_map()->set_depth_sigma_per_m2(depth_sigma_per_m2);
  server.mutable_map()->set_carve_free_space(true);
  const std::string path = "/tmp/paintbrush_load_" + std::to_string(getpid()) + "_server.pbtxt";
  std::ofstream out(path);
  out << OptionsToText(server);
  if (!out) return Status(StatusCode::kInternal, "cannot write " + path);
  return path;
}

// The server process, started from this program's own folder.
Result<std::unique_ptr<testing::ChildProcess>> StartServer(const std::string& config_path) {
  char self[4096];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof(self) - 1);
  if (n <= 0) return Status(StatusCode::kInternal, "cannot find this program's folder");
  std::string dir(self, static_cast<size_t>(n));
  dir = dir.substr(0, dir.rfind('/'));
  auto server = std::make_unique<testing::ChildProcess>(
      std::vector<std::string>{dir + "/paintbrush-server", "--config", config_path},
      "/tmp/paintbrush_load_" + std::to_string(getpid()) + "_server.log");
  if (!server->started()) {
    return Status(StatusCode::kNotFound, "cannot start " + dir + "/paintbrush-server");
  }
  return server;
}

// Every client on its own thread; collects the first error of any.
class ClientThreads {
 public:
  void Start(const ClientContext& context, Status (*run)(const ClientContext&, int), int count) {
    for (int i = 0; i < count; ++i) {
      threads_.emplace_back([this, &context, run, i] {
        const Status s = run(context, i);
        if (!s.ok()) {
          std::lock_guard lock(mutex_);
          if (first_error_.ok()) first_error_ = s;
        }
      });
    }
  }
  void Join() {
    for (std::thread& t : threads_) t.join();
    threads_.clear();
  }
  Status first_error() {
    std::lock_guard lock(mutex_);
    return first_error_;
  }

 private:
  std::vector<std::thread> threads_;
  std::mutex mutex_;
  Status first_error_;  // guarded by mutex_
};

// Waits until `total` clients joined, one failed, or the time is up.
Status AwaitJoins(const std::atomic<int>& joined, int total, ClientThreads& threads,
                  double timeout_s) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(timeout_s));
  while (joined < total) {
    if (Status s = threads.first_error(); !s.ok()) return s;
    if (Clock::now() > deadline) {
      return Status(StatusCode::kTimeout, std::to_string(joined.load()) + " of " +
                                              std::to_string(total) + " clients joined in time");
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return Status::Ok();
}

// The measured run: clients joined, the tally open for duration_s with progress lines, then the
// report's figures.
Result<std::string> Measure(const proto::LoadOptions& options, const ReplayWalk& walk,
                            testing::ChildProcess& server) {
  proto::TransportOptions transport;
  transport.set_domain_id(options.domain_id());
  transport.set_partition(transport::kDefaultPartition);
  transport.set_max_payload_bytes(33554432);
  auto probe =
      RemoteMapService::Connect(transport, "load-probe", "probe", options.connect_timeout_s());
  if (!probe.ok()) return probe.status();
  LoadTally tally;
  std::atomic<bool> stop{false};
  std::atomic<int> joined{0};
  const ClientContext context{transport, "load-1", options, &walk,  Clock::now(),
                              &tally,    &stop,    &joined, nullptr};
  ClientThreads threads;
  threads.Start(context, &RunMapper, options.mappers());
  threads.Start(context, &RunViewer, options.viewers());
  threads.Start(context, &RunPoseUser, options.pose_only_users());
  const int total = options.mappers() + options.viewers() + options.pose_only_users();
  Status ready = AwaitJoins(joined, total, threads, options.connect_timeout_s());
  Result<std::string> report = ready;
  if (ready.ok()) {
    Progress("paintbrush-load: %d clients joined; measuring for %g s\n", total,
             options.duration_s());
    report = RunMeasured(options, tally, server.pid(), **probe);
  }
  stop = true;
  threads.Join();
  if (!report.ok()) return report;
  if (Status s = threads.first_error(); !s.ok()) return s;
  return report;
}

volatile std::sig_atomic_t g_stop_requested = 0;

void RequestStop(int) { g_stop_requested = 1; }

// Attached: the clients against a running server until duration_s passes or SIGINT/SIGTERM; the
// report is what they sent and what was acknowledged.
Result<std::string> RunAttached(const proto::LoadOptions& options, const ReplayWalk& walk) {
  proto::TransportOptions transport;
  transport.set_domain_id(options.domain_id());
  transport.set_partition(transport::kDefaultPartition);
  transport.set_max_payload_bytes(33554432);
  Result<std::unique_ptr<AckLog>> acked = AckLog::Open(options.acked_log());
  if (!acked.ok()) return acked.status();
  LoadTally tally;
  tally.Open();
  std::atomic<bool> stop{false};
  std::atomic<int> joined{0};
  const ClientContext context{transport, "load-1", options, &walk,       Clock::now(),
                              &tally,    &stop,    &joined, acked->get()};
  ClientThreads threads;
  threads.Start(context, &RunMapper, options.mappers());
  threads.Start(context, &RunViewer, options.viewers());
  threads.Start(context, &RunPoseUser, options.pose_only_users());
  const int total = options.mappers() + options.viewers() + options.pose_only_users();
  const Status ready = AwaitJoins(joined, total, threads, options.connect_timeout_s());
  if (ready.ok()) {
    Progress("paintbrush-load: %d clients joined; running for %g s\n", total, options.duration_s());
    const auto end = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                        std::chrono::duration<double>(options.duration_s()));
    while (Clock::now() < end && !g_stop_requested && threads.first_error().ok()) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  stop = true;
  threads.Join();
  if (!ready.ok()) return ready;
  if (Status s = threads.first_error(); !s.ok()) return s;
  const LoadTally::Totals totals = tally.Snapshot();
  return "{\"attached\": true, \"frames_fused\": " + std::to_string(totals.frames_fused) +
         ", \"commands_ok\": " + std::to_string(totals.commands_ok) +
         ", \"acknowledged\": " + std::to_string((*acked)->count()) + "}";
}

}  // namespace
}  // namespace paintbrush::load

int main(int argc, char** argv) {
  using namespace paintbrush;
  using namespace paintbrush::load;
  CommandLine cli = DeclareOptions();
  if (Status s = cli.Parse(argc, argv); !s.ok()) return Fail(s.message(), 2);
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  Result<proto::LoadOptions> options = LoadOptions(cli);
  if (!options.ok()) return Fail(options.status().message(), 2);
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(*options).c_str());
    return 0;
  }
  double depth_sigma_per_m2 = 0;
  Result<std::unique_ptr<ReplayWalk>> walk = PrepareWalk(*options, &depth_sigma_per_m2);
  if (!walk.ok()) return Fail("walk: " + walk.status().ToString(), 1);
  if (options->attach()) {
    std::signal(SIGINT, RequestStop);
    std::signal(SIGTERM, RequestStop);
    const Result<std::string> report = RunAttached(*options, **walk);
    if (!report.ok()) return Fail(report.status().ToString(), 1);
    std::printf("%s\n", report->c_str());
    return 0;
  }
  Result<std::string> config = WriteServerConfig(*options, depth_sigma_per_m2);
  if (!config.ok()) return Fail(config.status().ToString(), 1);
  Result<std::unique_ptr<testing::ChildProcess>> server = StartServer(*config);
  if (!server.ok()) return Fail(server.status().ToString(), 1);
  const Result<std::string> report = Measure(*options, **walk, **server);
  (*server)->Signal(SIGTERM);
  const std::optional<int> server_exit = (*server)->Wait(30);
  if (!report.ok()) return Fail(report.status().ToString(), 1);
  if (server_exit != 0) return Fail("the server did not stop cleanly (see its log)", 1);
  std::printf("%s\n", report->c_str());
  return 0;
}
