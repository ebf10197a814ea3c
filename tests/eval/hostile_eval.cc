// Eval suite "hostile": every attack class of paintbrush-hostile (tests/hostile/) against a real
// paintbrush-server process on loopback, each for CaseS() while a normal paintbrush-client
// process streams the room (320x240) at 15 Hz with a view per frame; first a baseline case
// without attack (after a first pass that fills the map). The attacker (paintbrush-hostile) runs
// at nice 10 (PAINTBRUSH_HOSTILE_ATTACKER_NICE; 0 to share the cores equally): it stands for
// another device, and on this one machine its own spinning (35 000 messages a second in
// rotating_ids) would otherwise take the normal client's processor time, which no server can
// defend. It still gets every cycle the others leave, and sends as fast as it can.
//  * cases, server_survived, hangs: attack cases run; after how many the server process was alive
//    and answered; how many left it alive but not answering a view request within 10 s.
//  * normal_client_p95_ms_baseline / _worst / _ratio_worst: the normal client's round-trip p95
//    alone, its worst during any attack, and their ratio (the machine is shared: both are measured
//    in the same run); p95_ms_<attack> per case.
//  * normal_client_frames_lost: its frames not acknowledged, over all attack cases;
//    normal_client_acked_percent_min: the smallest share acknowledged in any case.
//  * server_rss_baseline_mb (after the baseline case), server_rss_peak_mb (sampled every 100 ms),
//    rss_after_attacks_mb (kSettleS after the last attack) and rss_after_attacks_ratio;
//    map_grids_mb_baseline / _after: the map grids' share of it (ServerStats.memory_bytes) then.
//  * uncounted_refusals: refusals the attacker and the normal client received beyond those the
//    server's statistics counted over the case (0: every refusal counted).
//  * hostile_messages_sent, hostile_refusals: over all attacks.
//  * transport_frames_dropped: frames the server counted as dropped inside the transport (gaps in
//    a sender's numbering on the frames stream); frames_replaced: frames a newer one of the same
//    client replaced while they waited for a frame worker (answered, "frames.latest_wins").
//  * map_exclusive_hold_ms_max: the longest the map was held exclusively over the run, the largest
//    of fuse_hold_ms_max (one slice of a frame's fusion; big_frames sends frames at the 2 MPix
//    limit; fuse_ms_max is the whole frame's, slices and the views between them),
//    label_write_hold_ms_max (one slice of a label's writes) and semantic_write_hold_ms_max (the
//    semantic worker's label write, one slice; the run is in ALWAYS_ON, and two classes are
//    painted on the room before the baseline, which waits for the forest to stop growing, so that
//    the worker predicts throughout);
//    fuse_hold_ms_p95: the 95th percentile of a frame's longest hold (the tail is the holder's
//    threads preempted by the other processes on the same cores).
//  * fuzz_inputs, fuzz_crashes: from the last scripts/fuzz.sh run (build-fuzz/fuzz_summary.json),
//    null when there was none.
#include <signal.h>

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "common/options.h"
#include "common/transport/remote_map_service.h"
#include "tests/eval/eval_suites.h"
#include "tests/eval/fuzz_summary.h"
#include "tests/integration/child_process.h"
#include "tests/integration/room_script.h"

