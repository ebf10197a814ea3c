// The background mesher's policy against exact truth: a block that changes again before it is
// sent is sent once, blocks near a member go first and far ones still follow, a block that lost
// its surface is sent empty only if viewers hold a mesh of it, one meshed again to the same
// bytes is not sent again, and far blocks go coarse while they change and full once settled.
#include "server/mesh/mesh_streamer.h"

#include <algorithm>
#include <chrono>
#include <mutex>
#include <set>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush::mesh {
namespace {

constexpr double kVoxel = 0.04;
constexpr int kBlockVoxels = 8;

// A block's samples: a horizontal plane through the middle of the block, `lift` voxels higher
// (or no surface).
map::BlockSamples PlaneSamples(const Eigen::Vector3i& block, bool surface, double lift = 0) {
  map::BlockSamples s;
  s.block = block;
  s.block_voxels = kBlockVoxels;
  s.voxel_size_m = kVoxel;
  const int dim = s.dim();
  const size_t count = static_cast<size_t>(dim) * dim * dim;
  s.sdf_m.assign(count, 0);
  s.weight.assign(count, 4);
  s.colour.assign(count, 0x808080);
  s.class_id.assign(count, 0);
  s.observed = count;
  const double plane_z = (block.z() * kBlockVoxels + kBlockVoxels / 2 + 0.3 + lift) * kVoxel;
  for (int x = 0; x < dim; ++x)
    for (int y = 0; y < dim; ++y)
      for (int z = 0; z < dim; ++z) {
        const double z_m = (s.first_sample().z() + z) * kVoxel;
        s.sdf_m[s.Index(x, y, z)] =
            surface ? static_cast<float>(std::clamp(z_m - plane_z, -0.1, 0.1)) : 0.1f;
      }
  return s;
}

// Blocks holding planes (or no surface) as the streamer's hooks see them; records what was
// published, in order.
struct PlaneMap {
  std::mutex mutex;
  std::vector<DirtyBlock> changes;  // handed out on the next take
  std::vector<Eigen::Vector3d> members_W;
  std::set<Eigen::Vector3i, BlockLess> without_surface;
  double lift = 0;  // of every block's plane, voxels
  std::vector<EncodedBlock> published;
  std::vector<std::chrono::steady_clock::time_point> published_at;

