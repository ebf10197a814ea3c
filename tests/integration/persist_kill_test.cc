// A real paintbrush-server with a map folder, killed with SIGKILL at random points of a scripted
// session (room frames, strokes, labels, mode and view commands) and restarted on the same
// folder: after each restart every acknowledged stroke, label and command is there, the client
// notices the restart (its call fails, it reconnects, the epoch is the map's own), and at the
// end the map's grids equal those of a reference server that fused the same frames once each.
//
// The comparison: frames go one at a time, each acknowledged before the next; a frame whose
// answer was lost to the kill is resent only when the restarted server has not fused it (its
// journal record is written before fusion, so it may have). Then the fused frames are exactly
// 0..n-1 in order, and the TSDF, weight and colour grids must match bit for bit. Labels are
// checked by class and count (a label replayed after more frames may cover more voxels).
//
// PAINTBRUSH_KILL_RESTARTS sets how many kills (5 by default; the `long` run uses 20).
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "common/options.h"
#include "server/map_server.h"
#include "tests/integration/loopback_fixture.h"
#include "tests/integration/room_script.h"

namespace paintbrush::testing {
namespace {

constexpr int kDomain = 180;
constexpr int kMaxFrames = 5000;  // more than a run sends

int KillRestarts() {
  const char* env = std::getenv("PAINTBRUSH_KILL_RESTARTS");
  return env != nullptr ? std::max(1, std::atoi(env)) : 5;
}

std::string ServerConfig(const std::string& map_dir) {
  return "map { voxel_size_m: 0.05 num_threads: 2 }\n"
         "max_frames_per_s_per_client: 0\n"
         "mesh { enabled: false }\n"
         "persist { map_dir: \"" +
         map_dir + "\" snapshot_period_s: 0.5 journal_sync_ms: 20 }\n";
}

// The commands of the script, after frame i (none for most frames).
std::vector<proto::Command> CommandsAfter(int i) {
  std::vector<proto::Command> out;
  if (i % 8 == 4) {
    const uint64_t id = static_cast<uint64_t>(i / 8 + 1);
    out.push_back(ScriptRoomStroke(id, i, 30 + 10 * static_cast<int>(id % 8)));
    out.push_back(ScriptRoomLabel(id));
  }
  if (i == 10) {
    proto::Command mode;
    mode.mutable_mode()->set_mode(proto::TRAIN);
    out.push_back(mode);
  }
  if (i == 20) {
    proto::Command view;
    view.mutable_view()->set_content(proto::VIEW_CONTENT_LABELS);
    out.push_back(view);
  }
  return out;
}

class PersistKillTest : public ::testing::Test {
 protected:
  void StartServer() {
    server_ = testing::StartServer(kDomain, "persist_kill", ServerConfig(map_dir_), 120);
    service_ = Connect(kDomain, "session-kill", "mapper");
    ASSERT_NE(service_, nullptr);
    service_->set_reply_timeout_s(3.0 * kTimeScale);
  }

  proto::ServerStats Stats() {
    Result<proto::ServerStats> stats = service_->GetStats();
    EXPECT_TRUE(stats.ok()) << stats.status().ToString();
    return stats.ok() ? *stats : proto::ServerStats{};
  }

  // Everything acknowledged so far is in the restarted server.
  void ExpectAcknowledgedPresent(const proto::ServerStats& stats) {
    EXPECT_GE(stats.frames_fused(), static_cast<uint64_t>(frames_acked_));
    EXPECT_GE(stats.strokes_received(), strokes_acked_);
    std::set<std::string> classes;
    for (const proto::ClassInfo& c : stats.classes()) classes.insert(c.name());
    for (const std::string& name : classes_acked_) EXPECT_EQ(classes.count(name), 1u) << name;
    if (!classes_acked_.empty()) {
      EXPECT_GT(stats.voxels_user_labelled(), 0u);
    }
    if (mode_acked_) {
      EXPECT_EQ(stats.semantic_mode(), proto::TRAIN);
    }
  }

