// paintbrush-server: keeps the shared map, fuses frames from any number of clients over DDS and
// answers each client with its own raycast view.
#include <malloc.h>
#include <sys/resource.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "common/cli.h"
#include "common/options.h"
#include "server/dds_frontend.h"
#include "server/map_server.h"

namespace paintbrush {
namespace {

std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop = true; }

CommandLine MakeCommandLine() {
  CommandLine cli("paintbrush-server",
                  "Keeps the shared semantic map: fuses depth frames from clients over DDS and "
                  "answers each client with its own rendered view.");
  cli.AddOption("config", "options file (proto text, paintbrush.proto.ServerOptions)",
                ProjectRoot() + "/deploy/server.pbtxt");
  cli.AddOption("domain", "DDS domain id, overrides transport.domain_id");
  cli.AddOption("run-for", "seconds to run, overrides run_for_s (0 = until SIGINT/SIGTERM)");
  cli.AddOption("map", "map folder: resume it, or start it (overrides persist.map_dir)");
  cli.AddOption("export",
                "write the map (map.vdb, mesh.ply) to this folder and exit (with --map: "
                "the folder's map, offline)");
  cli.AddOption("stats-out", "write the final ServerStats (proto text) here, overrides stats_out");
  cli.AddFlag("print-options", "print the effective options and exit");
  cli.AddFlag("help", "show this help");
  return cli;
}

// The built-in defaults, then the options file, then the command line's overrides, validated.
Result<proto::ServerOptions> LoadOptions(const CommandLine& cli) {
  proto::ServerOptions options = server::DefaultServerOptions();
  if (Status s = MergeOptionsFile(cli.Get("config"), &options); !s.ok()) return s;
  if (cli.Has("domain")) {
    Result<int> domain = cli.GetInt("domain");
    if (!domain.ok()) return domain.status();
    options.mutable_transport()->set_domain_id(*domain);
  }
  if (Status s = cli.OverrideNumber("run-for", [&](double v) { options.set_run_for_s(v); });
      !s.ok()) {
    return s;
  }
  if (cli.Has("stats-out")) options.set_stats_out(cli.Get("stats-out"));
  if (cli.Has("map")) options.mutable_persist()->set_map_dir(cli.Get("map"));
  if (Status s = server::ValidateServerOptions(options); !s.ok()) {
    return Status(s.code(), s.message() + " (in " + cli.Get("config") + ")");
  }
  return options;
}

// Sets the nice value of every thread of the process (some libraries start theirs while they
// load); threads started later inherit it from the main thread. Not permitted: said, and the
// server goes on at its inherited priority.
void SetPriority(int nice) {
  if (nice == 0) return;
  std::error_code error;
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task", error)) {
    const id_t tid = static_cast<id_t>(std::stol(task.path().filename().string()));
    if (setpriority(PRIO_PROCESS, tid, nice) != 0) {
      std::fprintf(stderr, "paintbrush-server: cannot set nice %d (%s); running at nice %d\n", nice,
                   std::strerror(errno), getpriority(PRIO_PROCESS, 0));
      return;
    }
  }
}

// Serves over DDS until SIGINT/SIGTERM or run_for_s; 1 when DDS cannot start.
int Serve(const proto::ServerOptions& options, server::MapServer* map_server) {
  auto frontend = server::DdsFrontend::Create(map_server, options);
  if (!frontend.ok()) {
    std::fprintf(stderr, "paintbrush-server: cannot start DDS: %s\n",
                 frontend.status().ToString().c_str());
    return 1;
  }
  std::printf("paintbrush-server: serving on DDS domain %d, partition %s, voxel %.3f m\n",
              options.transport().domain_id(), options.transport().partition().c_str(),
              options.map().voxel_size_m());
  std::fflush(stdout);
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int64_t>(options.run_for_s() * 1000));
  auto next_trim = std::chrono::steady_clock::now();
  while (!g_stop && (options.run_for_s() <= 0 || std::chrono::steady_clock::now() < deadline)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    // What a burst of large messages (a flood, an attack) left freed goes back to the system:
    // glibc keeps freed heap pages of its arenas otherwise, and the process stays at its peak.
    if (const auto now = std::chrono::steady_clock::now(); now >= next_trim) {
      malloc_trim(0);
      next_trim = now + std::chrono::seconds(5);
    }
  }
  frontend->reset();  // stop taking messages before the final figures
  return 0;
}

