// What every loopback test needs: paths for its files, a real paintbrush-server process on the
// test's own DDS domain, and a DDS member of a session (this test as a client).
#pragma once

#include <chrono>
#include <fstream>
#include <memory>
#include <string>

#include <gtest/gtest.h>

#include "common/transport/remote_map_service.h"
#include "proto/status.pb.h"
#include "proto/transport_options.pb.h"
#include "tests/integration/child_process.h"

namespace paintbrush::testing {

inline std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/" + name; }

inline proto::TransportOptions Transport(int domain) {
  proto::TransportOptions t;
  t.set_domain_id(domain);
  return t;
}

// A server on `domain` for at most `run_for_s` (times kTimeScale), writing its final statistics to
// TempPath(name + ".stats.txt") and its log to TempPath(name + ".server.log"). `config_text`, when
// not empty, is its options file (server.pbtxt fields).
inline std::unique_ptr<ChildProcess> StartServer(int domain, const std::string& name,
                                                 const std::string& config_text = "",
                                                 int run_for_s = 120) {
  std::vector<std::string> args = {BinaryPath("paintbrush-server"),
                                   "--domain",
                                   std::to_string(domain),
                                   "--run-for",
                                   std::to_string(static_cast<int>(run_for_s * kTimeScale)),
                                   "--stats-out",
                                   TempPath(name + ".stats.txt")};
  if (!config_text.empty()) {
    const std::string config = TempPath(name + ".server.pbtxt");
    std::ofstream(config) << config_text;
    args.insert(args.end(), {"--config", config});
  }
  auto server = std::make_unique<ChildProcess>(args, TempPath(name + ".server.log"));
  EXPECT_TRUE(server->started());
  return server;
}

// This test as client `client` of `session`; null (and a test failure) when it cannot connect.
inline std::unique_ptr<RemoteMapService> Connect(int domain, const std::string& session,
                                                 const std::string& client) {
  auto service = RemoteMapService::Connect(Transport(domain), session, client, 20.0);
  EXPECT_TRUE(service.ok()) << service.status().ToString();
  return service.ok() ? std::move(service).value() : nullptr;
}

// The count under `key` of a statistics map (ServerStats.errors, refusals, transport_dropped);
// 0 when the key is absent.
inline uint64_t CountOf(const google::protobuf::Map<std::string, uint64_t>& counts,
                        const std::string& key) {
  const auto it = counts.find(key);
  return it == counts.end() ? 0 : it->second;
}

// Polls the server's statistics through `service` until `done` holds for them or `timeout_s`
// passes; the last statistics seen.
template <typename Done>
proto::ServerStats StatsWhen(RemoteMapService& service, double timeout_s, Done done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  proto::ServerStats stats;
  while (std::chrono::steady_clock::now() < deadline) {
    Result<proto::ServerStats> got = service.GetStats();
    if (got.ok()) {
      stats = *got;
      if (done(stats)) break;
    }
  }
  return stats;
}

}  // namespace paintbrush::testing
