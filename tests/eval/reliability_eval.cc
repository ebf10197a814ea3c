// Eval suite "reliability": the map folder (--map, docs/persistence.md) under crashes and damage.
// A list of cases, each returning its metrics, so that more join as rows.
//  * kill_restarts, acked_lost: a real paintbrush-server on loopback killed with SIGKILL at random
//    points while this process streams room frames (160x120) and sends strokes, labels and mode
//    commands, then restarted on the same folder; acked_lost counts acknowledged frames, strokes
//    and classes missing after a restart (must be 0); kill_epoch_kept: restarts whose map epoch
//    stayed the folder's.
//  * restart_s: the 600-frame (40 s) street walk of the glasses (the demo's street; 640x480,
//    stereo depth, VO pose) fused at 15 Hz with a snapshot every 5 s, then the server dropped
//    without a last snapshot (what a crash leaves: the snapshot and the journal after it);
//    restart_s is the time to construct a server on the folder (snapshot load + journal replay),
//    restart_replayed the records it replayed, restart_map_equal 1 when its grids equal the dropped
//    server's bit for bit; snapshot_stall_ms_max: the longest the snapshots held the map lock for
//    one slice during the walk (what fusion waited at most), snapshots_written.
//  * corrupt_cases_survived of corrupt_cases: a torn journal tail, a flipped journal byte, a
//    damaged snapshot file and a damaged page file; a case survives when the server starts,
//    names what it dropped, and fuses a frame afterwards.
//  * impersonation_accepted, unauthorised_accepted (and their attempts): the attacks of
//    tests/eval/impersonation_eval.h against a real server (without and with DDS Security).
//  * soak_rss_growth_percent: the soak of tests/integration/soak_run.h (a mapper, four pose-only
//    users and a viewer, killed and restarted every cycle) for soak_s seconds: 150 s in cycles of
//    30 s by default, PAINTBRUSH_SOAK_S=600 for the 10 minutes in cycles of 60 s. The
//    growth of the server's RSS from the cycle at 2 cycles in to the last (half a cycle after a
//    restart each); soak_thread_growth and soak_fd_growth likewise; soak_labels_lost counts
//    acknowledged labels' classes missing from the state the clean stop saved, soak_commands_lost
//    how many more commands the clients were told OK than the server counts applied (0 when
//    none is missing); soak_server_survived 1 when the server ran through and stopped cleanly.
//  * fuzz_inputs, fuzz_crashes: from the last scripts/fuzz.sh run (build-fuzz/fuzz_summary.json),
//    null without one.
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <set>
#include <string>
#include <thread>

#include "common/frame_codec.h"
#include "common/options.h"
#include "common/transport/remote_map_service.h"
#include "server/map_server.h"
#include "server/persist/journal.h"
#include "server/persist/snapshot_store.h"
#include "tests/bench/glasses_walk.h"
#include "tests/eval/eval_suites.h"
#include "tests/eval/fuzz_summary.h"
#include "tests/eval/impersonation_eval.h"
#include "tests/integration/child_process.h"
#include "tests/integration/room_script.h"
#include "tests/integration/soak_run.h"

namespace paintbrush::bench {
namespace {

namespace fs = std::filesystem;
using testing::BinaryPath;
using testing::ChildProcess;

constexpr int kDomain = 181;
constexpr int kImpersonationDomain = 182;
constexpr int kSoakDomain = 216;
constexpr int kKillRestarts = 20;
constexpr int kWalkFrames = 600;  // the demo's street walk
constexpr double kWalkRateHz = 15;

std::string TempPath(const std::string& name) { return "/tmp/paintbrush_reliability_eval_" + name; }

using testing::ScriptRoomFrame;
using testing::ScriptRoomLabel;
using testing::ScriptRoomStroke;

std::string RoomServerConfig(const std::string& map_dir) {
  return "map { voxel_size_m: 0.05 num_threads: 2 max_resident_mib: 2048 }\n"
         "max_frames_per_s_per_client: 0\nmesh { enabled: false }\n"
         "persist { map_dir: \"" +
         map_dir + "\" snapshot_period_s: 0.5 journal_sync_ms: 20 }\n";
}

// What a client holds acknowledged, and whether a server's figures hold it all.
struct Acknowledged {
  int frames = 0;
  uint64_t strokes = 0;
  std::set<std::string> classes;

