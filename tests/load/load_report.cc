#include "tests/load/load_report.h"

#include <unistd.h>

#include <algorithm>
#include <fstream>
#include <sstream>
#include <thread>

#include "tests/bench/percentile.h"
#include "tests/bench/suite.h"

namespace paintbrush::load {
namespace {

using bench::JsonNumber;
using bench::Percentile;

// CPU time (user + system) and resident memory of a process, from /proc.
struct ProcessSample {
  double cpu_s = 0;
  double rss_mb = 0;
};

ProcessSample SampleProcess(pid_t pid) {
  ProcessSample sample;
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string text((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
  // Fields after the command name (which may hold spaces) in parentheses: state is field 3,
  // utime and stime fields 14 and 15.
  const size_t close = text.rfind(')');
  if (close != std::string::npos) {
    std::istringstream fields(text.substr(close + 2));
    std::string field;
    double utime = 0, stime = 0;
    for (int i = 3; i <= 15 && fields >> field; ++i) {
      if (i == 14) utime = std::strtod(field.c_str(), nullptr);
      if (i == 15) stime = std::strtod(field.c_str(), nullptr);
    }
    sample.cpu_s = (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
  }
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") {
      double kb = 0;
      status >> kb;
      sample.rss_mb = kb / 1024.0;
      break;
    }
  }
  return sample;
}

double Seconds(Clock::time_point from, Clock::time_point to) {
  return std::chrono::duration<double>(to - from).count();
}

// The median of a stage of the server's statistics (NaN when it never ran).
double StageMedianMs(const proto::ServerStats& stats, const std::string& stage) {
  for (const proto::StageTiming& t : stats.timings()) {
    if (t.stage() == stage) return t.median_ms();
  }
  return NAN;
}

void PrintProgress(const LoadTally::Totals& t, double elapsed_s, const ProcessSample& usage,
                   double cpu_percent) {
  std::vector<double> latency = t.view_latency_ms;
  bench::Progress(
      "paintbrush-load: %5.1f s: %.1f views/s (latency p50 %.1f ms, p99 %.1f ms), %.1f frames "
      "fused/s, %lld frames dropped, %lld commands lost; server %.0f %% CPU, %.0f MB\n",
      elapsed_s, t.views / elapsed_s, Percentile(&latency, 0.5), Percentile(&latency, 0.99),
      t.frames_fused / elapsed_s, static_cast<long long>(t.frames_dropped),
      static_cast<long long>(t.commands_lost), cpu_percent, usage.rss_mb);
}

// Views per second of the user with the fewest and the most (the fair share's spread).
std::pair<double, double> UserRateRange(const LoadTally::Totals& t, int users, double seconds) {
  if (users == 0) return {NAN, NAN};
  int64_t least = t.user_views.size() < static_cast<size_t>(users) ? 0 : INT64_MAX, most = 0;
  for (const auto& [user, views] : t.user_views) {
    least = std::min(least, views);
    most = std::max(most, views);
  }
  return {least / seconds, most / seconds};
}

std::string ReportJson(const proto::LoadOptions& options, const LoadTally::Totals& t,
                       double seconds, double cpu_percent, double clients_cpu_percent,
                       double rss_peak_mb, const proto::ServerStats& before,
                       const proto::ServerStats& after) {
  std::vector<double> latency = t.view_latency_ms;
  const auto [user_min, user_max] = UserRateRange(t, options.pose_only_users(), seconds);
  const std::vector<std::pair<std::string, double>> figures = {
      {"mappers", options.mappers()},
      {"pose_only_users", options.pose_only_users()},
      {"viewers", options.viewers()},
      {"duration_s", seconds},
      {"view_latency_ms_p50", Percentile(&latency, 0.5)},
      {"view_latency_ms_p99", Percentile(&latency, 0.99)},
      {"view_latency_ms_max", Percentile(&latency, 1.0)},
      {"views_per_s", t.views / seconds},
      {"views_per_s_per_user_min", user_min},
      {"views_per_s_per_user_max", user_max},
      {"view_refusals", static_cast<double>(t.view_refusals)},
      {"views_unanswered", static_cast<double>(t.views_unanswered)},
      {"view_slots_skipped", static_cast<double>(t.view_slots_skipped)},
      {"frames_fused_per_s", t.frames_fused / seconds},
      {"server_frames_fused_per_s",
       static_cast<double>(after.frames_fused() - before.frames_fused()) / seconds},
      {"mapper_frames_dropped",
       static_cast<double>(t.frames_dropped + t.frames_refused + t.frames_unanswered)},
      {"commands_sent", static_cast<double>(t.commands_sent)},
      {"commands_refused", static_cast<double>(t.commands_refused)},
      {"lost_commands", static_cast<double>(t.commands_lost)},
      {"map_blocks_per_s", t.map_blocks / seconds},
      {"map_block_mb_per_s", t.map_block_bytes / seconds / 1048576.0},
      {"server_rss_mb", rss_peak_mb},
      {"server_cpu_percent", cpu_percent},
      {"clients_cpu_percent", clients_cpu_percent},
      {"server_raycast_ms_median", StageMedianMs(after, "raycast")},
      {"server_encode_view_ms_median", StageMedianMs(after, "encode_view")},
      {"server_fuse_ms_median", StageMedianMs(after, "fuse")},
  };
  std::string json = "{";
  for (const auto& [name, value] : figures) {
    json += (json.size() > 1 ? ", \"" : "\"") + name + "\": " + JsonNumber(value);
  }
  json += ", \"refusals\": {";
  bool first = true;
  for (const auto& [code, count] : t.refusals) {
    json += (first ? "\"" : ", \"") + code + "\": " + std::to_string(count);
    first = false;
  }
  return json + "}}";
}

}  // namespace

Result<std::string> RunMeasured(const proto::LoadOptions& options, LoadTally& tally,
                                pid_t server_pid, RemoteMapService& probe) {
  Result<proto::ServerStats> before = probe.GetStats();
  if (!before.ok()) return before.status();
  const ProcessSample usage_start = SampleProcess(server_pid);
  const ProcessSample clients_start = SampleProcess(getpid());  // this process: the clients
  const Clock::time_point start = Clock::now();
  tally.Open();
  double rss_peak_mb = usage_start.rss_mb;
  const auto period = std::chrono::duration<double>(options.progress_every_s());
  auto next = start + std::chrono::duration_cast<Clock::duration>(period);
  const auto end = start + std::chrono::duration_cast<Clock::duration>(
                               std::chrono::duration<double>(options.duration_s()));
  while (Clock::now() < end) {
    std::this_thread::sleep_until(std::min(next, end));
    const ProcessSample usage = SampleProcess(server_pid);
    rss_peak_mb = std::max(rss_peak_mb, usage.rss_mb);
    const double elapsed = Seconds(start, Clock::now());
    PrintProgress(tally.Snapshot(), elapsed, usage,
                  100.0 * (usage.cpu_s - usage_start.cpu_s) / elapsed);
    next += std::chrono::duration_cast<Clock::duration>(period);
  }
  tally.Close();
  const double seconds = Seconds(start, Clock::now());
  const ProcessSample usage_end = SampleProcess(server_pid);
  const ProcessSample clients_end = SampleProcess(getpid());
  rss_peak_mb = std::max(rss_peak_mb, usage_end.rss_mb);
  Result<proto::ServerStats> after = probe.GetStats();
  if (!after.ok()) return after.status();
  return ReportJson(
      options, tally.Snapshot(), seconds, 100.0 * (usage_end.cpu_s - usage_start.cpu_s) / seconds,
      100.0 * (clients_end.cpu_s - clients_start.cpu_s) / seconds, rss_peak_mb, *before, *after);
}

}  // namespace paintbrush::load