namespace paintbrush::bench {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;

constexpr int kDomain = 229;
constexpr double kCaseS = 20;  // PAINTBRUSH_HOSTILE_CASE_S
constexpr double kSettleS = 60;
constexpr int kAttackerNice = 10;  // PAINTBRUSH_HOSTILE_ATTACKER_NICE
const char* const kAttacks[] = {
    "zero_focal_view", "zero_focal_frame", "brush_bomb",      "class_flood", "png_bomb",
    "huge_view",       "rotating_ids",     "bad_class_names", "malformed",   "big_frames"};

std::string TempPath(const std::string& name) { return "/tmp/paintbrush_hostile_eval_" + name; }

// Seconds from environment variable `name`, or `fallback` when it is unset or not a number.
double EnvSeconds(const char* name, double fallback) {
  const char* text = std::getenv(name);
  if (text == nullptr) return fallback;
  char* end = nullptr;
  const double value = std::strtod(text, &end);
  return end != text && value >= 0 ? value : fallback;
}

// How long each case runs (the normal client's stream, the attack): at 15 Hz, 20 s gives a p95
// over about 300 round trips.
double CaseS() {
  static const double seconds = std::max(1.0, EnvSeconds("PAINTBRUSH_HOSTILE_CASE_S", kCaseS));
  return seconds;
}

// The sum of the counts in the object after "key": {...}.
double JsonCountsSum(const std::string& text, const std::string& key) {
  const size_t open = text.find("\"" + key + "\": {");
  if (open == std::string::npos) return 0;
  const size_t close = text.find('}', open);
  double sum = 0;
  for (size_t colon = text.find(':', open + key.size() + 3); colon < close;
       colon = text.find(':', colon + 1)) {
    sum += std::strtod(text.c_str() + colon + 1, nullptr);
  }
  return sum;
}

// The line of a log that starts with `prefix` (the last such).
std::string LineStarting(const std::string& log, const std::string& prefix) {
  std::istringstream in(log);
  std::string line, found;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) found = line;
  }
  return found;
}

double RssMb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (in >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      in >> kb;
      return kb / 1024.0;
    }
  }
  return 0;
}

// Samples the server's resident memory every 100 ms; the peak so far.
class RssSampler {
 public:
  explicit RssSampler(pid_t pid) : pid_(pid), thread_([this] { Loop(); }) {}
  ~RssSampler() {
    stop_ = true;
    thread_.join();
  }
  double peak_mb() const { return peak_mb_.load(); }

 private:
  void Loop() {
    while (!stop_) {
      const double mb = RssMb(pid_);
      if (mb > peak_mb_.load()) peak_mb_ = mb;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  const pid_t pid_;
  std::atomic<bool> stop_{false};
  std::atomic<double> peak_mb_{0};
  std::thread thread_;
};

// One attack case: the normal client's p95 and acknowledgements, what the attacker sent and had
// refused, what the server counted, and whether it survived.
struct CaseResult {
  double p95_ms = NAN, sent = 0, acked = 0, normal_errors = 0;
  double hostile_sent = 0, hostile_refused = 0;
  double server_counted = 0;  // refusals the server's statistics added during the case
  bool survived = false, hung = false;
};

double ErrorsCounted(RemoteMapService& probe) {
  Result<proto::ServerStats> stats = probe.GetStats();
  if (!stats.ok()) return NAN;
  double total = 0;
  for (const auto& [code, count] : stats->errors()) total += static_cast<double>(count);
  return total;
}

// A valid small view from the origin: answered (a view or a refusal) unless the server hangs.
bool Answers(RemoteMapService& probe) {
  proto::ViewRequest request;
  static uint64_t id = 1;
  request.set_request_id(id++);
  *request.mutable_intrinsics() = CameraToProto({64, 48, 50, 50, 31.5, 23.5});
  *request.mutable_t_w_c() = PoseToProto(Eigen::Isometry3d::Identity());
  probe.set_reply_timeout_s(10);
  const Result<proto::RaycastView> view = probe.RequestView(request);
  return view.ok() || (view.status().code() != StatusCode::kTimeout &&
                       view.status().code() != StatusCode::kUnavailable);
}

std::unique_ptr<ChildProcess> StartNormalClient(const std::string& name) {
  const std::string config = TempPath("normal.pbtxt");
  std::ofstream(config) << "source { kind: \"room\" width: 320 height: 240 focal_px: 262.5 }\n"
                           "rate_hz: 15\nview_every: 1\npipeline: \"direct\"\n"
                           "connect_timeout_s: 30\nclient_id: \"normal\"\n"
                           "session_id: \"normal-session\"\n";
  return std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-client"), "--config", config, "--domain",
                               std::to_string(kDomain), "--run-for", std::to_string(CaseS())},
      TempPath(name + ".client.log"));
}