  int MissingIn(const proto::ServerStats& stats) const {
    int missing = 0;
    if (stats.frames_fused() < static_cast<uint64_t>(frames)) ++missing;
    if (stats.strokes_received() < strokes) ++missing;
    std::set<std::string> held;
    for (const proto::ClassInfo& c : stats.classes()) held.insert(c.name());
    for (const std::string& name : classes) missing += held.count(name) == 0;
    return missing;
  }
};

// The kill loop against real processes.
Result<Metrics> KillCase() {
  const std::string dir = TempPath("kill_map");
  fs::remove_all(dir);
  const std::string config = TempPath("kill_server.pbtxt");
  std::ofstream(config) << RoomServerConfig(dir);
  const auto start = [&] {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-server"), "--config", config, "--domain",
                                 std::to_string(kDomain), "--run-for", "300"},
        TempPath("kill_server.log"));
  };
  Acknowledged acked;
  std::mt19937 rng(26);
  int lost = 0, epoch_kept = 0, frame = 0;
  uint64_t epoch = 0;
  for (int kill = 0; kill <= kKillRestarts; ++kill) {
    auto server = start();
    proto::TransportOptions transport;
    transport.set_domain_id(kDomain);
    auto service = RemoteMapService::Connect(transport, "session-kill", "mapper", 20);
    if (!service.ok()) return service.status();
    (*service)->set_reply_timeout_s(3);
    Result<proto::ServerStats> stats = (*service)->GetStats();
    if (!stats.ok()) return stats.status();
    if (kill > 0) {
      lost += acked.MissingIn(*stats);
      epoch_kept += stats->map_epoch() == epoch;
      acked.frames = std::max<int>(acked.frames, static_cast<int>(stats->frames_fused()));
      frame = acked.frames;
    }
    epoch = stats->map_epoch();
    if (kill == kKillRestarts) break;
    const int delay_ms = std::uniform_int_distribution<int>(50, 600)(rng);
    std::thread killer([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      server->Signal(SIGKILL);
    });
    for (bool alive = true; alive; ++frame) {
      alive = (*service)->SubmitFrame(ScriptRoomFrame(frame)).status.ok();
      if (alive) acked.frames = frame + 1;
      if (alive && frame % 8 == 4) {
        const uint64_t id = static_cast<uint64_t>(frame / 8 + 1);
        alive = (*service)
                    ->SendCommand(ScriptRoomStroke(id, frame, 30 + 10 * static_cast<int>(id % 8)))
                    .ok();
        if (alive) ++acked.strokes;
        alive = alive && (*service)->SendCommand(ScriptRoomLabel(id)).ok();
        if (alive) acked.classes.insert("class" + std::to_string(id % 3));
      }
    }
    killer.join();
    server->Wait(10);
    Progress("reliability: kill %d after %d ms, %d frames acknowledged\n", kill + 1, delay_ms,
             acked.frames);
  }
  return Metrics{
      {"kill_restarts", kKillRestarts}, {"acked_lost", lost}, {"kill_epoch_kept", epoch_kept}};
}

