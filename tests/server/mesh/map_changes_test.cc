// What reaches the viewers' mesh from the real map: a label written on the surface marks its
// leaf dirty (so viewers see class changes), and a block paged out to disk before it is meshed
// is sent neither empty nor stale, but meshed once it is back; blocks the map rules out before
// copying them hold no surface.
#include <chrono>
#include <filesystem>
#include <mutex>
#include <set>
#include <thread>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "server/map/tsdf_map.h"
#include "server/mesh/mesh_streamer.h"
#include "tests/server/map/fused_plane.h"

namespace paintbrush::mesh {
namespace {

constexpr int kBlockVoxels = 32;

// The plane's centre as a voxel key.
map::VoxelKey PlaneCentre(const map::testing::FusedPlane& plane) {
  const Eigen::Vector3d p_W = plane.offset * plane.n;  // the plane's point nearest the origin
  const Eigen::Vector3i v = (p_W / plane.map.options().voxel_size_m).array().round().cast<int>();
  return {v.x(), v.y(), v.z()};
}

TEST(MapChanges, ALabelWrittenOnTheSurfaceMarksItsLeafDirty) {
  map::testing::FusedPlane plane;
  plane.map.TakeDirtyLeaves();
  const map::VoxelKey key = PlaneCentre(plane);
  const std::pair<map::VoxelKey, map::VoxelLabel> label{key, {3, map::Provenance::kUser}};
  ASSERT_EQ(plane.map.WriteLabels({&label, 1}), 1u);
  const std::vector<Eigen::Vector3i> dirty = plane.map.TakeDirtyLeaves();
  const Eigen::Vector3i leaf(key.x & ~7, key.y & ~7, key.z & ~7);
  ASSERT_EQ(dirty.size(), 1u);
  EXPECT_EQ(dirty[0], leaf);
  // A label that does not win (a prediction over the user's) changes nothing and marks nothing.
  const std::pair<map::VoxelKey, map::VoxelLabel> weaker{key, {4, map::Provenance::kPredicted}};
  EXPECT_EQ(plane.map.WriteLabels({&weaker, 1}), 0u);
  EXPECT_TRUE(plane.map.TakeDirtyLeaves().empty());
}

// The mesher's test rules out only blocks whose mesh is empty: every block around a fused plane
// (the plane's, those in its truncation band, those beside it) sampled with and without it.
TEST(MapChanges, BlocksRuledOutBeforeCopyingHoldNoSurface) {
  map::testing::FusedPlane plane;
  std::set<std::tuple<int, int, int>> near;
  for (const Eigen::Vector3i& leaf : plane.map.TakeDirtyLeaves()) {
    const Eigen::Vector3i b = map::BlockOfVoxel(leaf, kBlockVoxels);
    for (int dx = -1; dx <= 1; ++dx)
      for (int dy = -1; dy <= 1; ++dy)
        for (int dz = -1; dz <= 1; ++dz) near.insert({b.x() + dx, b.y() + dy, b.z() + dz});
  }
  const MeshingOptions meshing;
  const map::SurfaceTest test{0.5 * meshing.max_jump_voxels * plane.map.options().voxel_size_m,
                              meshing.min_weight};
  size_t ruled_out = 0, with_surface = 0;
  for (const auto& [x, y, z] : near) {
    const map::BlockSamples whole = plane.map.SampleBlock({x, y, z}, kBlockVoxels);
    const map::BlockSamples tested = plane.map.SampleBlock({x, y, z}, kBlockVoxels, test);
    const BlockMesh mesh = MeshBlock(whole, meshing);
    if (tested.surface_ruled_out) {
      ++ruled_out;
      EXPECT_TRUE(mesh.empty()) << x << " " << y << " " << z;
      EXPECT_TRUE(MeshBlock(tested, meshing).empty());
      continue;
    }
    with_surface += !mesh.empty();
    const BlockMesh same = MeshBlock(tested, meshing);
    EXPECT_EQ(same.positions_W, mesh.positions_W);
    EXPECT_EQ(same.class_id, mesh.class_id);
    EXPECT_EQ(same.faces, mesh.faces);
  }
  EXPECT_GT(with_surface, 4u);
  EXPECT_GT(ruled_out, 4u);
}

TEST(MapChanges, APagedOutBlockIsNotSentEmptyAndIsMeshedWhenBack) {
  const std::string dir = ::testing::TempDir() + "/map_changes_pages";
  std::filesystem::remove_all(dir);
  map::TsdfMapOptions options;
  options.max_resident_mib = 0.001;  // everything not kept pages out
  options.page_dir = dir;
  map::testing::FusedPlane plane;
  map::TsdfMap map(options);
  for (int i = 0; i < 3; ++i) {
    const Eigen::Isometry3d T_W_C =
        map::testing::PoseAt(Eigen::Vector3d(0.05 * i, 0.0, 0.0), 0.03 * i);
    map.Fuse(map::testing::PlaneFrame(map::testing::Camera320(), T_W_C, plane.n, plane.offset,
                                      {40, 120, 200}, {40, 120, 200}, 0));
  }
  std::vector<DirtyBlock> dirty;
  for (const Eigen::Vector3i& leaf : map.TakeDirtyLeaves())
    dirty.push_back({map::BlockOfVoxel(leaf, kBlockVoxels), 1});
  const Eigen::Vector3d far_W(1000, 0, 0);
  ASSERT_TRUE(map.EnforceResidentCap({&far_W, 1}, 1.0).ok());
  ASSERT_GT(map.Paging().paged_blocks, 0u);

  std::mutex map_mutex, out_mutex;  // the map's lock, as the server's
  std::vector<EncodedBlock> published;
  MeshStreamerHooks hooks;
  hooks.take_dirty = [&] { return std::exchange(dirty, {}); };
  hooks.sample = [&](const std::vector<Eigen::Vector3i>& blocks) {
    std::lock_guard lock(map_mutex);
    std::vector<map::BlockSamples> out;
    for (const Eigen::Vector3i& b : blocks) out.push_back(map.SampleBlock(b, kBlockVoxels));
    return out;
  };
  hooks.member_positions = [] { return std::vector<Eigen::Vector3d>{}; };
  hooks.publish = [&](const EncodedBlock& b) {
    std::lock_guard lock(out_mutex);
    published.push_back(b);
  };
  MeshStreamerOptions streamer_options;
  streamer_options.block_voxels = kBlockVoxels;
  MeshStreamer streamer(streamer_options, hooks);
  ASSERT_TRUE(streamer.WaitIdle(20));
  {
    std::lock_guard lock(out_mutex);
    EXPECT_TRUE(published.empty());  // on disk: nothing sent, neither empty nor a stale mesh
  }
  EXPECT_GT(streamer.Stats().paged_skips, 0u);
  {
    std::lock_guard lock(map_mutex);
    ASSERT_TRUE(map.PageInNear(Eigen::Vector3d(0, 0, 2.5), 100).ok());
    ASSERT_EQ(map.Paging().paged_blocks, 0u);
  }
  // The retry (once a second) meshes them from the resident map.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (std::chrono::steady_clock::now() < deadline) {
    {
      std::lock_guard lock(out_mutex);
      if (!published.empty()) break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(streamer.WaitIdle(20));
  std::lock_guard lock(out_mutex);
  ASSERT_FALSE(published.empty());
  for (const EncodedBlock& b : published) EXPECT_FALSE(b.draco.empty());
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace paintbrush::mesh
