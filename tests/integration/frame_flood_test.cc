// A client that writes frames faster than the server fuses them, on a real server process over
// loopback: every frame is accounted for. Each is fused, or refused with an answer (a newer frame
// of the client replaced it while it waited: RATE_LIMITED, "frames.latest_wins"), or counted by
// the server as dropped inside the transport (a gap in the client's numbering on the frames
// stream: DDS kept only the newest samples of a writer that outran its reader).
#include <chrono>
#include <cstdint>
#include <thread>

#include <gtest/gtest.h>

#include "common/frame_codec.h"
#include "common/rgbd_frame.h"
#include "common/transport/dds_transport.h"
#include "proto/frame.pb.h"
#include "proto/status.pb.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::CountOf;
using testing::StartServer;
using testing::StatsWhen;

// A wall 2 m ahead, 64x48, raw: small enough that DDS never makes the writer wait for the
// server to acknowledge, so a burst outruns the server's reader.
std::string WallFramePayload(uint64_t index) {
  RgbdFrame frame;
  frame.frame_index = index;
  frame.camera = {64, 48, 50, 50, 31.5, 23.5};
  frame.depth_m = cv::Mat(48, 64, CV_32FC1, cv::Scalar(2.0f));
  frame.colour_bgr = cv::Mat(48, 64, CV_8UC3, cv::Scalar(90, 120, 150));
  return FrameToProto(frame, FrameEncoding{}).SerializeAsString();
}

uint64_t Sum(const google::protobuf::Map<std::string, uint64_t>& counts) {
  uint64_t total = 0;
  for (const auto& [key, count] : counts) total += count;
  return total;
}

TEST(FrameFloodTest, EveryFrameIsFusedRefusedOrCountedAsDroppedByTheTransport) {
  constexpr int kDomain = 143;
  constexpr uint64_t kBurst = 3000;
  auto server = StartServer(kDomain, "flood", "max_frames_per_s_per_client: 0\n");
  auto probe = testing::Connect(kDomain, "flood", "probe");
  ASSERT_NE(probe, nullptr);

  // The flooder: a DDS participant of its own writing frames under one client id, each
  // numbered, without waiting for answers (its first frame makes it a member).
  auto participant = transport::Participant::Create(kDomain);
  ASSERT_TRUE(participant.ok()) << participant.status().ToString();
  auto writer =
      transport::EnvelopeWriter::Create(**participant, transport::MessageKind::kDepthFrame);
  ASSERT_TRUE(writer.ok()) << writer.status().ToString();
  ASSERT_TRUE((*writer)->WaitForReaders(1, 30.0 * testing::kTimeScale));
  transport::Envelope e;
  e.session_id = "flood";
  e.client_id = "flooder";
  e.kind = static_cast<int32_t>(transport::MessageKind::kDepthFrame);
  e.payload = WallFramePayload(1);
  const auto send = [&](uint64_t seq) {
    e.seq = seq;
    ASSERT_TRUE((*writer)->Write(e).ok());
  };
  // The first frame starts the sender's numbering on the server (what was dropped before it
  // cannot be known); then the burst.
  send(1);
  StatsWhen(*probe, 30 * testing::kTimeScale,
            [&](const proto::ServerStats& s) { return s.frames_fused() > 0; });
  for (uint64_t seq = 2; seq <= kBurst; ++seq) send(seq);
  // Once the burst is handled, one more frame after it shows any gap at the burst's end.
  StatsWhen(*probe, 60 * testing::kTimeScale, [&](const proto::ServerStats& s) {
    return s.frames_fused() > 0 && s.frames_waiting() == 0;
  });
  std::this_thread::sleep_for(std::chrono::seconds(1));
  send(kBurst + 1);
  const uint64_t sent = kBurst + 1;
  const proto::ServerStats stats =
      StatsWhen(*probe, 60 * testing::kTimeScale, [&](const proto::ServerStats& s) {
        return s.frames_fused() + Sum(s.errors()) + CountOf(s.transport_dropped(), "DEPTH_FRAME") >=
               sent;
      });

  const uint64_t fused = stats.frames_fused();
  const uint64_t replaced = CountOf(stats.refusals(), "frames.latest_wins");
  const uint64_t dropped = CountOf(stats.transport_dropped(), "DEPTH_FRAME");
  EXPECT_EQ(fused + replaced + dropped, sent)
      << fused << " fused, " << replaced << " replaced while waiting, " << dropped
      << " dropped by the transport";
  EXPECT_EQ(Sum(stats.errors()), replaced) << "the replaced frames are the only refusals:\n"
                                           << stats.DebugString();
  EXPECT_EQ(CountOf(stats.errors(), "RATE_LIMITED"), replaced);
  EXPECT_GE(fused, 2u) << "the burst's first frame and the last one are fused";
  EXPECT_GT(dropped, 0u) << "a burst of " << kBurst
                         << " frames outruns the frames stream's keep-last history";
  // The probe's own stream numbering shows nothing missing.
  EXPECT_EQ(CountOf(stats.transport_dropped(), "COMMAND"), 0u);
  server->Stop();
}

}  // namespace
}  // namespace paintbrush