// The street walk, then a restart without a last snapshot.
Result<Metrics> StreetRestartCase() {
  Result<std::unique_ptr<GlassesWalk>> walk = GlassesWalk::Open(1, kWalkFrames);
  if (!walk.ok()) return walk.status();
  const std::string dir = TempPath("street_map");
  fs::remove_all(dir);
  proto::ServerOptions options = server::DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  options.mutable_map()->set_depth_sigma_per_m2((*walk)->depth_sigma_per_m2());
  options.mutable_map()->set_carve_free_space(true);
  options.mutable_mesh()->set_enabled(false);
  options.mutable_persist()->set_map_dir(dir);
  options.mutable_persist()->set_snapshot_period_s(5);
  std::pair<uint64_t, uint64_t> before;
  proto::ServerStats stats_before;
  {
    server::MapServer server(options);
    const server::ClientKey who{"street", "helper"};
    auto next = std::chrono::steady_clock::now();
    for (int i = 0; i < (*walk)->size(); ++i) {
      Result<GlassesWalkFrame> frame = (*walk)->Frame(i);
      if (!frame.ok()) return frame.status();
      next += std::chrono::microseconds(static_cast<int64_t>(1e6 / kWalkRateHz));
      std::this_thread::sleep_until(next);
      if (frame->lost) continue;
      const FrameReply reply = server.SubmitFrame(who, FrameToProto(frame->frame, FrameEncoding{}));
      if (!reply.status.ok()) return reply.status;
    }
    before = server.MapChecksums();
    stats_before = server.Stats();
  }
  const auto t0 = std::chrono::steady_clock::now();
  server::MapServer restored(options);
  const double restart_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const proto::ServerStats after = restored.Stats();
  return Metrics{{"restart_s", restart_s},
                 {"restart_replayed", static_cast<double>(after.journal_replayed())},
                 {"restart_map_equal", restored.MapChecksums() == before ? 1.0 : 0.0},
                 {"restart_frames_lost", static_cast<double>(stats_before.frames_fused()) -
                                             static_cast<double>(after.frames_fused())},
                 {"snapshot_stall_ms_max", stats_before.snapshot_stall_ms_max()},
                 {"snapshots_written", static_cast<double>(stats_before.snapshots_written())}};
}

// One damage case: a short room session, the damage, a restart that must note and serve.
// With `paging`, small voxels, a short range and a tiny memory cap put blocks in page files.
bool SurvivesDamage(const std::string& name, const std::function<void(const std::string&)>& damage,
                    const std::string& note, bool paging = false) {
  const std::string dir = TempPath("corrupt_" + name);
  fs::remove_all(dir);
  proto::ServerOptions options = server::DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  options.mutable_map()->set_voxel_size_m(paging ? 0.02 : 0.05);
  options.mutable_map()->set_max_depth_m(paging ? 3.0 : 20);
  options.mutable_map()->set_max_resident_mib(paging ? 0.05 : 2048);
  options.mutable_map()->set_page_dir(dir + "/pages");
  options.mutable_persist()->set_map_dir(dir);
  options.mutable_persist()->set_snapshot_period_s(0);
  const server::ClientKey who{"s", "c"};
  {
    server::MapServer server(options);
    for (int i = 0; i < 12; ++i) {
      if (!server.SubmitFrame(who, ScriptRoomFrame(i)).status.ok()) return false;
      if (i == 5 && !server.SaveSnapshot().ok()) return false;
    }
    server.ApplyCommand(who, ScriptRoomStroke(1, 6, 60));
    if (name == "page_file") {
      damage(dir);
      if (!server.SaveSnapshot().ok()) return false;
    }
  }
  if (name != "page_file") damage(dir);
  server::MapServer restored(options);
  bool noted = false;
  for (const std::string& line : restored.persist_notes())
    noted |= line.find(note) != std::string::npos;
  const bool serves = restored.SubmitFrame(who, ScriptRoomFrame(12)).status.ok();
  Progress("reliability: %s: %s, %s\n", name.c_str(), noted ? "noted" : "NOT noted",
           serves ? "serves" : "does NOT serve");
  return noted && serves;
}

void FlipByte(const std::string& path, uint64_t offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(static_cast<std::streamoff>(offset));
  char c = 0;
  f.read(&c, 1);
  c = static_cast<char>(c ^ 0x5a);
  f.seekp(static_cast<std::streamoff>(offset));
  f.write(&c, 1);
}

std::string LastJournal(const std::string& dir) {
  return persist::JournalPath(dir, persist::ListJournals(dir).back());
}

