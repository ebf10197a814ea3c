// The soak of issue "durability" (tests/integration/soak_test.cc, and the reliability eval's
// soak_rss_growth_percent): one paintbrush-server with a map folder on loopback DDS and, as
// separate processes, a mapper and four pose-only users (paintbrush-load --attach, one process
// per group) and a paintbrush-viewer, all killed with SIGKILL and restarted every cycle. The
// server's RSS, threads and open files are sampled from /proc every few seconds; at the end the
// clients stop, the server stops cleanly (its last snapshot) and the saved state is read back, so
// what the clients were told OK can be looked for in it.
#pragma once

#include <sys/types.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include "common/status.h"
#include "common/transport/remote_map_service.h"
#include "proto/persist.pb.h"
#include "server/persist/snapshot_store.h"
#include "tests/integration/child_process.h"

namespace paintbrush::testing {

struct SoakOptions {
  int domain = 215;
  double duration_s = 600;    // the whole run, clients included
  double cycle_s = 60;        // clients killed and restarted this often
  double sample_every_s = 1;  // /proc of the server read this often
  // The mapper replays this many frames of the street walk there and back: a short stretch, so
  // that its map is whole well before minute 2 (a longer walk on a busy machine is still adding
  // leaves at the end, growth that is the map's and no leak).
  int walk_frames = 20;
  double user_rate_hz = 10;  // each pose-only user's view requests
  // The mapper's labels, each with a new class: its training examples are state the server keeps
  // (a few MB over the run at this rate), so labels come seldom enough not to pass for a leak.
  double label_every_s = 30;
  std::string dir;  // work folder: the map, logs, option files (must exist)
};

// One reading of the server's /proc entry.
struct ProcSample {
  double t_s = 0;
  int64_t rss_kb = 0;
  int threads = 0;
  int fds = 0;
  int64_t grid_kb = -1;  // the grids' memory as the server's statistics say; -1: no answer
  uint64_t frames_fused = 0;
};

struct SoakOutcome {
  std::vector<ProcSample> samples;  // every sample, in order
  // The cycles from 2 cycles on (minutes 2 and 3 with the default) and the last ones, each
  // window as the median of its samples (RSS, threads, fds each their own median). One sample
  // swings by up to ±10 % with the frames, views and snapshot blocks in flight, and one cycle's
  // median of 12 samples five seconds apart moved by several per cent; so a run of 6 cycles or
  // more compares two cycles with two, sampled every second (a shorter run, one with one).
  ProcSample base, end;
  int cycles = 0, client_restarts = 0;
  int client_exits = 0;                // groups that exited by themselves (started again at once)
  bool server_survived = false;        // alive through the run, then a clean exit (status 0)
  std::set<std::string> labels_acked;  // classes of acknowledged labels
  int64_t commands_acked = 0;          // lines of the acknowledgement logs
  proto::ServerState final_state;      // state.pb of the snapshot the clean stop wrote

  double rss_growth_percent() const {
    return base.rss_kb > 0 ? 100.0 * static_cast<double>(end.rss_kb - base.rss_kb) /
                                 static_cast<double>(base.rss_kb)
                           : 0.0;
  }
};

// The server's RSS (kB) and threads from /proc/PID/status, its open files from /proc/PID/fd.
inline ProcSample ReadProc(pid_t pid, double t_s) {
  ProcSample s;
  s.t_s = t_s;
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(status, line);) {
    std::istringstream fields(line);
    std::string key;
    fields >> key;
    if (key == "VmRSS:") fields >> s.rss_kb;
    if (key == "Threads:") fields >> s.threads;
  }
  std::error_code error;
  for (auto it = std::filesystem::directory_iterator("/proc/" + std::to_string(pid) + "/fd", error);
       !error && it != std::filesystem::directory_iterator(); it.increment(error)) {
    ++s.fds;
  }
  return s;
}

inline std::string WriteSoakFile(const std::string& path, const std::string& text) {
  std::ofstream(path) << text;
  return path;
}

// The client groups: option files for paintbrush-load, and how each group is started.
class SoakClients {
 public:
  explicit SoakClients(const SoakOptions& o) : o_(o) {
    const std::string common = "domain_id: " + std::to_string(o.domain) +
                               "\nduration_s: " + std::to_string(o.duration_s + 600) +
                               "\nwalk_frames: " + std::to_string(o.walk_frames) +
                               "\nuser_rate_hz: " + std::to_string(o.user_rate_hz) +
                               "\nconnect_timeout_s: 60\nattach: true\n";
    mapper_config_ = WriteSoakFile(o.dir + "/mapper.pbtxt",
                                   common + "mappers: 1\npose_only_users: 0\nviewers: 0\n" +
                                       "label_every_s: " + std::to_string(o.label_every_s) +
                                       "\nacked_log: \"" + o.dir + "/mapper.acked\"\n");
    users_config_ = WriteSoakFile(o.dir + "/users.pbtxt",
                                  common + "mappers: 0\npose_only_users: 4\nviewers: 0\n" +
                                      "acked_log: \"" + o.dir + "/users.acked\"\n");
  }

