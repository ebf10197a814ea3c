// Per-client partitions and pinned writers on loopback, without DDS Security: a real server, this
// test as two clients, and other participants that read or write what they should not. Each test
// has its own DDS domain (210, 211, 214).
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "client/object_layer_subscriber.h"
#include "client/sim/street_simulator.h"
#include "client/viewer/map_subscriber.h"
#include "common/frame_codec.h"
#include "common/stage_timer.h"
#include "common/transport/dds_transport.h"
#include "proto/map_block.pb.h"
#include "proto/objects.pb.h"
#include "proto/status.pb.h"
#include "proto/view.pb.h"
#include "tests/integration/loopback_fixture.h"

namespace paintbrush {
namespace {

using testing::Connect;
using testing::StartServer;
using transport::Envelope;
using transport::EnvelopeReader;
using transport::MessageKind;

std::unique_ptr<client::sim::StreetSimulator> Street() {
  client::sim::StreetSimOptions options;
  options.seed = 3;
  options.rig.width = 160;
  options.rig.height = 120;
  options.rig.focal_px = 125;
  auto sim = client::sim::StreetSimulator::Create(options);
  EXPECT_TRUE(sim.ok()) << sim.status().ToString();
  return sim.ok() ? std::move(sim).value() : nullptr;
}

std::unique_ptr<EnvelopeReader> Reader(const transport::Participant& participant, MessageKind kind,
                                       const std::string& partition) {
  auto reader = EnvelopeReader::Create(participant, kind, partition);
  EXPECT_TRUE(reader.ok()) << reader.status().ToString();
  return reader.ok() ? std::move(reader).value() : nullptr;
}

// Everything `reader` holds now, after a moment for what is on its way.
std::vector<Envelope> Drain(EnvelopeReader& reader) {
  std::vector<Envelope> all;
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(500);
  while (std::chrono::steady_clock::now() < until) {
    reader.WaitForData(0.1);
    for (Envelope& e : reader.Take(256)) all.push_back(std::move(e));
  }
  return all;
}

// A view request of `frame`'s camera at its pose.
proto::ViewRequest ViewAt(const RgbdFrame& frame, uint64_t request_id) {
  proto::ViewRequest request;
  request.set_request_id(request_id);
  request.set_encoding(proto::IMAGE_RAW);
  *request.mutable_intrinsics() = CameraToProto(frame.camera);
  *request.mutable_t_w_c() = PoseToProto(frame.T_W_C);
  return request;
}

// Alice maps and asks for views; bob is a second client of the tile. A snooper reads the
// one-client streams the old way, in the tile's partition, and another reads bob's partition:
// neither receives any of alice's views or statuses, while alice gets every one of hers.
TEST(PartitionsTest, EachClientReadsOnlyItsOwnViewsAndStatuses) {
  constexpr int kDomain = 210;
  auto server = StartServer(kDomain, "partitions_own",
                            "stats_period_ms: 200\nmax_frames_per_s_per_client: 0\n", 60);
  auto snooper = transport::Participant::Create(kDomain);
  ASSERT_TRUE(snooper.ok()) << snooper.status().ToString();
  const std::string bobs = transport::ClientPartition(transport::kDefaultPartition, "bob");
  auto tile_statuses = Reader(**snooper, MessageKind::kStatus, transport::kDefaultPartition);
  auto tile_views = Reader(**snooper, MessageKind::kRaycastView, transport::kDefaultPartition);
  auto bob_statuses = Reader(**snooper, MessageKind::kStatus, bobs);
  auto bob_views = Reader(**snooper, MessageKind::kRaycastView, bobs);
  ASSERT_TRUE(tile_statuses && tile_views && bob_statuses && bob_views);

  auto alice = Connect(kDomain, "walk", "alice");
  auto bob = Connect(kDomain, "walk", "bob");
  ASSERT_TRUE(alice && bob);
  ASSERT_TRUE(alice->Join(proto::MEMBER_ROLE_MAPPER).ok());
  ASSERT_TRUE(bob->Join(proto::MEMBER_ROLE_POSE_ONLY).ok());
  auto sim = Street();
  ASSERT_TRUE(sim);
  constexpr int kFrames = 6;
  for (int i = 0; i < kFrames; ++i) {
    proto::DepthFrame frame = FrameToProto(sim->LeftRgbd(i), FrameEncoding{});
    frame.set_want_view(true);
    const FrameReply reply = alice->SubmitFrame(frame);
    ASSERT_TRUE(reply.status.ok()) << i << ": " << reply.status.ToString();
    ASSERT_TRUE(reply.view.has_value()) << i;
    EXPECT_EQ(reply.view->request_id(), static_cast<uint64_t>(frame.frame_index()));
    EXPECT_GT(reply.view->depth().size(), 0u);
  }
  Result<proto::RaycastView> bobs_view = bob->RequestView(ViewAt(sim->LeftRgbd(2), 77));
  ASSERT_TRUE(bobs_view.ok()) << bobs_view.status().ToString();
  EXPECT_EQ(bobs_view->request_id(), 77u);
  EXPECT_EQ(alice->ForgedIgnored(), 0u);

  // The tile's partition carries no one-client stream any more; bob's carries bob's only.
  EXPECT_TRUE(Drain(*tile_statuses).empty());
  EXPECT_TRUE(Drain(*tile_views).empty());
  const std::vector<Envelope> to_bob = Drain(*bob_statuses);
  EXPECT_GE(to_bob.size(), 1u);  // the answer to bob's join, at least
  for (const Envelope& e : to_bob) EXPECT_EQ(e.client_id, "bob");
  const std::vector<Envelope> views_to_bob = Drain(*bob_views);
  ASSERT_EQ(views_to_bob.size(), 1u);
  EXPECT_EQ(views_to_bob[0].client_id, "bob");
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// Carol restarts under the same ids (a new participant): at connect her readers get what the
// server's writers of her partition kept for late readers, among it her old process's last view.
// That view answers none of the new process's messages: her first view after the restart is the
// one rendered at her new pose, although it has the old view's request id.
TEST(PartitionsTest, RestartedClientGetsNoViewOfItsPreviousProcess) {
  constexpr int kDomain = 214;
  auto server = StartServer(kDomain, "partitions_restart",
                            "stats_period_ms: 200\nmax_frames_per_s_per_client: 0\n", 60);
  auto sim = Street();
  ASSERT_TRUE(sim);
  constexpr uint64_t kRequest = 5;
  {
    auto before = Connect(kDomain, "walk", "carol");
    ASSERT_TRUE(before);
    ASSERT_TRUE(before->Join(proto::MEMBER_ROLE_MAPPER).ok());
    for (int i = 0; i < 4; ++i) {
      ASSERT_TRUE(before->SubmitFrame(FrameToProto(sim->LeftRgbd(i), FrameEncoding{})).status.ok());
    }
    ASSERT_TRUE(before->RequestView(ViewAt(sim->LeftRgbd(1), kRequest)).ok());
    ASSERT_TRUE(before->Leave().ok());
  }
  auto after = Connect(kDomain, "walk", "carol");
  ASSERT_TRUE(after);
  ASSERT_TRUE(after->Join(proto::MEMBER_ROLE_MAPPER).ok());
  const RgbdFrame later = sim->LeftRgbd(12);
  Result<proto::RaycastView> view = after->RequestView(ViewAt(later, kRequest));
  ASSERT_TRUE(view.ok()) << view.status().ToString();
  EXPECT_EQ(view->request_id(), kRequest);
  Result<Eigen::Isometry3d> T_W_C = PoseFromProto(view->t_w_c());
  ASSERT_TRUE(T_W_C.ok());
  EXPECT_LT((T_W_C->translation() - later.T_W_C.translation()).norm(), 1e-4);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// A viewer pins the server that answered its join: map blocks from another participant are
// ignored and counted, the server's blocks are merged.
TEST(PartitionsTest, ViewerIgnoresMapBlocksOfAnotherParticipant) {
  constexpr int kDomain = 211;
  auto server = StartServer(kDomain, "partitions_viewer",
                            "stats_period_ms: 200\nmax_frames_per_s_per_client: 0\n", 60);
  auto viewer = Connect(kDomain, "walk", "viewer");
  ASSERT_TRUE(viewer);
  ASSERT_TRUE(viewer->Join(proto::MEMBER_ROLE_VIEWER).ok());
  ASSERT_EQ(viewer->server_writer().size(), 32u);
  auto participant = transport::Participant::Create(kDomain);
  ASSERT_TRUE(participant.ok());
  auto subscriber = viewer::MapSubscriber::Create(**participant, transport::kDefaultPartition,
                                                  viewer->server_writer());
  ASSERT_TRUE(subscriber.ok()) << subscriber.status().ToString();

  // The forger writes a block far from the street, where the server has none.
  auto forger = transport::Participant::Create(kDomain);
  ASSERT_TRUE(forger.ok());
  auto blocks = transport::EnvelopeWriter::Create(**forger, MessageKind::kMapBlock);
  ASSERT_TRUE(blocks.ok());
  ASSERT_TRUE((*blocks)->WaitForReaders(1, 10.0));
  constexpr int kForged = 3;
  for (int i = 0; i < kForged; ++i) {
    proto::MapBlock block;
    block.set_bx(1000 + i);
    block.set_by(1000);
    block.set_bz(1000);
    block.set_map_version(1);
    Envelope e{"map",
               "forged-" + std::to_string(i),
               static_cast<uint64_t>(i + 1),
               WallClockNs(),
               static_cast<int32_t>(MessageKind::kMapBlock),
               block.SerializeAsString(),
               ""};
    ASSERT_TRUE((*blocks)->Write(e).ok());
  }
  ASSERT_TRUE((*blocks)->Flush(5.0).ok());

  auto mapper = Connect(kDomain, "walk", "mapper");
  ASSERT_TRUE(mapper);
  ASSERT_TRUE(mapper->Join(proto::MEMBER_ROLE_MAPPER).ok());
  auto sim = Street();
  ASSERT_TRUE(sim);
  for (int i = 0; i < 8; ++i) {
    const FrameReply reply = mapper->SubmitFrame(FrameToProto(sim->LeftRgbd(i), FrameEncoding{}));
    ASSERT_TRUE(reply.status.ok()) << i << ": " << reply.status.ToString();
  }
  ASSERT_TRUE((*subscriber)->WaitForBlocks(1, 2.0, 60.0 * testing::kTimeScale));
  const viewer::SubscriberStats stats = (*subscriber)->Stats();
  EXPECT_EQ(stats.forged_ignored, static_cast<uint64_t>(kForged));
  EXPECT_GT(stats.applied, 0u);
  EXPECT_EQ(stats.refused, 0u);
  for (const viewer::BlockSummary& b : (*subscriber)->Blocks()) EXPECT_LT(b.block.x(), 1000);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

// The glasses and the robot read the object layer only from the server they joined: a layer
// another participant writes (a newer version, with an object) is ignored and counted, while a
// reader that pins no server takes it.
TEST(PartitionsTest, ObjectLayerOfAnotherParticipantIsIgnored) {
  constexpr int kDomain = 209;
  auto server = StartServer(kDomain, "partitions_objects",
                            "stats_period_ms: 200\nmax_frames_per_s_per_client: 0\n", 60);
  auto glasses = Connect(kDomain, "walk", "glasses");
  ASSERT_TRUE(glasses);
  ASSERT_TRUE(glasses->Join(proto::MEMBER_ROLE_POSE_ONLY).ok());
  ASSERT_EQ(glasses->server_writer().size(), 32u);

  auto forger = transport::Participant::Create(kDomain);
  ASSERT_TRUE(forger.ok());
  auto layers = transport::EnvelopeWriter::Create(**forger, MessageKind::kObjects);
  ASSERT_TRUE(layers.ok());
  proto::ObjectLayer forged;
  forged.set_version(1000);
  proto::LayerObject* door = forged.add_objects();
  door->set_id(7);
  door->set_class_name("door");
  door->add_position_w(1.0);
  door->add_position_w(2.0);
  const Envelope e{"objects",
                   "server",
                   1,
                   WallClockNs(),
                   static_cast<int32_t>(MessageKind::kObjects),
                   forged.SerializeAsString(),
                   ""};
  ASSERT_TRUE((*layers)->Write(e).ok());

  proto::TransportOptions transport;
  transport.set_domain_id(kDomain);
  auto pinned = client::ObjectLayerSubscriber::Create(transport, glasses->server_writer());
  auto unpinned = client::ObjectLayerSubscriber::Create(transport);
  ASSERT_TRUE(pinned.ok() && unpinned.ok());
  // Both readers are transient-local: the forged layer reaches them once they match.
  ASSERT_TRUE((*unpinned)->WaitForLayer(1, 10.0 * testing::kTimeScale));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while ((*pinned)->forged_ignored() == 0 && std::chrono::steady_clock::now() < deadline) {
    (*pinned)->WaitForLayer(1, 0.2);
  }
  EXPECT_GE((*pinned)->forged_ignored(), 1u);
  // The server has published no layer (no detections yet), so the pinned reader holds none.
  EXPECT_FALSE((*pinned)->latest().has_value());
  EXPECT_EQ((*unpinned)->latest()->version(), 1000u);
  EXPECT_EQ(server->Stop(), 0) << server->Log();
}

}  // namespace
}  // namespace paintbrush