Result<Metrics> CorruptCases() {
  int survived = 0, cases = 0;
  const auto count = [&](bool ok) {
    ++cases;
    survived += ok;
  };
  count(SurvivesDamage(
      "journal_torn",
      [](const std::string& dir) {
        const std::string j = LastJournal(dir);
        fs::resize_file(j, fs::file_size(j) - 7);
      },
      "torn record"));
  count(SurvivesDamage(
      "journal_flip",
      [](const std::string& dir) {
        const std::string j = LastJournal(dir);
        FlipByte(j, fs::file_size(j) / 2);
      },
      "checksum does not match"));
  count(SurvivesDamage(
      "snapshot_file",
      [](const std::string& dir) {
        const std::string snapshot =
            persist::SnapshotPath(dir, persist::ListSnapshots(dir).front());
        std::error_code error;
        for (const fs::directory_entry& e : fs::directory_iterator(snapshot, error)) {
          if (e.path().extension() == ".vdb") return FlipByte(e.path().string(), 200);
        }
      },
      "does not match its checksum"));
  count(SurvivesDamage(
      "page_file",
      [](const std::string& dir) {
        std::error_code error;
        for (const fs::directory_entry& e : fs::directory_iterator(dir + "/pages", error)) {
          if (e.path().extension() != ".vdb") continue;
          // Bytes across the file: one alone may land in a header field no check covers.
          for (int k = 1; k < 8; ++k) FlipByte(e.path().string(), fs::file_size(e.path()) * k / 8);
          return;
        }
        Progress("reliability: page_file: no page file was written\n");
      },
      "corrupt", true));
  return Metrics{{"corrupt_cases", cases}, {"corrupt_cases_survived", survived}};
}

// The soak, as long as PAINTBRUSH_SOAK_S says (150 s by default).
Result<Metrics> SoakCase() {
  testing::SoakOptions options;
  options.domain = kSoakDomain;
  const char* env = std::getenv("PAINTBRUSH_SOAK_S");
  options.duration_s = env != nullptr ? std::max(60.0, std::atof(env)) : 150.0;
  options.cycle_s = options.duration_s >= 300 ? 60 : options.duration_s / 5;
  options.dir = TempPath("soak");
  fs::remove_all(options.dir);
  fs::create_directories(options.dir);
  Result<testing::SoakOutcome> run = testing::RunSoak(options);
  if (!run.ok()) return run.status();
  std::fprintf(stderr, "%s\n", testing::SoakFigures(*run).c_str());
  std::set<std::string> saved;
  for (const proto::PersistedClass& c : run->final_state.classes()) saved.insert(c.name());
  double labels_lost = 0;
  for (const std::string& name : run->labels_acked) labels_lost += saved.count(name) ? 0 : 1;
  const double applied = static_cast<double>(run->final_state.commands_applied());
  return Metrics{
      {"soak_s", options.duration_s},
      {"soak_rss_growth_percent", run->rss_growth_percent()},
      {"soak_thread_growth", static_cast<double>(run->end.threads - run->base.threads)},
      {"soak_fd_growth", static_cast<double>(run->end.fds - run->base.fds)},
      {"soak_client_restarts", static_cast<double>(run->client_restarts)},
      {"soak_commands_acked", static_cast<double>(run->commands_acked)},
      {"soak_labels_acked", static_cast<double>(run->labels_acked.size())},
      {"soak_labels_lost", labels_lost},
      {"soak_commands_lost", std::max(0.0, static_cast<double>(run->commands_acked) - applied)},
      {"soak_server_survived", run->server_survived ? 1.0 : 0.0}};
}

// The cases, in the order they report; each returns its own metrics.
const std::vector<std::function<Result<Metrics>()>>& Cases() {
  static const std::vector<std::function<Result<Metrics>()>> cases = {
      KillCase, StreetRestartCase, CorruptCases,
      [] { return RunImpersonationAttacks(kImpersonationDomain); }, SoakCase};
  return cases;
}

Result<Metrics> RunReliability(const SuiteOptions&) {
  Metrics all;
  for (const auto& run : Cases()) {
    Result<Metrics> metrics = run();
    if (!metrics.ok()) return metrics.status();
    all.insert(all.end(), metrics->begin(), metrics->end());
  }
  const auto [fuzz_inputs, fuzz_crashes] = LastFuzzRun();
  all.emplace_back("fuzz_inputs", fuzz_inputs);
  all.emplace_back("fuzz_crashes", fuzz_crashes);
  return all;
}

}  // namespace

Suite ReliabilityEvalSuite() {
  return {"reliability",
          "the map folder under SIGKILL, restart after the street walk, damaged files, the soak",
          {},
          RunReliability};
}

}  // namespace paintbrush::bench