// The final figures: what was fused and rendered, the map's size, stage timings, refusals.
void PrintSummary(const proto::ServerStats& stats) {
  std::printf(
      "paintbrush-server: stopped after %lld ms: %llu frames fused, %llu views, %llu active "
      "voxels\n",
      static_cast<long long>(stats.uptime_ms()),
      static_cast<unsigned long long>(stats.frames_fused()),
      static_cast<unsigned long long>(stats.views_rendered()),
      static_cast<unsigned long long>(stats.active_voxels()));
  std::printf(
      "paintbrush-server: map %llu leaf nodes, %.1f MiB (%.1f bytes per active voxel), "
      "%llu clients\n",
      static_cast<unsigned long long>(stats.leaf_nodes()), stats.memory_bytes() / 1048576.0,
      stats.active_voxels() ? static_cast<double>(stats.memory_bytes()) / stats.active_voxels()
                            : 0.0,
      static_cast<unsigned long long>(stats.clients_seen()));
  std::printf("  %-16s %8s %10s %10s %10s\n", "stage", "count", "median ms", "p95 ms", "max ms");
  for (const proto::StageTiming& t : stats.timings()) {
    std::printf("  %-16s %8llu %10.2f %10.2f %10.2f\n", t.stage().c_str(),
                static_cast<unsigned long long>(t.count()), t.median_ms(), t.p95_ms(), t.max_ms());
  }
  for (const auto& [code, count] : stats.errors()) {
    std::printf("  refused %-20s %llu\n", code.c_str(), static_cast<unsigned long long>(count));
  }
}

}  // namespace
}  // namespace paintbrush

int main(int argc, char** argv) {
  using namespace paintbrush;
  CommandLine cli = MakeCommandLine();
  if (Status s = cli.Parse(argc, argv); !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: %s\n", s.message().c_str());
    return 2;
  }
  if (cli.Has("help")) {
    std::printf("%s", cli.Usage().c_str());
    return 0;
  }
  Result<proto::ServerOptions> options = LoadOptions(cli);
  if (!options.ok()) {
    std::fprintf(stderr, "paintbrush-server: %s\n", options.status().message().c_str());
    return 2;
  }
  if (cli.Has("print-options")) {
    std::printf("%s", OptionsToText(*options).c_str());
    return 0;
  }

  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  // Buffers of 4 MiB and more (a large frame's images, a large view) come from mmap and go back
  // to the system when freed. glibc otherwise raises its mmap threshold to the largest block
  // freed so far, after which such buffers are carved from the heap between small long-lived
  // allocations, and what they leave cannot be returned (malloc_trim frees only whole pages).
  mallopt(M_MMAP_THRESHOLD, 4 << 20);
  SetPriority(options->nice());
  server::MapServer map_server(*options);
  if (cli.Has("export")) {
    const Status s = map_server.ExportMap(cli.Get("export"));
    if (!s.ok()) {
      std::fprintf(stderr, "paintbrush-server: export failed: %s\n", s.message().c_str());
      return 1;
    }
    std::printf("paintbrush-server: map exported to %s (map.vdb, mesh.ply)\n",
                cli.Get("export").c_str());
    return 0;
  }
  if (int rc = Serve(*options, &map_server); rc != 0) return rc;
  // Clean shutdown: a last snapshot, so that the next start replays nothing.
  if (Status s = map_server.SaveSnapshot(); !s.ok()) {
    std::fprintf(stderr, "paintbrush-server: final snapshot failed: %s\n", s.message().c_str());
  }
  proto::ServerStats stats = map_server.Stats();
  const auto [geometry, labels] = map_server.MapChecksums();
  stats.set_map_checksum(geometry);
  stats.set_label_checksum(labels);
  if (!options->stats_out().empty()) {
    std::ofstream out(options->stats_out());
    out << OptionsToText(stats);
  }
  PrintSummary(stats);
  return 0;
}
