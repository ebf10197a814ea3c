// Remote map viewing over loopback DDS: a real server, a helper client mapping the street, and
// paintbrush-viewer processes. A viewer that joins late reconstructs the same mesh as one that
// was there from the start. Each test has its own domain.
#include <fcntl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::TempPath;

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

// A viewer that exits once its blocks have settled (no block for 4 s), or, with a page port,
// one that serves the page until stopped.
std::unique_ptr<ChildProcess> StartViewer(int domain, const std::string& name,
                                          const std::string& out, int http_port = 0,
                                          const std::string& follow = "") {
  const std::string config = TempPath(name + ".pbtxt");
  std::ofstream(config) << "session_id: \"walk\"\nclient_id: \"" << name
                        << "\"\nexit_after_blocks: " << (http_port == 0 ? 1 : 0)
                        << "\nsettle_s: 4\nconnect_timeout_s: 30\nhttp_port: " << http_port
                        << "\npng: true\nfollow: \"" << follow << "\"\n";
  return std::make_unique<ChildProcess>(
      std::vector<std::string>{BinaryPath("paintbrush-viewer"), "--config", config, "--domain",
                               std::to_string(domain), "--out", out, "--run-for", "200"},
      TempPath(name + ".log"));
}

// A server publishing its statistics every 100 ms, without frame rate limits.
std::unique_ptr<ChildProcess> StartViewerServer(int domain, const std::string& name) {
  return StartServer(domain, name, "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n", 300);
}

// The helper maps 20 frames of the street (seed 3, quarter size) and exits.
int MapStreet(int domain, const std::string& name) {
  const std::string config = TempPath(name + ".client.pbtxt");
  std::ofstream(config) << "source { kind: \"street\" width: 320 height: 240 focal_px: 250 "
                           "seed: 3 }\nsession_id: \"walk\"\n";
  ChildProcess helper({BinaryPath("paintbrush-client"), "--config", config, "--domain",
                       std::to_string(domain), "--client-id", "helper", "--pipeline", "direct",
                       "--frames", "20", "--rate", "0", "--view-every", "0"},
                      TempPath(name + ".helper.log"));
  const std::optional<int> code = helper.Wait(180);
  EXPECT_EQ(code, 0) << helper.Log();
  return code.value_or(-1);
}

bool WaitForLog(const ChildProcess& process, const std::string& text, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() +
                        std::chrono::milliseconds(static_cast<int>(timeout_s * 1000));
  while (std::chrono::steady_clock::now() < deadline) {
    if (process.Log().find(text) != std::string::npos) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return false;
}

bool HaveProgram(const std::string& name) {
  return std::system(("command -v " + name + " > /dev/null 2>&1").c_str()) == 0;
}

// The helper maps 20 street frames while one viewer watches; a second viewer joins after the
// first has everything and must receive the same blocks (transient-local, keep last per block).
TEST(ViewerTest, LateViewerReconstructsTheSameMesh) {
  constexpr int kDomain = 121;
  auto server = StartViewerServer(kDomain, "viewer_late");
  ASSERT_TRUE(server->started());
  const std::string early_out = TempPath("viewer_late_early");
  auto early = StartViewer(kDomain, "viewer-early", early_out, 0, "helper");
  ASSERT_EQ(MapStreet(kDomain, "viewer_late"), 0);
  ASSERT_EQ(early->Wait(120), 0) << early->Log() << server->Log();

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
  // The early viewer rendered from the helper's last camera: the street it had just mapped fills
  // most of that view, more than of the late viewer's overview of the whole map.
  const cv::Mat followed = cv::imread(early_out + "/perspective.png");
  const cv::Mat overview = cv::imread(late_out + "/perspective.png");
  ASSERT_FALSE(followed.empty() || overview.empty());
  const auto covered = [](const cv::Mat& bgr) {
    cv::Mat grey;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    return static_cast<double>(cv::countNonZero(grey > 8)) / static_cast<double>(grey.total());
  };
  EXPECT_GT(covered(followed), 0.3);
  EXPECT_GT(covered(followed), covered(overview));
}

// Pixels a render covers (not black) and their mean chromaticity (each channel's share).
struct Coverage {
  cv::Mat mask;
  cv::Vec3d chroma;
};
Coverage CoverageOf(const cv::Mat& bgr) {
  Coverage c;
  c.mask = cv::Mat(bgr.size(), CV_8UC1, cv::Scalar(0));
  cv::Vec3d sum(0, 0, 0);
  double n = 0;
  for (int v = 0; v < bgr.rows; ++v) {
    for (int u = 0; u < bgr.cols; ++u) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(v, u);
      const double total = p[0] + p[1] + p[2];
      if (total < 24) continue;
      c.mask.at<uint8_t>(v, u) = 255;
      for (int k = 0; k < 3; ++k) sum[k] += p[k] / total;
      ++n;
    }
  }
  c.chroma = n > 0 ? sum / n : sum;
  return c;
}

