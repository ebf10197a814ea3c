// MapServer with a map folder: a server dropped without a last snapshot (what a crash leaves:
// its written journal) comes back with every frame, stroke, label, class and view setting it
// acknowledged (the object layer a robot's detections built included), its voxels equal to a
// reference run that never stopped; damaged files are dropped with a note and the server serves.
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include <gtest/gtest.h>

#include "client/sim/room_sequence.h"
#include "common/frame_codec.h"
#include "server/map_server.h"
#include "server/persist/journal.h"
#include "server/persist/snapshot_store.h"
#include "tests/temp_dir.h"

namespace paintbrush::server {
namespace {

namespace fs = std::filesystem;

proto::ServerOptions Options(const std::string& map_dir) {
  proto::ServerOptions options = DefaultServerOptions();
  options.set_max_frames_per_s_per_client(0);
  options.mutable_map()->set_voxel_size_m(0.05);
  options.mutable_map()->set_num_threads(2);
  options.mutable_persist()->set_map_dir(map_dir);
  options.mutable_persist()->set_snapshot_period_s(0);  // snapshots only when the test asks
  return options;
}

const ClientKey kAlice{"s1", "alice"};

proto::DepthFrame Frame(int i) {
  client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 130), 3);
  return FrameToProto(room.Frame(static_cast<uint64_t>(i)).value(), FrameEncoding{});
}

// A stroke of 10 points on the surface frame 3 sees along image row `row`.
proto::Command Stroke(uint64_t id, int row) {
  client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 130), 3);
  const RgbdFrame frame = room.Frame(3).value();
  proto::Command c;
  c.mutable_stroke()->set_stroke_id(id);
  c.mutable_stroke()->set_brush_radius_m(0.15f);
  for (int u = 30; u < 130; u += 10) {
    const float z = frame.depth_m.at<float>(row, u);
    const Eigen::Vector3d p = frame.T_W_C * frame.camera.Unproject(u, row, z);
    for (int k = 0; k < 3; ++k) c.mutable_stroke()->add_points_w(static_cast<float>(p[k]));
  }
  return c;
}

proto::Command Label(uint64_t id, const std::string& name) {
  proto::Command c;
  c.mutable_label()->set_stroke_id(id);
  c.mutable_label()->set_class_name(name);
  return c;
}

// The scripted session: frames, strokes, labels, a view setting; `snapshot_after` frames in,
// a snapshot (when the server has a folder).
void RunSession(MapServer* server, int frames, int snapshot_after = -1) {
  for (int i = 0; i < frames; ++i) {
    ASSERT_TRUE(server->SubmitFrame(kAlice, Frame(i)).status.ok());
    if (i == 3) {
      ASSERT_TRUE(server->ApplyCommand(kAlice, Stroke(1, 40)).ok());
      const Status s = server->ApplyCommand(kAlice, Label(1, "floor"));
      ASSERT_TRUE(s.ok()) << s.ToString();
    }
    if (i == snapshot_after) {
      ASSERT_TRUE(server->SaveSnapshot().ok());
    }
    if (i == 6) {
      ASSERT_TRUE(server->ApplyCommand(kAlice, Stroke(2, 80)).ok());
      ASSERT_TRUE(server->ApplyCommand(kAlice, Label(2, "rug")).ok());
      proto::Command view;
      view.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
      ASSERT_TRUE(server->ApplyCommand(kAlice, view).ok());
    }
  }
  ASSERT_TRUE(server->ApplyCommand(kAlice, Stroke(3, 100)).ok());  // kept, never labelled
}

std::vector<std::string> ClassNames(const proto::ServerStats& stats) {
  std::vector<std::string> names;
  for (const proto::ClassInfo& c : stats.classes()) names.push_back(c.name());
  return names;
}

bool NotesMention(const MapServer& server, const std::string& text) {
  for (const std::string& line : server.persist_notes()) {
    if (line.find(text) != std::string::npos) return true;
  }
  return false;
}

