// Remote map viewing over loopback DDS: a real server, a helper client mapping the street, and
// paintbrush-viewer processes. A viewer that joins late reconstructs the same mesh as one that
// was there from the start. Each test has its own domain.
#include <fcntl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/integration/child_process.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;

std::string TempPath(const std::string& name) { return ::testing::TempDir() + "/" + name; }

// A viewer's map.ply: positions only (x y z floats, then 3 colour bytes and a ushort class).
struct Ply {
  size_t vertices = 0, faces = 0;
  std::vector<float> xyz;
};

Ply ReadPly(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  Ply ply;
  std::string line;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream words(line);
    std::string a, b;
    size_t n = 0;
    words >> a >> b >> n;
    if (a == "element" && b == "vertex") ply.vertices = n;
    if (a == "element" && b == "face") ply.faces = n;
  }
  constexpr size_t kVertexBytes = 3 * 4 + 3 + 2;
  std::vector<char> bytes(ply.vertices * kVertexBytes);
  in.read(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!in) return {};
  ply.xyz.resize(3 * ply.vertices);
  for (size_t i = 0; i < ply.vertices; ++i) {
    std::memcpy(&ply.xyz[3 * i], bytes.data() + i * kVertexBytes, 3 * sizeof(float));
  }
  return ply;
}

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

std::unique_ptr<ChildProcess> StartViewer(int domain, const std::string& name,
                                          const std::string& out) {
  const std::string config = TempPath(name + ".pbtxt");
  std::ofstream(config) << "session_id: \"walk\"\nclient_id: \"" << name
                        << "\"\nexit_after_blocks: 1\nsettle_s: 4\nconnect_timeout_s: 30\n";
  return std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-viewer"), "--config", config, "--domain",
                               std::to_string(domain), "--out", out, "--run-for", "200"},
      TempPath(name + ".log"));
}

// The helper maps 20 street frames while one viewer watches; a second viewer joins after the
// first has everything and must receive the same blocks (transient-local, keep last per block).
TEST(ViewerTest, LateViewerReconstructsTheSameMesh) {
  constexpr int kDomain = 121;
  const std::string server_config = TempPath("viewer_late.server.pbtxt");
  std::ofstream(server_config) << "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n";
  ChildProcess server({BinaryPath("paintbrush-server"), "--config", server_config, "--domain",
                       std::to_string(kDomain), "--run-for", "300"},
                      TempPath("viewer_late.server.log"));
  ASSERT_TRUE(server.started());
  const std::string early_out = TempPath("viewer_late_early");
  auto early = StartViewer(kDomain, "viewer-early", early_out);

  const std::string client_config = TempPath("viewer_late.client.pbtxt");
  std::ofstream(client_config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                                  "seed: 3 }\nsession_id: \"walk\"\n";
  ChildProcess helper({BinaryPath("paintbrush-client"), "--config", client_config, "--domain",
                       std::to_string(kDomain), "--client-id", "helper", "--pipeline", "direct",
                       "--frames", "20", "--rate", "0", "--view-every", "0"},
                      TempPath("viewer_late.helper.log"));
  ASSERT_EQ(helper.Wait(180), 0) << helper.Log();
  ASSERT_EQ(early->Wait(120), 0) << early->Log() << server.Log();

  const std::string late_out = TempPath("viewer_late_late");
  auto late = StartViewer(kDomain, "viewer-late", late_out);
  ASSERT_EQ(late->Wait(120), 0) << late->Log();

  // Same block set, each at the same map version with the same faces.
  const std::string early_blocks = ReadText(early_out + "/blocks.txt");
  const std::string late_blocks = ReadText(late_out + "/blocks.txt");
  EXPECT_GT(std::count(early_blocks.begin(), early_blocks.end(), '\n'), 10);
  EXPECT_EQ(early_blocks, late_blocks);
  // Same vertices (in block order) within the quantisation: a quarter of the 4 cm voxel.
  const Ply a = ReadPly(early_out + "/map.ply"), b = ReadPly(late_out + "/map.ply");
  EXPECT_GT(a.faces, 1000u);
  ASSERT_EQ(a.vertices, b.vertices);
  EXPECT_EQ(a.faces, b.faces);
  float worst = 0;
  for (size_t i = 0; i < a.xyz.size(); ++i) worst = std::max(worst, std::abs(a.xyz[i] - b.xyz[i]));
  EXPECT_LE(worst, 0.01f);
  EXPECT_NE(late->Log().find("0 refused"), std::string::npos) << late->Log();
}

}  // namespace
}  // namespace paintbrush