  void Start() {
    const std::string n = std::to_string(starts_++);
    mapper_ = StartMapper(n);
    users_ = StartUsers(n);
    viewer_ = StartViewer(n);
  }

  // A group that exited by itself (a join that timed out on a busy server, say) is started again
  // and counted: the run keeps its load.
  void RestartExited() {
    const std::string n = std::to_string(starts_) + "." + std::to_string(exits_);
    const auto exited = [&](const std::unique_ptr<ChildProcess>& c) {
      const bool gone = c && c->Wait(0).has_value();
      exits_ += gone ? 1 : 0;
      return gone;
    };
    if (exited(mapper_)) mapper_ = StartMapper(n);
    if (exited(users_)) users_ = StartUsers(n);
    if (exited(viewer_)) viewer_ = StartViewer(n);
  }

  // SIGKILL to every group, and the exits reaped.
  void Kill() {
    for (ChildProcess* c : {mapper_.get(), users_.get(), viewer_.get()}) {
      if (c == nullptr) continue;
      c->Signal(SIGKILL);
      c->Wait(10);
    }
  }

  // SIGTERM: the clients flush their commands and leave.
  void Stop() {
    for (ChildProcess* c : {mapper_.get(), users_.get(), viewer_.get()}) {
      if (c != nullptr) c->Signal(SIGTERM);
    }
    for (ChildProcess* c : {mapper_.get(), users_.get(), viewer_.get()}) {
      if (c != nullptr && !c->Wait(30)) c->Signal(SIGKILL);
    }
  }

  int starts() const { return starts_; }
  int exits() const { return exits_; }

 private:
  std::unique_ptr<ChildProcess> StartMapper(const std::string& n) const {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-load"), "--config", mapper_config_},
        o_.dir + "/mapper." + n + ".log");
  }
  std::unique_ptr<ChildProcess> StartUsers(const std::string& n) const {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-load"), "--config", users_config_},
        o_.dir + "/users." + n + ".log");
  }
  std::unique_ptr<ChildProcess> StartViewer(const std::string& n) const {
    return std::make_unique<ChildProcess>(
        std::vector<std::string>{BinaryPath("paintbrush-viewer"), "--domain",
                                 std::to_string(o_.domain), "--session", "load-1", "--id",
                                 "viewer-soak", "--run-for", "0"},
        o_.dir + "/viewer." + n + ".log");
  }

  const SoakOptions o_;
  std::string mapper_config_, users_config_;
  std::unique_ptr<ChildProcess> mapper_, users_, viewer_;
  int starts_ = 0;
  int exits_ = 0;  // groups that exited by themselves, started again
};

// What the acknowledgement logs hold: labels' classes, and the count of lines.
inline void ReadAckLogs(const std::string& dir, SoakOutcome* out) {
  for (const char* name : {"mapper.acked", "users.acked"}) {
    std::ifstream log(dir + "/" + name);
    for (std::string line; std::getline(log, line);) {
      std::istringstream fields(line);
      std::string client, kind, detail;
      fields >> client >> kind >> detail;
      if (kind.empty()) continue;
      ++out->commands_acked;
      if (kind == "label") out->labels_acked.insert(detail);
    }
  }
}

// The state file of the newest whole snapshot in `map_dir`.
inline Result<proto::ServerState> ReadSavedState(const std::string& map_dir) {
  const std::vector<uint64_t> snapshots = persist::ListSnapshots(map_dir);
  if (snapshots.empty()) return Status(StatusCode::kNotFound, "no snapshot in " + map_dir);
  Result<persist::LoadedSnapshot> loaded = persist::LoadSnapshot(map_dir, snapshots.front());
  if (!loaded.ok()) return loaded.status();
  for (int i = 0; i < loaded->manifest.files_size(); ++i) {
    if (loaded->manifest.files(i).name() != "state.pb") continue;
    proto::ServerState state;
    if (state.ParseFromString(loaded->contents[static_cast<size_t>(i)])) return state;
  }
  return Status(StatusCode::kNotFound, "no readable state.pb in the newest snapshot");
}

// The grids' memory and frames fused from the server's statistics.
inline void AddServerFigures(RemoteMapService& probe, ProcSample* sample) {
  Result<proto::ServerStats> stats = probe.GetStats();
  if (!stats.ok()) return;
  sample->grid_kb = static_cast<int64_t>(stats->memory_bytes() / 1024);
  sample->frames_fused = stats->frames_fused();
}

// Each figure's median over `samples` (t_s: the first's).
inline ProcSample MedianSample(std::vector<ProcSample> samples) {
  ProcSample m;
  if (samples.empty()) return m;
  m.t_s = samples.front().t_s;
  const auto median = [&](auto member) {
    std::vector<std::remove_cvref_t<decltype(samples[0].*member)>> values;
    for (const ProcSample& s : samples) values.push_back(s.*member);
    std::nth_element(values.begin(), values.begin() + values.size() / 2, values.end());
    return values[values.size() / 2];
  };
  m.rss_kb = median(&ProcSample::rss_kb);
  m.threads = median(&ProcSample::threads);
  m.fds = median(&ProcSample::fds);
  m.grid_kb = median(&ProcSample::grid_kb);
  m.frames_fused = median(&ProcSample::frames_fused);
  return m;
}