// The web page in headless Chromium (DevTools protocol, tests/integration/viewer_page_capture.mjs)
// against a real server and viewer: it holds every block, its screenshot covers what the
// viewer's own perspective PNG from the same camera covers, in the same colours, and malformed
// page messages are refused and counted.
TEST(ViewerTest, WebPageShowsTheMapTheViewerRenders) {
  if (!HaveProgram("chromium") || !HaveProgram("node")) {
    GTEST_SKIP() << "needs chromium and node (scripts/setup.sh)";
  }
  constexpr int kDomain = 122;
  constexpr int kPort = 18622;
  auto server = StartViewerServer(kDomain, "viewer_page");
  ASSERT_TRUE(server->started());
  ASSERT_EQ(MapStreet(kDomain, "viewer_page"), 0);
  // How many blocks the map has: a viewer that exits once they have settled.
  const std::string count_out = TempPath("viewer_page_count");
  ASSERT_EQ(StartViewer(kDomain, "viewer-count", count_out)->Wait(120), 0);
  const std::string listed = ReadText(count_out + "/blocks.txt");
  const long blocks = std::count(listed.begin(), listed.end(), '\n');
  ASSERT_GT(blocks, 10);

  const std::string page_out = TempPath("viewer_page_served");
  auto viewer = StartViewer(kDomain, "viewer-page", page_out, kPort);
  ASSERT_TRUE(WaitForLog(*viewer, "map page on", 60)) << viewer->Log();
  ASSERT_TRUE(WaitForLog(*viewer, "joined", 1));
  const std::string shot = TempPath("viewer_page.png"), result = TempPath("viewer_page.json");
  const std::string command =
      "node --experimental-websocket " + std::string(PAINTBRUSH_SOURCE_DIR) +
      "/tests/integration/viewer_page_capture.mjs 'http://127.0.0.1:" + std::to_string(kPort) +
      "/?bare' 960 720 " + std::to_string(blocks) + " " + shot + " > " + result + " 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << ReadText(result);
  EXPECT_NE(ReadText(result).find("\"blocks\":" + std::to_string(blocks) + ","), std::string::npos)
      << ReadText(result);
  ASSERT_EQ(viewer->Stop(), 0) << viewer->Log();
  EXPECT_NE(viewer->Log().find("page reported " + std::to_string(blocks) +
                               " blocks, 2 malformed messages refused"),
            std::string::npos)
      << viewer->Log();

  const cv::Mat page = cv::imread(shot), own = cv::imread(page_out + "/perspective.png");
  ASSERT_FALSE(page.empty());
  ASSERT_EQ(page.size(), own.size());
  const Coverage a = CoverageOf(page), b = CoverageOf(own);
  cv::Mat both, either;
  cv::bitwise_and(a.mask, b.mask, both);
  cv::bitwise_or(a.mask, b.mask, either);
  const double iou = static_cast<double>(cv::countNonZero(both)) / cv::countNonZero(either);
  EXPECT_GT(cv::countNonZero(b.mask), page.total() / 50);  // the map fills part of the view
  std::printf("page coverage IoU %.3f, chroma page %.3f %.3f %.3f, own %.3f %.3f %.3f\n", iou,
              a.chroma[0], a.chroma[1], a.chroma[2], b.chroma[0], b.chroma[1], b.chroma[2]);
  EXPECT_GT(iou, 0.7);
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(a.chroma[k], b.chroma[k], 0.04) << "channel " << k;
}

}  // namespace
}  // namespace paintbrush
