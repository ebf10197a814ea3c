// A viewer with a bandwidth limit (--max-kbps) over loopback DDS: a real server process, the
// helper (a mapper member of this process) mapping the street, and a viewer member that joins late
// with a limit and reads its own partition. It must receive at most its budget, the blocks near the
// followed member before far ones (far ones coarse first), and end with the whole map at full
// detail.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "client/sim/street_simulator.h"
#include "client/viewer/map_subscriber.h"
#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "common/transport/remote_map_service.h"
#include "server/mesh/viewer_streams.h"
#include "tests/integration/child_process.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::BinaryPath;
using testing::ChildProcess;
using testing::StartServer;
using testing::TempPath;

constexpr int kDomain = 205;
constexpr double kNearM = 6;  // mesh::ViewerStreamsOptions::near_m
constexpr double kBlockM = 32 * 0.04;

// The helper, a mapper member of this process, fuses 20 frames of the street (seed 3, quarter
// size, exact depth) and stays a member, so its position orders the limited stream.
std::unique_ptr<RemoteMapService> MapStreet(const proto::TransportOptions& transport) {
  auto helper = RemoteMapService::Connect(transport, "walk", "helper", 30);
  EXPECT_TRUE(helper.ok()) << helper.status().ToString();
  if (!helper.ok()) return nullptr;
  EXPECT_TRUE((*helper)->Join(proto::MEMBER_ROLE_MAPPER).ok());
  client::sim::StreetSimOptions options;
  options.seed = 3;
  options.rig.width = 320;
  options.rig.height = 240;
  options.rig.focal_px = 250;
  auto street = client::sim::StreetSimulator::Create(options);
  EXPECT_TRUE(street.ok());
  if (!street.ok()) return nullptr;
  for (uint64_t i = 0; i < 20; ++i) {
    const FrameReply reply = (*helper)->SubmitFrame(FrameToProto((*street)->LeftRgbd(i), {}));
    EXPECT_TRUE(reply.status.ok()) << reply.status.ToString();
  }
  return std::move(helper).value();
}

double DistanceM(const Eigen::Vector3i& block, const Eigen::Vector3d& p_W) {
  return ((block.cast<double>().array() + 0.5) * kBlockM - p_W.array()).matrix().norm();
}

TEST(ViewerLimitTest, LimitedViewerGetsNearBlocksFirstWithinItsBudgetThenTheWholeMap) {
  auto server = StartServer(kDomain, "viewer_limit",
                            "stats_period_ms: 100\nmax_frames_per_s_per_client: 0\n", 300);
  proto::TransportOptions transport;
  transport.set_domain_id(kDomain);
  transport.set_partition("tile-0");
  transport.set_max_payload_bytes(33554432);
  const std::unique_ptr<RemoteMapService> helper = MapStreet(transport);
  ASSERT_NE(helper, nullptr);
  auto participant = transport::Participant::Create(kDomain, transport.cyclonedds_config());
  ASSERT_TRUE(participant.ok());
  // The whole map, from the shared stream, once the mesher is done.
  auto full = viewer::MapSubscriber::Create(**participant, transport.partition());
  ASSERT_TRUE(full.ok());
  ASSERT_TRUE((*full)->WaitForBlocks(1, 3.0, 60.0 * testing::kTimeScale));
  const std::vector<viewer::BlockSummary> whole = (*full)->Blocks();
  const viewer::SubscriberStats whole_stats = (*full)->Stats();
  ASSERT_GT(whole.size(), 10u);

  auto service = RemoteMapService::Connect(transport, "walk", "limited", 30);
  ASSERT_TRUE(service.ok()) << service.status().ToString();
  Result<proto::ServerStats> stats = (*service)->GetStats();
  ASSERT_TRUE(stats.ok());
  std::optional<Eigen::Vector3d> helper_W;
  for (const proto::MemberInfo& m : stats->members()) {
    if (m.client_id() == "helper" && m.has_t_w_c_latest())
      helper_W = PoseFromProto(m.t_w_c_latest())->translation();
  }
  ASSERT_TRUE(helper_W.has_value());
  size_t far = 0;
  for (const viewer::BlockSummary& b : whole) far += DistanceM(b.block, *helper_W) > kNearM;
  ASSERT_GT(far, 0u);
  ASSERT_LT(far, whole.size());

  // A budget that carries the whole map in about 4 s.
  const double kbps = static_cast<double>(whole_stats.bytes) * 8 / 1000 / 4;
  auto limited = viewer::MapSubscriber::Create(
      **participant, mesh::ViewerStreams::PartitionOf(transport.partition(), "limited"));
  ASSERT_TRUE(limited.ok());
  proto::Membership request;
  request.set_max_kbps(kbps);
  request.set_follow("helper");
  const int64_t join_ns = WallClockNs();
  ASSERT_TRUE((*service)->Join(proto::MEMBER_ROLE_VIEWER, request).ok());
  // Whole once every block is held at full detail.
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::duration<double>(40.0 * testing::kTimeScale);
  auto complete = [&] {
    const std::vector<viewer::BlockSummary> held = (*limited)->Blocks();
    if (held.size() != whole.size()) return false;
    for (size_t i = 0; i < held.size(); ++i) {
      if (held[i].block != whole[i].block || held[i].lod != 0) return false;
    }
    return true;
  };
  while (!complete() && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(complete());
  const viewer::SubscriberStats got = (*limited)->Stats();

  // Within the budget: the server's bucket holds 0.25 s of it and lets one block overdraw it;
  // 10 % more for the timing of the server's periods against this clock.
  const double bytes_per_s = kbps * 1000 / 8;
  size_t largest = 0, total = 0;
  for (const viewer::Arrival& a : got.arrivals) largest = std::max(largest, a.bytes);
  for (const viewer::Arrival& a : got.arrivals) {
    total += a.bytes;
    const double elapsed_s = (a.at_ns - join_ns) / 1e9;
    EXPECT_LE(total, 1.1 * bytes_per_s * elapsed_s + 0.25 * bytes_per_s + largest)
        << "after " << elapsed_s << " s";
  }
  // Near blocks first: every block near the followed member arrives before any far one, and
  // far blocks come coarse first.
  std::set<Eigen::Vector3i, mesh::BlockLess> seen;
  size_t first_far = got.arrivals.size(), last_near = 0, coarse_first = 0;
  for (size_t i = 0; i < got.arrivals.size(); ++i) {
    const viewer::Arrival& a = got.arrivals[i];
    if (!seen.insert(a.block).second) continue;
    if (DistanceM(a.block, *helper_W) > kNearM) {
      first_far = std::min(first_far, i);
      coarse_first += a.lod > 0;
    } else {
      last_near = i;
    }
  }
  EXPECT_LT(last_near, first_far);
  EXPECT_GT(coarse_first, 0u);
  std::printf("limited viewer: %zu blocks (%zu far), %zu bytes at %.0f kbit/s in %.2f s\n",
              whole.size(), far, total, kbps, (got.arrivals.back().at_ns - join_ns) / 1e9);
}

}  // namespace
}  // namespace paintbrush