// Every sample as CSV (t_s, rss_kb, threads, fds, grid_kb, frames_fused).
inline void WriteSamples(const std::string& path, const std::vector<ProcSample>& samples) {
  std::ofstream out(path);
  out << "t_s,rss_kb,threads,fds,grid_kb,frames_fused\n";
  for (const ProcSample& s : samples) {
    out << s.t_s << "," << s.rss_kb << "," << s.threads << "," << s.fds << "," << s.grid_kb << ","
        << s.frames_fused << "\n";
  }
}

// The run: the server, the cycles of client restarts with samples, the clean stop, the saved
// state read back. An error when a process cannot be started or the state cannot be read; the
// figures are for the caller to judge.
inline Result<SoakOutcome> RunSoak(const SoakOptions& o) {
  using Clock = std::chrono::steady_clock;
  const std::string map_dir = o.dir + "/map";
  const std::string config =
      WriteSoakFile(o.dir + "/server.pbtxt", "map { carve_free_space: true }\n");
  ChildProcess server({BinaryPath("paintbrush-server"), "--config", config, "--domain",
                       std::to_string(o.domain), "--map", map_dir, "--run-for", "0"},
                      o.dir + "/server.log");
  if (!server.started()) return Status(StatusCode::kNotFound, "cannot start paintbrush-server");
  std::this_thread::sleep_for(std::chrono::seconds(2));
  proto::TransportOptions transport;
  transport.set_domain_id(o.domain);
  Result<std::unique_ptr<RemoteMapService>> probe =
      RemoteMapService::Connect(transport, "soak-probe", "probe", 30);
  if (!probe.ok()) return probe.status();
  (*probe)->set_reply_timeout_s(5);
  SoakOutcome out;
  std::vector<ProcSample> base_samples, end_samples;
  SoakClients clients(o);
  const int cycles = std::max(3, static_cast<int>(o.duration_s / o.cycle_s + 0.5));
  const int window = cycles >= 6 ? 2 : 1;  // cycles in the base and the end window
  const int base_first = std::min(2, cycles - 2);
  const auto start = Clock::now();
  const auto since = [&] { return std::chrono::duration<double>(Clock::now() - start).count(); };
  bool alive = true;
  for (int c = 0; c < cycles && alive; ++c) {
    if (c > 0) clients.Kill();
    clients.Start();
    const double cycle_end = (c + 1) * o.cycle_s;
    std::vector<ProcSample> cycle;
    while (alive && since() < cycle_end) {
      const double next = (std::floor(since() / o.sample_every_s) + 1) * o.sample_every_s;
      std::this_thread::sleep_for(std::chrono::duration<double>(std::max(0.0, next - since())));
      alive = !server.Wait(0).has_value();
      if (!alive) break;
      cycle.push_back(ReadProc(server.pid(), since()));
      AddServerFigures(**probe, &cycle.back());
      clients.RestartExited();
    }
    if (c >= base_first && c < base_first + window) {
      base_samples.insert(base_samples.end(), cycle.begin(), cycle.end());
    }
    if (c >= cycles - window) end_samples.insert(end_samples.end(), cycle.begin(), cycle.end());
    out.samples.insert(out.samples.end(), cycle.begin(), cycle.end());
    out.cycles = c + 1;
  }
  out.base = MedianSample(base_samples);
  out.end = MedianSample(end_samples);
  clients.Stop();
  probe->reset();
  WriteSamples(o.dir + "/samples.csv", out.samples);
  out.client_restarts = clients.starts() - 1;
  out.client_exits = clients.exits();
  server.Signal(SIGTERM);
  const std::optional<int> exit = server.Wait(60);
  out.server_survived = alive && exit == 0;
  ReadAckLogs(o.dir, &out);
  Result<proto::ServerState> state = ReadSavedState(map_dir);
  if (!state.ok()) return state.status();
  out.final_state = std::move(state).value();
  return out;
}

// One line of figures for logs and reports.
inline std::string SoakFigures(const SoakOutcome& r) {
  char line[512];
  std::snprintf(line, sizeof(line),
                "soak: %d cycles, %d client restarts (%d groups exited by themselves); server rss "
                "%lld -> %lld kB (%+.2f %%), "
                "grids %lld -> %lld kB, threads %d -> %d, fds %d -> %d; %lld commands and %zu "
                "labels acknowledged",
                r.cycles, r.client_restarts, r.client_exits, static_cast<long long>(r.base.rss_kb),
                static_cast<long long>(r.end.rss_kb), r.rss_growth_percent(),
                static_cast<long long>(r.base.grid_kb), static_cast<long long>(r.end.grid_kb),
                r.base.threads, r.end.threads, r.base.fds, r.end.fds,
                static_cast<long long>(r.commands_acked), r.labels_acked.size());
  return line;
}

}  // namespace paintbrush::testing