// The normal client alone (attack empty) or with paintbrush-hostile running `attack`.
CaseResult RunCase(const std::string& attack, ChildProcess& server, RemoteMapService& probe) {
  const std::string name = attack.empty() ? "baseline" : attack;
  Progress("hostile: case %s\n", name.c_str());
  CaseResult result;
  const double counted_before = ErrorsCounted(probe);
  auto client = StartNormalClient(name);
  std::unique_ptr<ChildProcess> hostile;
  if (!attack.empty()) {
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    hostile = std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-hostile"), "--domain",
                                 std::to_string(kDomain), "--attack", attack, "--duration",
                                 std::to_string(CaseS()), "--client-id", "attacker-" + attack},
        TempPath(name + ".hostile.log"));
    const char* nice = std::getenv("PAINTBRUSH_HOSTILE_ATTACKER_NICE");
    if (setpriority(PRIO_PROCESS, static_cast<id_t>(hostile->pid()),
                    nice != nullptr ? std::atoi(nice) : kAttackerNice) != 0) {
      Progress("hostile: cannot set the attacker's nice value: %s\n", std::strerror(errno));
    }
  }
  client->Wait(CaseS() + 60);
  client->Stop();
  const std::string summary = LineStarting(client->Log(), "{\"client\"");
  result.p95_ms = JsonField(summary, "round_trip_ms_p95");
  result.sent = JsonField(summary, "frames_sent");
  result.acked = JsonField(summary, "frames_acked");
  result.normal_errors =
      JsonCountsSum(summary, "errors") + JsonCountsSum(summary, "command_errors");
  if (hostile) {
    hostile->Wait(CaseS() + 60);
    hostile->Stop();
    const std::string tally = LineStarting(hostile->Log(), "{\"attack\"");
    result.hostile_sent = JsonField(tally, "sent");
    result.hostile_refused = JsonField(tally, "refused");
  }
  result.survived = !server.Wait(0).has_value();
  result.hung = result.survived && !Answers(probe);
  result.survived = result.survived && !result.hung;
  result.server_counted = ErrorsCounted(probe) - counted_before;
  Progress(
      "hostile: %s: p95 %.1f ms, %g of %g frames acked, attacker sent %g, refused %g, "
      "server counted %g, server RSS %.0f MB\n",
      name.c_str(), result.p95_ms, result.acked, result.sent, result.hostile_sent,
      result.hostile_refused, result.server_counted, RssMb(server.pid()));
  return result;
}

// The attacks to run: all of kAttacks, or those named in PAINTBRUSH_HOSTILE_ATTACKS
// ("big_frames,rotating_ids"), to look at a few on demand.
std::vector<std::string> AttacksToRun() {
  const char* chosen = std::getenv("PAINTBRUSH_HOSTILE_ATTACKS");
  std::vector<std::string> attacks;
  for (const char* attack : kAttacks) {
    if (chosen == nullptr ||
        ("," + std::string(chosen) + ",").find(std::string(",") + attack + ",") !=
            std::string::npos) {
      attacks.emplace_back(attack);
    }
  }
  return attacks;
}

// A stage of the server's statistics, or nullptr when it never ran.
const proto::StageTiming* StageOf(const proto::ServerStats& stats, const std::string& stage) {
  for (const proto::StageTiming& t : stats.timings()) {
    if (t.stage() == stage) return &t;
  }
  return nullptr;
}

// The longest and the 95th-percentile time of a stage, or NaN when it never ran.
double StageMaxMs(const proto::ServerStats& stats, const std::string& stage) {
  const proto::StageTiming* t = StageOf(stats, stage);
  return t != nullptr ? t->max_ms() : NAN;
}
double StageP95Ms(const proto::ServerStats& stats, const std::string& stage) {
  const proto::StageTiming* t = StageOf(stats, stage);
  return t != nullptr ? t->p95_ms() : NAN;
}

// The map grids' memory (ServerStats.memory_bytes), MB; NaN without statistics.
double GridsMb(RemoteMapService& probe) {
  Result<proto::ServerStats> stats = probe.GetStats();
  return stats.ok() ? static_cast<double>(stats->memory_bytes()) / (1024.0 * 1024.0) : NAN;
}

// A count of a statistics map (0 when absent).
double MapCount(const google::protobuf::Map<std::string, uint64_t>& counts,
                const std::string& key) {
  auto it = counts.find(key);
  return it == counts.end() ? 0.0 : static_cast<double>(it->second);
}