  // Sends frame i and its commands; false when the server stopped answering.
  bool Step(int i) {
    if (frames_acked_ <= i) {
      const FrameReply reply = service_->SubmitFrame(ScriptRoomFrame(i));
      if (!reply.status.ok()) return false;
      frames_acked_ = i + 1;
    }
    const std::vector<proto::Command> commands = CommandsAfter(i);
    for (size_t c = commands_acked_at_frame_ == i ? commands_acked_ : 0; c < commands.size(); ++c) {
      if (!service_->SendCommand(commands[c]).ok()) return false;
      commands_acked_at_frame_ = i;
      commands_acked_ = c + 1;
      if (commands[c].has_stroke()) ++strokes_acked_;
      if (commands[c].has_label()) classes_acked_.insert(commands[c].label().class_name());
      if (commands[c].has_mode()) mode_acked_ = true;
    }
    return true;
  }

  const std::string map_dir_ = TempPath("persist_kill_map");
  std::unique_ptr<ChildProcess> server_;
  std::unique_ptr<RemoteMapService> service_;
  int frames_acked_ = 0;
  int commands_acked_at_frame_ = -1;
  size_t commands_acked_ = 0;
  uint64_t strokes_acked_ = 0;
  std::set<std::string> classes_acked_;
  bool mode_acked_ = false;
};

TEST_F(PersistKillTest, KilledServerComesBackWithEverythingAcknowledged) {
  std::filesystem::remove_all(map_dir_);
  const int kills = KillRestarts();
  std::mt19937 rng(26);
  StartServer();
  ASSERT_NE(service_, nullptr);
  const uint64_t epoch = Stats().map_epoch();
  ASSERT_NE(epoch, 0u);
  int frame = 0;
  for (int kill = 0; kill < kills; ++kill) {
    // A random point of the session: a few frames, then SIGKILL from another thread while the
    // client is sending.
    const int delay_ms = std::uniform_int_distribution<int>(50, 600)(rng);
    std::thread killer([&] {
      std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      server_->Signal(SIGKILL);
    });
    bool failed = false;
    while (!failed && frame < kMaxFrames) {
      if (Step(frame)) {
        ++frame;
      } else {
        failed = true;
      }
    }
    killer.join();
    server_->Wait(10);
    EXPECT_TRUE(failed);  // the client noticed: its call failed
    service_.reset();
    StartServer();
    ASSERT_NE(service_, nullptr);
    const proto::ServerStats stats = Stats();
    EXPECT_EQ(stats.map_epoch(), epoch) << "the map is the same, so is its epoch";
    ExpectAcknowledgedPresent(stats);
    // No more than the frames sent (the last may have been fused without its answer).
    EXPECT_LE(stats.frames_fused(), static_cast<uint64_t>(frame + 1));
    // A frame journaled but not acknowledged is not sent again.
    frames_acked_ = std::max<int>(frames_acked_, static_cast<int>(stats.frames_fused()));
    // Frame `frame` may be done with some of its commands left: Step() goes on from there.
    if (frames_acked_ > frame + 1) frame = frames_acked_ - 1;
  }
  const int frames = frame + 5;
  for (int i = frame; i < frames; ++i) ASSERT_TRUE(Step(i));
  const proto::ServerStats stats = Stats();
  ASSERT_EQ(stats.frames_fused(), static_cast<uint64_t>(frames));
  ExpectAcknowledgedPresent(stats);
  server_->Signal(SIGTERM);
  ASSERT_EQ(server_->Wait(30), 0);
  proto::ServerStats final_stats;
  ASSERT_TRUE(MergeOptionsFile(TempPath("persist_kill.stats.txt"), &final_stats).ok());

  // The reference: the same frames, once each, in one server that never stopped.
  proto::ServerOptions options = server::DefaultServerOptions();
  ASSERT_TRUE(MergeOptionsText(ServerConfig(""), "reference", &options).ok());
  server::MapServer reference(options);
  for (int i = 0; i < frames; ++i) {
    ASSERT_TRUE(reference.SubmitFrame({"session-kill", "mapper"}, ScriptRoomFrame(i)).status.ok());
  }
  EXPECT_EQ(final_stats.map_checksum(), reference.MapChecksums().first);
}

}  // namespace
}  // namespace paintbrush::testing