class PersistServerTest : public ::testing::Test {
 protected:
  PersistServerTest() : dir_("persist_server") {
    MapServer reference(Options(""));
    RunSession(&reference, 10);
    reference_ = reference.MapChecksums();
    reference_stats_ = reference.Stats();
    EXPECT_GT(reference_stats_.voxels_user_labelled(), 50u);  // the strokes hit the surface
  }

  // Runs the session on a server with the folder, then drops it without a last snapshot.
  uint64_t CrashedRun(int snapshot_after) {
    MapServer server(Options(dir_.path()));
    RunSession(&server, 10, snapshot_after);
    EXPECT_EQ(server.MapChecksums(), reference_);
    return server.map_epoch();
  }

  void ExpectLikeReference(const MapServer& server) {
    EXPECT_EQ(server.MapChecksums(), reference_);
    const proto::ServerStats stats = server.Stats();
    EXPECT_EQ(ClassNames(stats), ClassNames(reference_stats_));
    EXPECT_EQ(stats.voxels_user_labelled(), reference_stats_.voxels_user_labelled());
    EXPECT_EQ(stats.frames_fused(), reference_stats_.frames_fused());
    ASSERT_EQ(stats.members_size(), 1);
    EXPECT_EQ(stats.members(0).strokes_held(), 3u);  // strokes 1, 2 and 3 are all kept
  }

  testing::TempDir dir_;
  std::pair<uint64_t, uint64_t> reference_;
  proto::ServerStats reference_stats_;
};

TEST_F(PersistServerTest, JournalAloneRestoresTheSession) {
  const uint64_t epoch = CrashedRun(-1);
  MapServer restored(Options(dir_.path()));
  EXPECT_EQ(restored.map_epoch(), epoch);
  ExpectLikeReference(restored);
  EXPECT_GT(restored.Stats().journal_replayed(), 10u);
  // It serves: a label of the kept stroke 3 works after the restart.
  EXPECT_TRUE(restored.ApplyCommand(kAlice, Label(3, "floor")).ok());
}

TEST_F(PersistServerTest, SnapshotMidwayThenJournalRestoresTheSession) {
  const uint64_t epoch = CrashedRun(4);
  EXPECT_EQ(persist::ListSnapshots(dir_.path()).size(), 1u);
  MapServer restored(Options(dir_.path()));
  EXPECT_EQ(restored.map_epoch(), epoch);
  EXPECT_TRUE(NotesMention(restored, "restored snapshot"));
  ExpectLikeReference(restored);
  // A clean restart after a snapshot replays nothing and still agrees.
  ASSERT_TRUE(restored.SaveSnapshot().ok());
  MapServer again(Options(dir_.path()));
  ExpectLikeReference(again);
  EXPECT_EQ(again.Stats().journal_replayed(), 0u);
}

// The snapshot's blocks hold frames 0..3 and the label comes right after it, before frame 4:
// replay keeps those blocks out of fusion until it passes frame 3, but the label must go in.
TEST_F(PersistServerTest, LabelBetweenASnapshotAndTheNextFrameIsRestored) {
  const auto run = [](MapServer* server, bool snapshot) {
    for (int i = 0; i < 6; ++i) {
      ASSERT_TRUE(server->SubmitFrame(kAlice, Frame(i)).status.ok());
      if (i != 3) continue;
      if (snapshot) {
        ASSERT_TRUE(server->SaveSnapshot().ok());
      }
      ASSERT_TRUE(server->ApplyCommand(kAlice, Stroke(1, 40)).ok());
      ASSERT_TRUE(server->ApplyCommand(kAlice, Label(1, "floor")).ok());
    }
  };
  MapServer reference(Options(""));
  run(&reference, false);
  ASSERT_GT(reference.Stats().voxels_user_labelled(), 50u);
  {
    MapServer crashed(Options(dir_.path()));
    run(&crashed, true);
  }
  MapServer restored(Options(dir_.path()));
  EXPECT_TRUE(NotesMention(restored, "restored snapshot"));
  EXPECT_EQ(restored.Stats().voxels_user_labelled(), reference.Stats().voxels_user_labelled());
  EXPECT_EQ(restored.MapChecksums(), reference.MapChecksums());
}