// The server's command line. PAINTBRUSH_HOSTILE_SERVER_NICE runs it at that nice value (its
// `nice` option), as a server whose cores the clients do not share would be served;
// PAINTBRUSH_HOSTILE_SERVER_OPTIONS adds server options in proto text, to compare settings
// ("admission { views_wait_for_frame_pixels: 2097152 }").
std::vector<std::string> ServerCommand() {
  std::vector<std::string> command = {BinaryPath("paintbrush-server"), "--domain",
                                      std::to_string(kDomain)};
  const char* nice = std::getenv("PAINTBRUSH_HOSTILE_SERVER_NICE");
  const char* options = std::getenv("PAINTBRUSH_HOSTILE_SERVER_OPTIONS");
  if (nice != nullptr || options != nullptr) {
    const std::string config = TempPath("server.pbtxt");
    std::ofstream out(config);
    if (nice != nullptr) out << "nice: " << std::atoi(nice) << "\n";
    if (options != nullptr) out << options << "\n";
    command.insert(command.end(), {"--config", config});
  }
  return command;
}

// Two classes painted on the room the normal client streams (its source's room: seed 1, the
// same camera), each a stroke along an image row of one of its frames: the forest trains on
// them, so that in ALWAYS_ON the semantic worker predicts and writes labels through every case.
Status PaintTheRoom(RemoteMapService& probe) {
  const client::sim::RoomSequence room(client::sim::RoomCamera(320, 240, 262.5), 1);
  Result<RgbdFrame> frame = room.Frame(30);
  if (!frame.ok()) return frame.status();
  constexpr int kRows[] = {200, 110};
  for (uint64_t id = 1; id <= 2; ++id) {
    const proto::Command stroke = testing::StrokeAlongRow(*frame, id, kRows[id - 1], 20, 300);
    if (Status s = probe.SendCommand(stroke); !s.ok()) return s;
    proto::Command label;
    label.mutable_label()->set_stroke_id(id);
    label.mutable_label()->set_class_name("painted" + std::to_string(id));
    if (Status s = probe.SendCommand(label); !s.ok()) return s;
  }
  return Status::Ok();
}

