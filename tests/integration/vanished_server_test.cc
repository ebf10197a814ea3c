// A server that vanishes (kill -9) under a streaming paintbrush-client process: the client notices
// through the liveliness of the server's stats stream, says so and exits non-zero; with
// --reconnect it waits for a new server, resumes, and reports the new map epoch.
#include <fcntl.h>
#include <signal.h>

#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "common/transport/remote_map_service.h"
#include "proto/status.pb.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::StatsWhen;
using testing::TempPath;
using Clock = std::chrono::steady_clock;

// A small room streamed at 15 Hz with a view per frame, for `frames` frames.
// This test as client `client` of the probe's session.
std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& client) {
  return testing::Connect(domain, "probe-session", client);
}

std::unique_ptr<ChildProcess> StartClient(int domain, const std::string& name, int frames,
                                          const std::vector<std::string>& extra) {
  const std::string config = TempPath(name + ".client.pbtxt");
  std::ofstream(config) << "source { kind: \"room\" width: 160 height: 120 focal_px: 131 }\n"
                           "rate_hz: 15\nview_every: 1\npipeline: \"direct\"\n"
                           "connect_timeout_s: 30\n";
  std::vector<std::string> args = {
      BinaryPath("paintbrush-client"), "--config",    config, "--domain",
      std::to_string(domain),          "--client-id", name,   "--frames",
      std::to_string(frames)};
  args.insert(args.end(), extra.begin(), extra.end());
  auto client = std::make_unique<ChildProcess>(args, TempPath(name + ".client.log"));
  EXPECT_TRUE(client->started());
  return client;
}

std::string EpochText(uint64_t epoch) {
  char text[17];
  std::snprintf(text, sizeof(text), "%016" PRIx64, epoch);
  return text;
}

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

TEST(VanishedServerTest, ClientNoticesAKilledServerAndExitsNonZero) {
  constexpr int kDomain = 171;
  auto server = StartServer(kDomain, "vanish");
  auto probe = Connect(kDomain, "probe");
  ASSERT_TRUE(probe);
  auto client = StartClient(kDomain, "vanish", 100000, {});
  const proto::ServerStats stats =
      StatsWhen(*probe, 60.0, [](const proto::ServerStats& s) { return s.frames_fused() >= 10; });
  ASSERT_GE(stats.frames_fused(), 10u) << client->Log() << server->Log();
  EXPECT_NE(stats.map_epoch(), 0u);

  server->Signal(SIGKILL);
  const auto killed = Clock::now();
  // The lease is 1 s (times kTimeScale); the client looks every 50 ms while it waits for an answer.
  const std::optional<int> exit_code = client->Wait(10.0);
  const double noticed_s = SecondsSince(killed);
  ASSERT_TRUE(exit_code.has_value()) << "the client is still running\n" << client->Log();
  EXPECT_EQ(*exit_code, 1) << client->Log();
  EXPECT_LE(noticed_s, 2.0 * testing::kTimeScale) << client->Log();
  EXPECT_NE(client->Log().find("the server vanished"), std::string::npos) << client->Log();
  RecordProperty("client_exit_after_kill_ms", static_cast<int>(noticed_s * 1000));
  // The probe's own connection says so too, instead of waiting for stats.
  const Result<proto::ServerStats> after = probe->GetStats();
  EXPECT_EQ(after.status().code(), StatusCode::kUnavailable);
  EXPECT_TRUE(probe->ServerVanished());
}

TEST(VanishedServerTest, ReconnectingClientResumesOnANewServerAndSeesTheNewEpoch) {
  constexpr int kDomain = 172;
  constexpr int kFrames = 90;  // 6 s at 15 Hz, plus the outage
  auto first = StartServer(kDomain, "resume_first");
  auto client = StartClient(kDomain, "resume", kFrames, {"--reconnect"});
  uint64_t first_epoch = 0;
  {
    auto probe = Connect(kDomain, "probe-first");
    ASSERT_TRUE(probe);
    const proto::ServerStats stats =
        StatsWhen(*probe, 60.0, [](const proto::ServerStats& s) { return s.frames_fused() >= 10; });
    ASSERT_GE(stats.frames_fused(), 10u) << client->Log() << first->Log();
    first_epoch = stats.map_epoch();
    ASSERT_NE(first_epoch, 0u);
  }
  first->Signal(SIGKILL);
  ASSERT_TRUE(first->Wait(5.0).has_value());
  // The client waits for a server; it must not give up while there is none. Three leases (each
  // 1 s times kTimeScale) give it time to notice.
  std::this_thread::sleep_for(std::chrono::duration<double>(3.0 * testing::kTimeScale));
  ASSERT_FALSE(client->Wait(0.0).has_value()) << client->Log();
  EXPECT_NE(client->Log().find("the server vanished"), std::string::npos) << client->Log();

  auto second = StartServer(kDomain, "resume_second");
  auto probe = Connect(kDomain, "probe-second");
  ASSERT_TRUE(probe);
  const std::optional<int> exit_code = client->Wait(60.0);
  ASSERT_TRUE(exit_code.has_value()) << client->Log();
  // Every frame was acknowledged: the one in flight when the server died was sent again.
  EXPECT_EQ(*exit_code, 0) << client->Log() << second->Log();
  const proto::ServerStats stats = StatsWhen(*probe, 10.0, [](const proto::ServerStats& s) {
    return s.frames_fused() > 0 && s.map_epoch() != 0;
  });
  ASSERT_NE(stats.map_epoch(), 0u);
  EXPECT_NE(stats.map_epoch(), first_epoch);
  EXPECT_GT(stats.frames_fused(), 0u);
  EXPECT_LT(stats.frames_fused(), static_cast<uint64_t>(kFrames));
  // The client said which map it resumed on and which one was lost.
  const std::string reset = "the map was reset: map epoch " + EpochText(stats.map_epoch()) +
                            ", was " + EpochText(first_epoch);
  EXPECT_NE(client->Log().find(reset), std::string::npos) << reset << "\n" << client->Log();
  EXPECT_NE(client->Log().find("\"frames_acked\": " + std::to_string(kFrames)), std::string::npos)
      << client->Log();
  EXPECT_EQ(second->Stop(), 0) << second->Log();
}

}  // namespace
}  // namespace paintbrush
