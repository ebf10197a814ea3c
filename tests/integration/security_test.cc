// DDS Security over loopback, with real processes only (one DDS profile per process): material
// from deploy/security/make_security.sh, a secured server, a mapper of the same CA, a client with
// an identity from another CA, a viewer identity trying to publish frames, and tcpdump captures
// of the domain's ports with and without security. DDS domain 186; a device reading another
// device's partition, DDS domain 212.
#include <signal.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <thread>

#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include "common/transport/dds_transport.h"
#include "proto/status.pb.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::TempPath;

constexpr int kDomain = 186;
// In every envelope's key, so in the clear on an unsecured wire.
constexpr char kMarker[] = "zebra-session-7f3a9c";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  return text.str();
}

// Runs make_security.sh into `dir` for `devices` (DEVICE:ROLE), with `ca_name` for a new CA.
bool MakeSecurity(const std::string& dir, const std::string& devices, const std::string& ca_name) {
  const std::string command = "CA_NAME='" + ca_name +
                              "' " PAINTBRUSH_SOURCE_DIR "/deploy/security/make_security.sh '" +
                              dir + "' " + devices + " > '" + dir + ".log' 2>&1";
  return std::system(command.c_str()) == 0;
}

std::string ServerConfig(const std::string& profile) {
  std::string config = "stats_period_ms: 200\nmax_frames_per_s_per_client: 0\n";
  if (!profile.empty()) config += "transport { cyclonedds_config: \"" + profile + "\" }\n";
  return config;
}

// A paintbrush-client process streaming `frames` street frames as mapper `client` of kMarker's
// session over `profile` (empty: the loopback profile).
std::unique_ptr<ChildProcess> StartMapper(const std::string& name, const std::string& profile,
                                          const std::string& client, int frames,
                                          int domain = kDomain) {
  const std::string config = TempPath(name + ".client.pbtxt");
  std::ofstream out(config);
  out << "source { kind: \"street\" width: 160 height: 120 focal_px: 125 seed: 3 }\n"
      << "session_id: \"" << kMarker << "\"\npipeline: \"direct\"\nconnect_timeout_s: 6\n";
  if (!profile.empty()) out << "transport { cyclonedds_config: \"" << profile << "\" }\n";
  out.close();
  return std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-client"), "--config", config, "--domain",
                               std::to_string(domain), "--client-id", client, "--role", "mapper",
                               "--frames", std::to_string(frames), "--rate", "0", "--command",
                               "train"},
      TempPath(name + ".log"));
}

proto::ServerStats FinalStats(const std::string& name) {
  proto::ServerStats stats;
  EXPECT_TRUE(google::protobuf::TextFormat::ParseFromString(ReadFile(TempPath(name + ".stats.txt")),
                                                            &stats));
  return stats;
}

// tcpdump of the datagrams sent to the domain's UDP ports on loopback (Cyclone: 7400 + 250 *
// domain and up). Only the destination: a process of another domain sends from an ephemeral port
// that may fall in this range, and its unsecured traffic would land in the capture.
std::unique_ptr<ChildProcess> StartCapture(const std::string& name) {
  const int base = 7400 + 250 * kDomain;
  auto capture = std::make_unique<ChildProcess>(
      std::vector<std::string>{"/usr/bin/tcpdump", "-i", "lo", "-U", "-s", "0", "-w",
                               TempPath(name + ".pcap"), "udp", "dst", "portrange",
                               std::to_string(base) + "-" + std::to_string(base + 249)},
      TempPath(name + ".tcpdump.log"));
  std::this_thread::sleep_for(std::chrono::seconds(1));  // tcpdump opens the interface
  return capture;
}

// One server and one mapper on `profile` (server's) and `mapper_profile`, captured; the capture.
std::string CapturedRun(const std::string& name, const std::string& server_profile,
                        const std::string& mapper_profile) {
  auto capture = StartCapture(name);
  auto server = StartServer(kDomain, name, ServerConfig(server_profile), 40);
  auto mapper = StartMapper(name + ".mapper", mapper_profile, "mapper-glasses", 4);
  EXPECT_EQ(mapper->Wait(30.0), 0) << mapper->Log() << server->Log();
  EXPECT_EQ(server->Stop(), 0) << server->Log();
  EXPECT_EQ(FinalStats(name).frames_fused(), 4u);
  capture->Signal(SIGINT);
  capture->Wait(5.0);
  return ReadFile(TempPath(name + ".pcap"));
}

bool CanCapture() { return geteuid() == 0 && access("/usr/bin/tcpdump", X_OK) == 0; }