// Waits (up to a minute) until the forest stops growing: training after the painting competes
// for the cores, and a baseline taken while it still runs would flatter, or blur, every ratio.
// Returns the seconds it took.
double WaitForTrainingToSettle(RemoteMapService& probe) {
  const auto start = std::chrono::steady_clock::now();
  uint64_t last = ~uint64_t{0};
  auto unchanged_since = start;
  while (std::chrono::steady_clock::now() - start < std::chrono::seconds(60)) {
    Result<proto::ServerStats> stats = probe.GetStats();
    const auto now = std::chrono::steady_clock::now();
    if (stats.ok() && stats->forest_updates() != last) {
      last = stats->forest_updates();
      unchanged_since = now;
    } else if (stats.ok() && stats->forest_updates() > 0 &&
               now - unchanged_since >= std::chrono::seconds(3)) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(250));
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Result<Metrics> RunHostile(const SuiteOptions&) {
  ChildProcess server(ServerCommand(), TempPath("server.log"));
  if (!server.started()) return Status(StatusCode::kNotFound, "cannot start paintbrush-server");
  proto::TransportOptions transport;
  transport.set_domain_id(kDomain);
  auto probe = RemoteMapService::Connect(transport, "eval-probe", "probe", 30.0);
  if (!probe.ok()) return probe.status();
  RssSampler rss(server.pid());
  proto::Command always_on;
  always_on.mutable_mode()->set_mode(proto::ALWAYS_ON);
  if (Status s = (*probe)->SendCommand(always_on); !s.ok()) return s;

  // The first pass of the room fills the empty map (and makes the server's first allocations): it
  // may be slower than later ones, and a baseline taken then would flatter every ratio. The
  // baseline is the second pass, on the map as the attack cases find it.
  (void)RunCase("", server, **probe);
  if (Status s = PaintTheRoom(**probe); !s.ok()) return s;
  Progress("hostile: the forest trained on the painted room for %.1f s\n",
           WaitForTrainingToSettle(**probe));
  const CaseResult baseline = RunCase("", server, **probe);
  if (!(baseline.p95_ms > 0)) return Status(StatusCode::kInternal, "the baseline client failed");
  const double rss_baseline = RssMb(server.pid());
  const double grids_baseline = GridsMb(**probe);
  std::vector<CaseResult> cases;
  std::vector<std::pair<std::string, double>> per_case;
  const std::vector<std::string> attacks = AttacksToRun();
  for (const std::string& attack : attacks) {
    cases.push_back(RunCase(attack, server, **probe));
    per_case.emplace_back("p95_ms_" + attack, cases.back().p95_ms);
    if (server.Wait(0).has_value()) break;  // crashed: the rest cannot run
  }
  const double settle_s = EnvSeconds("PAINTBRUSH_HOSTILE_SETTLE_S", kSettleS);
  Progress("hostile: %g s for the server's memory to settle\n", settle_s);
  std::this_thread::sleep_for(std::chrono::duration<double>(settle_s));
  const double rss_after = RssMb(server.pid());
  const double grids_after = GridsMb(**probe);

  double survived = 0, hangs = 0, worst = 0, lost = 0, acked_min = 100, sent = 0, refused = 0;
  double uncounted = 0;
  for (const CaseResult& c : cases) {
    survived += c.survived;
    hangs += c.hung;
    worst = std::max(worst, std::isfinite(c.p95_ms) ? c.p95_ms : INFINITY);
    lost += c.sent - c.acked;
    acked_min = std::min(acked_min, c.sent > 0 ? 100.0 * c.acked / c.sent : 0.0);
    sent += c.hostile_sent;
    refused += c.hostile_refused;
    uncounted += std::max(0.0, c.hostile_refused + c.normal_errors - c.server_counted);
  }
  const auto [fuzz_inputs, fuzz_crashes] = LastFuzzRun();
  Result<proto::ServerStats> stats = (*probe)->GetStats();
  if (!stats.ok()) return stats.status();
  const double fuse_max = StageMaxMs(*stats, "fuse");
  const double fuse_hold_max = StageMaxMs(*stats, "hold_fuse");
  const double label_max = StageMaxMs(*stats, "hold_label_write");
  const double semantic_max = StageMaxMs(*stats, "hold_semantic_write");
  double hold_max = 0;
  for (const double ms : {fuse_hold_max, label_max, semantic_max}) {
    if (std::isfinite(ms)) hold_max = std::max(hold_max, ms);
  }
  server.Signal(SIGTERM);
  server.Wait(20);
  Metrics metrics = {
      {"cases", static_cast<double>(attacks.size())},
      {"server_survived", survived},
      {"hangs", hangs},
      {"normal_client_p95_ms_baseline", baseline.p95_ms},
      {"normal_client_p95_ms_worst", worst},
      {"normal_client_p95_ratio_worst", worst / baseline.p95_ms},
      {"normal_client_frames_lost", lost},
      {"normal_client_acked_percent_min", acked_min},
      {"server_rss_baseline_mb", rss_baseline},
      {"server_rss_peak_mb", rss.peak_mb()},
      {"rss_after_attacks_mb", rss_after},
      {"rss_after_attacks_ratio", rss_after / rss_baseline},
      {"map_grids_mb_baseline", grids_baseline},
      {"map_grids_mb_after", grids_after},
      {"uncounted_refusals", uncounted},
      {"hostile_messages_sent", sent},
      {"hostile_refusals", refused},
      {"transport_frames_dropped", MapCount(stats->transport_dropped(), "DEPTH_FRAME")},
      {"frames_replaced", MapCount(stats->refusals(), "frames.latest_wins")},
      {"map_exclusive_hold_ms_max", hold_max},
      {"fuse_ms_max", fuse_max},
      {"fuse_hold_ms_max", fuse_hold_max},
      {"fuse_hold_ms_p95", StageP95Ms(*stats, "hold_fuse")},
      {"label_write_hold_ms_max", label_max},
      {"semantic_write_hold_ms_max", semantic_max},
      {"fuzz_inputs", fuzz_inputs},
      {"fuzz_crashes", fuzz_crashes}};
  metrics.insert(metrics.end(), per_case.begin(), per_case.end());
  return metrics;
}

}  // namespace

Suite HostileEvalSuite() {
  return {"hostile",
          "every attack class against a real server on loopback while a normal client streams",
          {},
          RunHostile};
}

}  // namespace paintbrush::bench