  MeshStreamerHooks Hooks() {
    MeshStreamerHooks hooks;
    hooks.take_dirty = [this] {
      std::lock_guard lock(mutex);
      return std::exchange(changes, {});
    };
    hooks.sample = [this](const std::vector<Eigen::Vector3i>& blocks) {
      std::lock_guard lock(mutex);
      std::vector<map::BlockSamples> out;
      for (const Eigen::Vector3i& b : blocks)
        out.push_back(PlaneSamples(b, !without_surface.count(b), lift));
      return out;
    };
    hooks.member_positions = [this] {
      std::lock_guard lock(mutex);
      return members_W;
    };
    hooks.publish = [this](const EncodedBlock& block) {
      std::lock_guard lock(mutex);
      published.push_back(block);
      published_at.push_back(std::chrono::steady_clock::now());
    };
    return hooks;
  }
};

MeshStreamerOptions SlowOptions() {
  MeshStreamerOptions options;
  options.block_voxels = kBlockVoxels;
  options.voxel_size_m = kVoxel;
  options.max_blocks_per_s = 10;  // one block per 100 ms period
  options.period_ms = 100;
  options.nice = 0;
  return options;
}

TEST(MeshStreamer, ABlockChangedAgainBeforeItIsSentIsSentOnce) {
  PlaneMap side;
  side.changes = {{{0, 0, 0}, 300}, {{0, 0, 0}, 100}, {{1, 0, 0}, 200}, {{0, 0, 0}, 500}};
  MeshStreamerOptions options = SlowOptions();
  options.max_blocks_per_s = 1000;
  MeshStreamer streamer(options, side.Hooks());
  ASSERT_TRUE(streamer.WaitIdle(20));
  const MeshStreamerStats stats = streamer.Stats();
  EXPECT_EQ(stats.blocks_taken, 4u);
  EXPECT_EQ(stats.changes_merged, 2u);
  EXPECT_EQ(stats.blocks_sent, 2u);
  std::lock_guard lock(side.mutex);
  ASSERT_EQ(side.published.size(), 2u);
  for (const EncodedBlock& b : side.published) {
    EXPECT_FALSE(b.draco.empty());
    // Its latency counts from its first unsent change.
    EXPECT_EQ(b.changed_ns, b.block == Eigen::Vector3i(0, 0, 0) ? 100 : 200);
  }
}

TEST(MeshStreamer, BlocksNearAMemberGoFirstAndFarOnesFollow) {
  PlaneMap side;
  constexpr int kBlocks = 6;
  for (int i = 0; i < kBlocks; ++i) side.changes.push_back({{i, 0, 0}, 1000});
  // The member stands in the last block; one block per period is meshed.
  side.members_W = {Eigen::Vector3d((kBlocks - 0.5) * kBlockVoxels * kVoxel, 0.16, 0.16)};
  MeshStreamerOptions options = SlowOptions();
  options.far_delay_ms_per_m = 1000;
  MeshStreamer streamer(options, side.Hooks());
  ASSERT_TRUE(streamer.WaitIdle(30));
  std::lock_guard lock(side.mutex);
  ASSERT_EQ(side.published.size(), static_cast<size_t>(kBlocks));
  for (int i = 0; i < kBlocks; ++i) EXPECT_EQ(side.published[i].block.x(), kBlocks - 1 - i);
}

TEST(MeshStreamer, ABlockThatLostItsSurfaceIsClearedOnlyIfItWasSent) {
  PlaneMap side;
  side.without_surface = {{5, 5, 5}};
  side.changes = {{{0, 0, 0}, 1}, {{5, 5, 5}, 1}};
  MeshStreamerOptions options = SlowOptions();
  options.max_blocks_per_s = 1000;
  MeshStreamer streamer(options, side.Hooks());
  ASSERT_TRUE(streamer.WaitIdle(20));
  {
    std::lock_guard lock(side.mutex);
    ASSERT_EQ(side.published.size(), 1u);  // the block never meshed is not sent empty
    side.without_surface.insert({0, 0, 0});
    side.changes = {{{0, 0, 0}, 2}};
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  std::lock_guard lock(side.mutex);
  ASSERT_EQ(side.published.size(), 2u);
  EXPECT_EQ(side.published[1].block, Eigen::Vector3i(0, 0, 0));
  EXPECT_TRUE(side.published[1].draco.empty());
}

TEST(MeshStreamer, ABlockIsMeshedAgainAtMostEveryMinResendMs) {
  PlaneMap side;
  side.changes = {{{0, 0, 0}, 1}};
  MeshStreamerOptions options = SlowOptions();
  options.max_blocks_per_s = 1000;
  options.min_resend_ms = 400;
  MeshStreamer streamer(options, side.Hooks());
  ASSERT_TRUE(streamer.WaitIdle(20));
  {
    std::lock_guard lock(side.mutex);
    ASSERT_EQ(side.published.size(), 1u);
    side.changes = {{{0, 0, 0}, 2}};  // changed again at once
    side.lift = 1;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  {
    std::lock_guard lock(side.mutex);
    side.changes = {{{0, 0, 0}, 3}};  // and again: both go out as one
    side.lift = 2;
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  std::lock_guard lock(side.mutex);
  ASSERT_EQ(side.published.size(), 2u);
  EXPECT_EQ(side.published[1].changed_ns, 2);
  EXPECT_GE(side.published_at[1] - side.published_at[0], std::chrono::milliseconds(400));
}

TEST(MeshStreamer, ABlockMeshedAgainToTheSameBytesIsNotResent) {
  PlaneMap side;
  side.changes = {{{0, 0, 0}, 1}, {{1, 0, 0}, 1}};
  MeshStreamerOptions options = SlowOptions();
  options.max_blocks_per_s = 1000;
  options.min_resend_ms = 0;
  MeshStreamer streamer(options, side.Hooks());
  ASSERT_TRUE(streamer.WaitIdle(20));
  {
    std::lock_guard lock(side.mutex);
    ASSERT_EQ(side.published.size(), 2u);
    side.changes = {{{0, 0, 0}, 2}, {{1, 0, 0}, 2}};  // marked, but the samples are the same
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  {
    std::lock_guard lock(side.mutex);
    EXPECT_EQ(side.published.size(), 2u);
    side.lift = 0.5;  // now the surface moved
    side.changes = {{{0, 0, 0}, 3}};
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  EXPECT_EQ(streamer.Stats().unchanged, 2u);
  std::lock_guard lock(side.mutex);
  ASSERT_EQ(side.published.size(), 3u);
  EXPECT_EQ(side.published[2].block, Eigen::Vector3i(0, 0, 0));
  EXPECT_EQ(side.published[2].changed_ns, 3);
}

TEST(MeshStreamer, FarBlocksGoCoarseWhileTheyChangeAndFullOnceSettled) {
  PlaneMap side;
  // The member stands in block 0; block 20 is 6.4 m away.
  side.members_W = {Eigen::Vector3d(0.16, 0.16, 0.16)};
  side.changes = {{{0, 0, 0}, 1}, {{20, 0, 0}, 1}};
  MeshStreamerOptions options = SlowOptions();
  options.max_blocks_per_s = 1000;
  options.min_resend_ms = 0;
  options.live_near_m = 3;
  options.settle_ms = 300;
  MeshStreamer streamer(options, side.Hooks());
  for (int wait = 0; wait < 500; ++wait) {  // both sent once
    {
      std::lock_guard lock(side.mutex);
      if (side.published.size() >= 2) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  {
    std::lock_guard lock(side.mutex);
    ASSERT_EQ(side.published.size(), 2u);
    side.lift = 1;  // the far block changes again before it settles: coarse again
    side.changes = {{{20, 0, 0}, 2}};
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  const MeshStreamerStats stats = streamer.Stats();
  EXPECT_EQ(stats.coarse_sent, 2u);
  EXPECT_EQ(stats.refined, 1u);
  std::lock_guard lock(side.mutex);
  std::vector<EncodedBlock> far;
  for (const EncodedBlock& b : side.published) {
    if (b.block.x() == 0) {
      EXPECT_EQ(b.lod, 0);
    } else {
      far.push_back(b);
    }
    EXPECT_FALSE(b.draco.empty());
    EXPECT_EQ(b.block_voxels, kBlockVoxels);
    EXPECT_DOUBLE_EQ(b.voxel_size_m, kVoxel);
  }
  ASSERT_EQ(far.size(), 3u);
  EXPECT_EQ(far[0].lod, 1);
  EXPECT_EQ(far[0].changed_ns, 1);
  EXPECT_EQ(far[1].lod, 1);
  EXPECT_EQ(far[1].changed_ns, 2);
  // Settled: at full detail, and no change of the map (no latency to count).
  EXPECT_EQ(far[2].lod, 0);
  EXPECT_EQ(far[2].changed_ns, 0);
  ASSERT_EQ(side.published_at.size(), side.published.size());
  EXPECT_GE(side.published_at.back() - side.published_at[side.published.size() - 2],
            std::chrono::milliseconds(300));
}

TEST(MeshStreamerOptions, OutOfRangeValuesNameTheirField) {
  MeshStreamerOptions options;
  EXPECT_TRUE(options.Validate().ok());
  options.max_cpu_fraction = 0;
  EXPECT_NE(options.Validate().message().find("max_cpu_fraction"), std::string::npos);
  options = MeshStreamerOptions{};
  options.nice = 20;
  EXPECT_NE(options.Validate().message().find("nice"), std::string::npos);
  options = MeshStreamerOptions{};
  options.sample_batch = 0;
  EXPECT_NE(options.Validate().message().find("sample_batch"), std::string::npos);
  options = MeshStreamerOptions{};
  options.min_resend_ms = -1;
  EXPECT_NE(options.Validate().message().find("min_resend_ms"), std::string::npos);
  options = MeshStreamerOptions{};
  options.live_far_lod = 5;
  EXPECT_NE(options.Validate().message().find("live_far_lod"), std::string::npos);
  options = MeshStreamerOptions{};
  options.live_near_m = -1;
  EXPECT_NE(options.Validate().message().find("live_near_m"), std::string::npos);
  options = MeshStreamerOptions{};
  options.settle_ms = -1;
  EXPECT_NE(options.Validate().message().find("settle_ms"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::mesh
