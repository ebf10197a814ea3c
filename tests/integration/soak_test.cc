// The soak (tests/integration/soak_run.h): a server with a map folder, a mapper, four pose-only
// users and a viewer, the clients killed with SIGKILL and restarted every minute. The server's
// RSS over the last two cycles (the median of their samples) is under 1.05 times that over the
// two from minute 2, its threads and open files are back to that level (within the slack
// below: a snapshot or a journal switch in progress holds a thread and a few files), it never
// exits until told, and
// every class an acknowledged label created and every acknowledged command is in the state its
// clean stop saved.
//
// PAINTBRUSH_SOAK_S: the run's length in seconds (600, the 10 minutes, by default; with
// less than 300 the cycle is a fifth of it). Label `long`: the default run takes about 11 minutes.
// Disabled in the normal discovery: tests/CMakeLists.txt runs it as soak.ten_minutes.
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "tests/integration/loopback_fixture.h"
#include "tests/integration/soak_run.h"

namespace paintbrush::testing {
namespace {

constexpr int kDomain = 215;
constexpr int kThreadSlack = 2;  // the snapshot thread's encoder, a DDS receive thread
constexpr int kFdSlack = 6;      // a snapshot's files being written, the next journal

double SoakSeconds() {
  const char* env = std::getenv("PAINTBRUSH_SOAK_S");
  return env != nullptr ? std::max(30.0, std::atof(env)) : 600.0;
}

TEST(SoakTest, DISABLED_ClientsKilledEveryMinuteLeakNothingAndLoseNothing) {
  SoakOptions options;
  options.domain = kDomain;
  options.duration_s = SoakSeconds();
  options.cycle_s = options.duration_s >= 300 ? 60 : options.duration_s / 5;
  options.dir = TempPath("soak");
  std::filesystem::remove_all(options.dir);
  std::filesystem::create_directories(options.dir);
  Result<SoakOutcome> run = RunSoak(options);
  ASSERT_TRUE(run.ok()) << run.status().ToString();
  const SoakOutcome& r = *run;
  std::printf("%s\n", SoakFigures(r).c_str());
  EXPECT_TRUE(r.server_survived) << "see " << options.dir << "/server.log";
  EXPECT_GE(r.client_restarts, r.cycles - 1);
  ASSERT_GT(r.base.rss_kb, 0);
  ASSERT_GT(r.end.rss_kb, 0);
  EXPECT_LT(static_cast<double>(r.end.rss_kb), 1.05 * static_cast<double>(r.base.rss_kb));
  EXPECT_LE(r.end.threads, r.base.threads + kThreadSlack);
  EXPECT_LE(r.end.fds, r.base.fds + kFdSlack);
  // The clients worked: labels acknowledged in every few cycles, commands every cycle.
  EXPECT_GE(static_cast<int>(r.labels_acked.size()), r.cycles / 2);
  EXPECT_GE(r.commands_acked, 4 * r.cycles);
  std::set<std::string> saved;
  for (const proto::PersistedClass& c : r.final_state.classes()) saved.insert(c.name());
  for (const std::string& name : r.labels_acked) {
    EXPECT_EQ(saved.count(name), 1u) << "acknowledged class " << name << " is not in the map";
  }
  EXPECT_GE(static_cast<int64_t>(r.final_state.commands_applied()), r.commands_acked);
  EXPECT_GT(r.final_state.frames_fused(), 0u);
}

}  // namespace
}  // namespace paintbrush::testing