TEST_F(PersistServerTest, TornAndCorruptJournalTailsAreCutWithANote) {
  CrashedRun(4);
  const std::vector<uint64_t> journals = persist::ListJournals(dir_.path());
  ASSERT_FALSE(journals.empty());
  const std::string last = persist::JournalPath(dir_.path(), journals.back());
  {
    // A torn record at the tail: a header announcing more bytes than follow.
    std::ofstream out(last, std::ios::binary | std::ios::app);
    out.write("\x40\x00\x00\x00\x12\x34\x56\x78partial", 15);
  }
  MapServer restored(Options(dir_.path()));
  EXPECT_TRUE(NotesMention(restored, last + ": a torn record"));
  EXPECT_EQ(restored.Stats().journal_bytes_cut(), 15u);
  ExpectLikeReference(restored);
  EXPECT_TRUE(restored.SubmitFrame(kAlice, Frame(11)).status.ok());
}

TEST_F(PersistServerTest, FlippedJournalByteDropsTheTailFromThere) {
  CrashedRun(-1);
  const std::string journal =
      persist::JournalPath(dir_.path(), persist::ListJournals(dir_.path()).back());
  const uint64_t size = fs::file_size(journal);
  {
    std::fstream f(journal, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(static_cast<std::streamoff>(size - 20));  // inside the last record (stroke 3)
    f.write("\xff", 1);
  }
  MapServer restored(Options(dir_.path()));
  EXPECT_TRUE(NotesMention(restored, "checksum does not match"));
  EXPECT_GT(restored.Stats().journal_bytes_cut(), 0u);
  // Everything before the damaged record is back: the map is the reference's.
  EXPECT_EQ(restored.MapChecksums(), reference_);
  EXPECT_EQ(restored.Stats().members(0).strokes_held(), 2u);
}

TEST_F(PersistServerTest, CorruptSnapshotFallsBackToThePreviousOne) {
  {
    MapServer server(Options(dir_.path()));
    RunSession(&server, 10, 2);
    ASSERT_TRUE(server.SaveSnapshot().ok());  // a second snapshot, after everything
  }
  const std::vector<uint64_t> snapshots = persist::ListSnapshots(dir_.path());
  ASSERT_EQ(snapshots.size(), 2u);
  // Damage a block file of the newest snapshot.
  std::string block;
  for (const auto& entry :
       fs::directory_iterator(persist::SnapshotPath(dir_.path(), snapshots[0]))) {
    if (entry.path().extension() == ".vdb") block = entry.path().string();
  }
  ASSERT_FALSE(block.empty());
  {
    std::fstream f(block, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(100);
    f.write("\x01\x02\x03", 3);
  }
  MapServer restored(Options(dir_.path()));
  EXPECT_TRUE(NotesMention(restored, "does not match its checksum"));
  EXPECT_TRUE(NotesMention(restored, "restored snapshot " + std::to_string(snapshots[1])));
  ExpectLikeReference(restored);
}

TEST_F(PersistServerTest, UnreadableFolderStartsEmptyUnderANewEpoch) {
  const uint64_t epoch = CrashedRun(4);
  // Every snapshot damaged and the journal of the folder's start gone: nothing to rebuild from.
  for (uint64_t index : persist::ListSnapshots(dir_.path())) {
    fs::remove(persist::SnapshotPath(dir_.path(), index) + "/MANIFEST");
  }
  fs::remove(persist::JournalPath(dir_.path(), 0));
  MapServer restored(Options(dir_.path()));
  EXPECT_NE(restored.map_epoch(), epoch);
  EXPECT_EQ(restored.Stats().frames_fused(), 0u);
  EXPECT_TRUE(NotesMention(restored, "nothing readable"));
  EXPECT_TRUE(restored.SubmitFrame(kAlice, Frame(0)).status.ok());
  // A fresh folder gets its own epoch too.
  testing::TempDir other("persist_fresh");
  MapServer fresh(Options(other.path()));
  EXPECT_NE(fresh.map_epoch(), 0u);
  EXPECT_NE(fresh.map_epoch(), restored.map_epoch());
}

}  // namespace
}  // namespace paintbrush::server