// Only identities of the server's CA join, each only with what its permissions allow, and the
// traffic is encrypted: the session id that an unsecured capture shows is absent from a secured
// one.
TEST(SecurityTest, ForeignCaAndViewerAreShutOutAndTheWireIsEncrypted) {
  const std::string dir = TempPath("security_material");
  const std::string rogue_dir = TempPath("security_rogue");
  ASSERT_TRUE(
      MakeSecurity(dir, "server:server mapper-glasses:mapper viewer:viewer", "Paintbrush Test CA"))
      << ReadFile(dir + ".log");
  ASSERT_TRUE(MakeSecurity(rogue_dir, "mapper-glasses:mapper", "Rogue CA"))
      << ReadFile(rogue_dir + ".log");

  // The secured server: its CA's mapper is served; the rogue (same name and role, another CA)
  // never finds a server; the viewer identity may not create a frames writer at all.
  auto server = StartServer(kDomain, "security_roles", ServerConfig(dir + "/server.xml"), 60);
  auto rogue =
      StartMapper("security_roles.rogue", rogue_dir + "/mapper-glasses.xml", "mapper-glasses", 3);
  auto viewer = StartMapper("security_roles.viewer", dir + "/viewer.xml", "viewer-as-mapper", 3);
  // A device's client id is its name: its permissions let it read its own partition only.
  auto mapper =
      StartMapper("security_roles.mapper", dir + "/mapper-glasses.xml", "mapper-glasses", 3);
  EXPECT_EQ(mapper->Wait(40.0), 0) << mapper->Log() << server->Log();
  EXPECT_NE(rogue->Wait(40.0).value_or(0), 0) << rogue->Log();
  EXPECT_NE(rogue->Log().find("no paintbrush-server answered"), std::string::npos) << rogue->Log();
  EXPECT_NE(viewer->Wait(40.0).value_or(0), 0) << viewer->Log();
  EXPECT_NE(viewer->Log().find("DDS Security permissions do not let"), std::string::npos)
      << viewer->Log();
  EXPECT_EQ(server->Stop(), 0) << server->Log();
  const proto::ServerStats stats = FinalStats("security_roles");
  EXPECT_EQ(stats.frames_fused(), 3u);  // the mapper's only
  EXPECT_EQ(stats.clients_seen(), 1u);
  for (const proto::MemberInfo& m : stats.members()) EXPECT_EQ(m.client_id(), "mapper-glasses");

  if (!CanCapture()) GTEST_SKIP() << "the capture needs root and tcpdump (scripts/setup.sh)";
  const std::string plain = CapturedRun("security_plain", "", "");
  ASSERT_GT(plain.size(), 10000u);
  EXPECT_NE(plain.find(kMarker), std::string::npos);
  const std::string secured =
      CapturedRun("security_secured", dir + "/server.xml", dir + "/mapper-glasses.xml");
  ASSERT_GT(secured.size(), 10000u);
  EXPECT_EQ(secured.find(kMarker), std::string::npos);
  // Discovery is encrypted: the endpoints' type name appears only in the unsecured capture (the
  // topic names do appear in the secured one, in the permissions documents of the handshake).
  EXPECT_NE(plain.find("paintbrush::wire::Envelope"), std::string::npos);
  EXPECT_EQ(secured.find("paintbrush::wire::Envelope"), std::string::npos);
}

// With security on, a device reads the one-client streams only in its own partition: a second
// mapper identity (this test's participant) may open readers of its own partition, none of
// another device's, nor of the tile's, while that device is served.
TEST(SecurityTest, DeviceReadsOnlyItsOwnPartition) {
  constexpr int kPartitionDomain = 212;
  const std::string dir = TempPath("security_partitions");
  ASSERT_TRUE(MakeSecurity(dir, "server:server mapper-glasses:mapper snoop-glasses:mapper",
                           "Paintbrush Test CA"))
      << ReadFile(dir + ".log");
  auto server =
      StartServer(kPartitionDomain, "security_partitions", ServerConfig(dir + "/server.xml"), 60);
  auto snoop = transport::Participant::Create(kPartitionDomain, dir + "/snoop-glasses.xml");
  ASSERT_TRUE(snoop.ok()) << snoop.status().ToString();
  const std::string tile = transport::kDefaultPartition;
  // Its own partition is allowed.
  for (transport::MessageKind kind :
       {transport::MessageKind::kStatus, transport::MessageKind::kRaycastView}) {
    auto own = transport::EnvelopeReader::Create(**snoop, kind,
                                                 transport::ClientPartition(tile, "snoop-glasses"));
    EXPECT_TRUE(own.ok()) << own.status().ToString();
  }
  // Another device's partition, the tile's (the old way) and the pattern of every client's are
  // refused when the reader is created.
  for (transport::MessageKind kind :
       {transport::MessageKind::kStatus, transport::MessageKind::kRaycastView}) {
    for (const std::string& partition : {transport::ClientPartition(tile, "mapper-glasses"), tile,
                                         transport::EveryClientPartition(tile)}) {
      auto reader = transport::EnvelopeReader::Create(**snoop, kind, partition);
      ASSERT_FALSE(reader.ok()) << transport::TopicName(kind) << " in " << partition;
      EXPECT_EQ(reader.status().code(), StatusCode::kPermissionDenied)
          << reader.status().ToString();
    }
  }
  // The device whose partition that was is served.
  auto mapper = StartMapper("security_partitions.mapper", dir + "/mapper-glasses.xml",
                            "mapper-glasses", 3, kPartitionDomain);
  EXPECT_EQ(mapper->Wait(40.0), 0) << mapper->Log() << server->Log();
  EXPECT_EQ(server->Stop(), 0) << server->Log();
  EXPECT_EQ(FinalStats("security_partitions").frames_fused(), 3u);
}

}  // namespace
}  // namespace paintbrush
