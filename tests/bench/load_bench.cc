// bench --suite load: paintbrush-load on loopback, three runs of one mapper (the street walk at
// 15 Hz, 640x480), two viewers and 8, 16 and 32 pose-only users (30 Hz, 320x240 views). The
// figures of the 8-user run keep their names; the others get the user count as a suffix
// ("view_latency_ms_p99_16"), so that the JSON shows how latency and the fair share grow.
// PAINTBRUSH_LOAD_DURATION_S shortens each run (default 60 s).
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "tests/bench/bench_suites.h"
#include "tests/integration/child_process.h"

namespace paintbrush::bench {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;

constexpr int kDomain = 196;
constexpr int kUserCounts[] = {8, 16, 32};
// What each run reports, in this order.
const char* const kFigures[] = {"view_latency_ms_p50",
                                "view_latency_ms_p99",
                                "views_per_s",
                                "views_per_s_per_user_min",
                                "views_per_s_per_user_max",
                                "frames_fused_per_s",
                                "mapper_frames_dropped",
                                "lost_commands",
                                "server_rss_mb",
                                "server_cpu_percent",
                                "server_raycast_ms_median",
                                "server_encode_view_ms_median",
                                "server_fuse_ms_median"};

double DurationS() {
  const char* text = std::getenv("PAINTBRUSH_LOAD_DURATION_S");
  const double value = text != nullptr ? std::strtod(text, nullptr) : 0;
  return value > 0 ? value : 60;
}

// The number after "key": in the JSON report (NaN when absent).
double JsonField(const std::string& text, const std::string& key) {
  const size_t at = text.find("\"" + key + "\": ");
  if (at == std::string::npos) return NAN;
  return std::strtod(text.c_str() + at + key.size() + 4, nullptr);
}

// The last line of a file.
std::string LastLine(const std::string& path) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (!line.empty()) last = line;
  }
  return last;
}

// One paintbrush-load run with `users` pose-only users; its JSON report.
Result<std::string> RunLoad(int users, double duration_s) {
  const std::string log = "/tmp/paintbrush_load_bench_" + std::to_string(users) + ".log";
  Progress("load: %d pose-only users for %g s (log %s)\n", users, duration_s, log.c_str());
  ChildProcess load({BinaryPath("paintbrush-load"), "--domain", std::to_string(kDomain), "--users",
                     std::to_string(users), "--mappers", "1", "--viewers", "2", "--duration",
                     std::to_string(duration_s)},
                    log);
  if (!load.started()) return Status(StatusCode::kNotFound, "cannot start paintbrush-load");
  const std::optional<int> exit_code = load.Wait(duration_s + 600);
  if (exit_code != 0) {
    return Status(StatusCode::kInternal,
                  "paintbrush-load with " + std::to_string(users) + " users failed; see " + log);
  }
  const std::string report = LastLine(log);
  if (report.empty() || report.front() != '{') {
    return Status(StatusCode::kInternal, "no JSON report in " + log);
  }
  return report;
}

Result<Metrics> RunLoadBench(const SuiteOptions&) {
  const double duration_s = DurationS();
  Metrics metrics;
  for (const int users : kUserCounts) {
    Result<std::string> report = RunLoad(users, duration_s);
    if (!report.ok()) return report.status();
    const std::string suffix = users == kUserCounts[0] ? "" : "_" + std::to_string(users);
    for (const char* figure : kFigures) {
      metrics.emplace_back(figure + suffix, JsonField(*report, figure));
    }
  }
  metrics.emplace_back("duration_s", duration_s);
  return metrics;
}

}  // namespace

Suite LoadBenchSuite() {
  return {"load",
          "paintbrush-load on loopback: 1 mapper (street walk, 15 Hz, 640x480), 2 viewers and "
          "8, 16, 32 pose-only users (30 Hz, 320x240 views): view latency, views/s, frames "
          "fused/s, lost commands, server RSS and CPU",
          {},
          RunLoadBench};
}

}  // namespace paintbrush::bench