namespace paintbrush::server {
namespace {

TEST(SequenceTest, ResendGetsItsFirstAnswerAndBackwardsIsRefused) {
  testing::TempDir dir("persist_sequence");
  const ClientKey first{"s1", "alice", 100};
  uint64_t epoch = 0;
  std::string first_answer;
  {
    MapServer server(Options(dir.path()));
    epoch = server.map_epoch();
    for (int i = 0; i < 5; ++i) ASSERT_TRUE(server.SubmitFrame(kAlice, Frame(i)).status.ok());
    ASSERT_TRUE(server.ApplyCommand(first, Stroke(1, 40)).ok());
    const ClientKey label{"s1", "alice", 101};
    const Status applied = server.ApplyCommand(label, Label(1, "floor"));
    ASSERT_TRUE(applied.ok()) << applied.ToString();
    first_answer = applied.message();
    const uint64_t labelled = server.Stats().voxels_user_labelled();
    // The same command again under the same seq: its first answer, not applied twice.
    const Status again = server.ApplyCommand(label, Label(1, "floor"));
    EXPECT_TRUE(again.ok());
    EXPECT_EQ(again.message(), first_answer);
    EXPECT_EQ(server.Stats().duplicates_dropped(), 1u);
    // Even a different command under a used seq is answered from the table, never applied.
    EXPECT_EQ(server.ApplyCommand(label, Label(1, "rug")).message(), first_answer);
    EXPECT_EQ(server.Stats().classes_size(), 1);
    EXPECT_EQ(server.Stats().voxels_user_labelled(), labelled);
    // A seq below the highest that is no known command: a replay, refused and counted.
    const Status replay = server.ApplyCommand({"s1", "alice", 99}, Label(1, "rug"));
    EXPECT_EQ(replay.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(replay.message().find("replay"), std::string::npos);
    EXPECT_EQ(server.Stats().sequence_refused(), 1u);
    EXPECT_EQ(server.Stats().classes_size(), 1);
    // Another client's numbers are its own.
    EXPECT_TRUE(server.ApplyCommand({"s2", "bob", 5}, Stroke(7, 50)).ok());
  }
  // After a restart (journal replay) the resend still gets its first answer.
  MapServer restored(Options(dir.path()));
  EXPECT_EQ(restored.map_epoch(), epoch);
  const Status resent = restored.ApplyCommand({"s1", "alice", 101}, Label(1, "floor"));
  EXPECT_TRUE(resent.ok());
  EXPECT_EQ(resent.message(), first_answer);
  EXPECT_EQ(restored.Stats().duplicates_dropped(), 1u);
  EXPECT_EQ(restored.ApplyCommand({"s1", "alice", 50}, Label(1, "floor")).code(),
            StatusCode::kInvalidArgument);
  // And after a snapshot (the table is in it) as well.
  ASSERT_TRUE(restored.SaveSnapshot().ok());
  MapServer again(Options(dir.path()));
  EXPECT_EQ(again.ApplyCommand({"s1", "alice", 101}, Label(1, "floor")).message(), first_answer);
  EXPECT_EQ(again.Stats().journal_replayed(), 0u);
}

}  // namespace
}  // namespace paintbrush::server

namespace paintbrush::server {
namespace {

// The header's count of `element` in a PLY file.
size_t PlyCount(const std::string& header, const std::string& element) {
  const size_t at = header.find("element " + element + " ");
  return at == std::string::npos ? 0 : std::stoul(header.substr(at + 9 + element.size()));
}

TEST(ExportTest, WritesGridsAndAColouredClassifiedMesh) {
  testing::TempDir dir("persist_export");
  {
    MapServer server(Options(dir.File("map")));
    RunSession(&server, 10);
  }
  // Offline, from the folder: a server on it restores the map, then exports.
  MapServer offline(Options(dir.File("map")));
  ASSERT_TRUE(offline.ExportMap(dir.File("out")).ok());
  EXPECT_GT(fs::file_size(dir.File("out/map.vdb")), 10000u);
  std::ifstream ply(dir.File("out/mesh.ply"), std::ios::binary);
  std::string header, line;
  while (std::getline(ply, line) && line != "end_header") header += line + "\n";
  const size_t vertices = PlyCount(header, "vertex"), faces = PlyCount(header, "face");
  ASSERT_GT(vertices, 1000u);
  ASSERT_GT(faces, 1000u);
  size_t coloured = 0, classified = 0;
  for (size_t i = 0; i < vertices; ++i) {
    char v[17];
    ply.read(v, sizeof(v));
    coloured += (v[12] | v[13] | v[14]) != 0;
    uint16_t c = 0;
    std::memcpy(&c, v + 15, 2);
    classified += c != 0;
  }
  ASSERT_TRUE(ply.good());
  EXPECT_GT(coloured, vertices * 9 / 10);
  EXPECT_GT(classified, 20u);  // the painted voxels carry their classes into the mesh
  EXPECT_LT(classified, vertices / 2);
  // Faces reference existing vertices.
  for (size_t f = 0; f < std::min<size_t>(faces, 500); ++f) {
    char n = 0;
    int32_t idx[3];
    ply.read(&n, 1);
    ply.read(reinterpret_cast<char*>(idx), sizeof(idx));
    ASSERT_EQ(n, 3);
    for (int32_t i : idx) ASSERT_LT(static_cast<size_t>(i), vertices);
  }
}

}  // namespace
}  // namespace paintbrush::server

namespace paintbrush::server {
namespace {

const ClientKey kRobot{"office", "robot-1"};

// The folder's options, with the layer served on every change (no publish period).
proto::ServerOptions ObjectOptions(const std::string& map_dir) {
  proto::ServerOptions options = Options(map_dir);
  options.mutable_objects()->set_publish_period_ms(0);
  return options;
}

// One scan of a robot at (5, 7), 0.4 m up: a door at (7, 7) and a chair at (6, 9), and a
// person walking along y = 5 at 0.5 m per scan from x = 3.
proto::Detections OfficeScan(uint64_t scan) {
  proto::Detections d;
  Eigen::Isometry3d T_W_S = Eigen::Isometry3d::Identity();
  T_W_S.translation() = Eigen::Vector3d(5, 7, 0.4);
  *d.mutable_t_w_s() = PoseToProto(T_W_S);
  d.set_stamp_ns(static_cast<int64_t>(scan + 1) * 100000000);
  d.set_sensor_height_m(0.4f);
  d.set_scan_index(scan);
  const auto add = [&](const std::string& label, float x, float y, float size) {
    proto::Detection* o = d.add_detections();
    o->set_class_name(label);
    for (const float v : {x, y, 0.4f}) o->add_position_w(v);
    o->set_size_m(size);
    o->set_confidence(1.0f);
  };
  add("door", 7.0f, 7.0f, 0.95f);
  if (scan >= 2) add("chair", 6.0f, 9.0f, 0.5f);
  add("person", 3.0f + 0.5f * static_cast<float>(scan), 5.0f, 0.4f);
  return d;
}

// The layer as the objects stream serves it, by id.
std::map<uint32_t, proto::LayerObject> ServedLayer(MapServer* server) {
  std::map<uint32_t, proto::LayerObject> out;
  const std::optional<proto::ObjectLayer> layer = server->TakeObjectLayerUpdate();
  if (!layer) return out;
  for (const proto::LayerObject& o : layer->objects()) out[o.id()] = o;
  return out;
}

void ExpectSameLayer(const std::map<uint32_t, proto::LayerObject>& restored,
                     const std::map<uint32_t, proto::LayerObject>& before) {
  ASSERT_EQ(restored.size(), before.size());
  for (const auto& [id, o] : before) {
    ASSERT_TRUE(restored.count(id)) << "object " << id << " (" << o.class_name() << ") is gone";
    const proto::LayerObject& r = restored.at(id);
    EXPECT_EQ(r.class_name(), o.class_name());
    EXPECT_EQ(r.hits(), o.hits());
    EXPECT_EQ(r.moving(), o.moving());
    ASSERT_EQ(r.position_w_size(), 2);
    EXPECT_EQ(r.position_w(0), o.position_w(0));
    EXPECT_EQ(r.position_w(1), o.position_w(1));
  }
}

// A robot's scans confirm a door, a chair and a person's track; the server is dropped without
// a last snapshot (after one midway when `snapshot_after` >= 0) and restarted: the same objects,
// ids, classes and positions are served, and the layer goes on merging into them.
void RunObjectsCrash(int snapshot_after) {
  testing::TempDir dir("persist_objects");
  std::map<uint32_t, proto::LayerObject> before;
  {
    MapServer server(ObjectOptions(dir.path()));
    proto::Membership join;
    join.set_role(proto::MEMBER_ROLE_ROBOT);
    ASSERT_TRUE(server.ApplyMembership(kRobot, join).ok());
    for (uint64_t scan = 0; scan < 6; ++scan) {
      const Status s = server.ApplyDetections(kRobot, OfficeScan(scan));
      ASSERT_TRUE(s.ok()) << s.ToString();
      if (static_cast<int>(scan) == snapshot_after) {
        ASSERT_TRUE(server.SaveSnapshot().ok());
      }
    }
    before = ServedLayer(&server);
  }
  // Ground truth: the door and chair where they stand, the person at its last place.
  std::map<std::string, std::pair<double, double>> truth = {
      {"door", {7, 7}}, {"chair", {6, 9}}, {"person", {5.5, 5}}};
  ASSERT_EQ(before.size(), 3u);
  for (const auto& [id, o] : before) {
    EXPECT_NEAR(o.position_w(0), truth.at(o.class_name()).first, 1e-4) << o.class_name();
    EXPECT_NEAR(o.position_w(1), truth.at(o.class_name()).second, 1e-4) << o.class_name();
  }
  MapServer restored(ObjectOptions(dir.path()));
  ExpectSameLayer(ServedLayer(&restored), before);
  EXPECT_EQ(restored.Stats().detections_applied(), 6u);
  // It goes on: the next scan merges into the same objects (no new ids), the track continues.
  ASSERT_TRUE(restored.ApplyDetections(kRobot, OfficeScan(6)).ok());
  const std::map<uint32_t, proto::LayerObject> after = ServedLayer(&restored);
  ASSERT_EQ(after.size(), 3u);
  for (const auto& [id, o] : after) {
    ASSERT_TRUE(before.count(id)) << o.class_name() << " got a new id " << id;
    EXPECT_EQ(o.hits(), before.at(id).hits() + 1) << o.class_name();
  }
}

TEST(PersistObjectsTest, JournalAloneRestoresTheObjectLayer) { RunObjectsCrash(-1); }

TEST(PersistObjectsTest, SnapshotMidwayThenJournalRestoresTheObjectLayer) { RunObjectsCrash(3); }

TEST(PersistObjectsTest, CleanSnapshotRestoresTheLayerWithNothingReplayed) {
  testing::TempDir dir("persist_objects_clean");
  std::map<uint32_t, proto::LayerObject> before;
  {
    MapServer server(ObjectOptions(dir.path()));
    proto::Membership join;
    join.set_role(proto::MEMBER_ROLE_ROBOT);
    ASSERT_TRUE(server.ApplyMembership(kRobot, join).ok());
    for (uint64_t scan = 0; scan < 4; ++scan) {
      ASSERT_TRUE(server.ApplyDetections(kRobot, OfficeScan(scan)).ok());
    }
    ASSERT_TRUE(server.SaveSnapshot().ok());
    before = ServedLayer(&server);
  }
  MapServer restored(ObjectOptions(dir.path()));
  EXPECT_EQ(restored.Stats().journal_replayed(), 0u);
  ExpectSameLayer(ServedLayer(&restored), before);
}

}  // namespace
}  // namespace paintbrush::server
