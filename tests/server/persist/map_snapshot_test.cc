// Snapshots of the map's grids and the semantic state: what is restored equals what was saved,
// voxel for voxel and prediction for prediction.
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "client/sim/room_sequence.h"
#include "proto/persist.pb.h"
#include "server/map/tsdf_map.h"
#include "server/semantics/forest_serial.h"

namespace paintbrush {
namespace {

map::TsdfMapOptions MapOptions() {
  map::TsdfMapOptions options;
  options.voxel_size_m = 0.05;
  options.num_threads = 2;
  return options;
}

void FuseRoom(map::TsdfMap* map, int first, int count) {
  client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 130), 3);
  for (int i = first; i < first + count; ++i) {
    Result<RgbdFrame> frame = room.Frame(static_cast<uint64_t>(i));
    ASSERT_TRUE(frame.ok());
    map->Fuse(*frame);
  }
}

// Every block of `from` copied, encoded and restored into `to`.
void CopyAllBlocks(const map::TsdfMap& from, map::TsdfMap* to) {
  for (uint64_t key : from.SnapshotBlockKeys()) {
    std::shared_ptr<const map::TsdfMap::BlockCopy> copy = from.CopyBlockForSnapshot(key);
    ASSERT_NE(copy, nullptr);
    Result<std::string> bytes = map::TsdfMap::EncodeBlockCopy(*copy);
    ASSERT_TRUE(bytes.ok()) << bytes.status().ToString();
    const Status s = to->RestoreBlock(key, *bytes, "test block");
    ASSERT_TRUE(s.ok()) << s.ToString();
  }
}

TEST(MapSnapshotTest, RestoredGridsEqualTheSavedOnesVoxelForVoxel) {
  map::TsdfMap map(MapOptions());
  FuseRoom(&map, 0, 10);
  std::vector<std::pair<map::VoxelKey, map::VoxelLabel>> labels;
  for (const map::SurfaceVoxel& v : map.SurfaceVoxels(500)) {
    labels.emplace_back(v.key, map::VoxelLabel{3, map::Provenance::kUser});
  }
  ASSERT_GT(map.WriteLabels(labels), 100u);
  ASSERT_GT(map.SnapshotBlockKeys().size(), 0u);

  map::TsdfMap restored(MapOptions());
  CopyAllBlocks(map, &restored);
  EXPECT_EQ(restored.ContentChecksums(), map.ContentChecksums());
  EXPECT_EQ(restored.Stats().active_voxels, map.Stats().active_voxels);
  EXPECT_EQ(restored.CountLabels().labelled(), map.CountLabels().labelled());
  // The restored map renders and fuses as the original: the same next frames give the same map.
  FuseRoom(&map, 10, 3);
  FuseRoom(&restored, 10, 3);
  EXPECT_EQ(restored.ContentChecksums(), map.ContentChecksums());
  // And a different map does not compare equal (the checksum sees a change).
  FuseRoom(&restored, 13, 1);
  EXPECT_NE(restored.ContentChecksums().first, map.ContentChecksums().first);
}

TEST(MapSnapshotTest, PagedBlocksAreSavedFromTheirPageFiles) {
  map::TsdfMapOptions options = MapOptions();
  options.max_resident_mib = 0.5;  // pages blocks out while fusing
  map::TsdfMap map(options);
  FuseRoom(&map, 0, 10);
  const Eigen::Vector3d far_W(1000, 1000, 1000);
  ASSERT_TRUE(map.EnforceResidentCap(std::span(&far_W, 1), 1.0).ok());
  ASSERT_GT(map.Paging().paged_blocks, 0u);
  map::TsdfMap restored(MapOptions());
  CopyAllBlocks(map, &restored);
  // Everything back in the original, then the two must agree.
  ASSERT_TRUE(map.PageInNear(Eigen::Vector3d::Zero(), 1e6).ok());
  EXPECT_EQ(restored.ContentChecksums(), map.ContentChecksums());
}

TEST(MapSnapshotTest, CorruptBlockFileIsRefusedAndChangesNothing) {
  map::TsdfMap map(MapOptions());
  FuseRoom(&map, 0, 4);
  const uint64_t key = map.SnapshotBlockKeys().front();
  Result<std::string> bytes = map::TsdfMap::EncodeBlockCopy(*map.CopyBlockForSnapshot(key));
  ASSERT_TRUE(bytes.ok());
  std::string damaged = *bytes;
  damaged[damaged.size() / 2] ^= 0x10;
  map::TsdfMap restored(MapOptions());
  const Status s = restored.RestoreBlock(key, damaged, "block file X");
  EXPECT_EQ(s.code(), StatusCode::kUnparsablePayload);
  EXPECT_NE(s.message().find("block file X"), std::string::npos);
  EXPECT_EQ(restored.Stats().active_voxels, 0u);
}

TEST(MapSnapshotTest, HeldBlocksTakeNoFusionUntilReleased) {
  map::TsdfMap map(MapOptions());
  FuseRoom(&map, 0, 4);
  const std::vector<uint64_t> keys = map.SnapshotBlockKeys();
  const auto before = map.ContentChecksums();
  map.HoldBlocks(keys, true);
  FuseRoom(&map, 4, 2);
  // Fusion may add blocks nobody held, but none of the held ones changed.
  map::TsdfMap held_only(MapOptions());
  for (uint64_t key : keys) {
    ASSERT_TRUE(
        held_only
            .RestoreBlock(key, *map::TsdfMap::EncodeBlockCopy(*map.CopyBlockForSnapshot(key)), "b")
            .ok());
  }
  EXPECT_EQ(held_only.ContentChecksums(), before);
  map.HoldBlocks(keys, false);
  FuseRoom(&map, 6, 1);
  EXPECT_NE(map.ContentChecksums().first, before.first);
}

semantics::ForestModel TrainedForest(semantics::ExampleStore* store) {
  semantics::StreamingForestOptions options;
  options.num_trees = 4;
  semantics::StreamingForest forest(options, 6);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0, 0.3f);
  for (int i = 0; i < 600; ++i) {
    const semantics::ClassId label = static_cast<semantics::ClassId>(1 + i % 3);
    float f[6];
    for (int d = 0; d < 6; ++d) f[d] = noise(rng) + (d == label ? 1.5f : 0.f);
    forest.AddExample(f, label);
    store->Add(map::VoxelKey{i, -i, 2 * i}, f, label);
  }
  for (int i = 0; i < 20; ++i) forest.Update();
  return forest.Snapshot();
}

TEST(SemanticSnapshotTest, ForestAndExamplesRoundTrip) {
  semantics::ExampleStore store(6, 4096);
  const semantics::ForestModel model = TrainedForest(&store);
  proto::ServerState state;
  model.ToProto(state.mutable_forest());
  semantics::ExamplesToProto(store, state.mutable_examples());
  proto::ServerState parsed;
  ASSERT_TRUE(parsed.ParseFromString(state.SerializeAsString()));

  Result<semantics::ForestModel> back = semantics::ForestModel::FromProto(parsed.forest());
  ASSERT_TRUE(back.ok());
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> any(-1, 3);
  std::vector<float> rows(200 * 6);
  for (float& v : rows) v = any(rng);
  EXPECT_EQ(back->Predict(rows.data(), 200), model.Predict(rows.data(), 200));

  semantics::ExampleStore restored(6, 4096);
  ASSERT_TRUE(semantics::ExamplesFromProto(parsed.examples(), &restored).ok());
  EXPECT_EQ(restored.size(), store.size());
  for (semantics::ClassId c = 1; c <= 3; ++c)
    EXPECT_EQ(restored.size_of_class(c), store.size_of_class(c));
  std::vector<map::VoxelKey> k1, k2;
  std::vector<float> f1, f2;
  std::vector<semantics::ClassId> l1, l2;
  store.Export(&k1, &f1, &l1);
  restored.Export(&k2, &f2, &l2);
  EXPECT_EQ(f1, f2);
  EXPECT_EQ(l1, l2);
  EXPECT_TRUE(restored.Remove(map::VoxelKey{3, -3, 6}));  // keys came back too

  semantics::ExampleStore wrong(5, 4096);
  EXPECT_EQ(semantics::ExamplesFromProto(parsed.examples(), &wrong).code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(wrong.size(), 0u);
}

TEST(SemanticSnapshotTest, ClassTableKeepsIdsColoursAndMergedGaps) {
  semantics::ClassTable table(255);
  ASSERT_TRUE(table.FindOrCreate("tree").ok());
  ASSERT_TRUE(table.FindOrCreate("three").ok());
  ASSERT_TRUE(table.FindOrCreate("bin").ok());
  ASSERT_TRUE(table.SetColour(3, semantics::Rgb8{1, 2, 3}).ok());
  ASSERT_TRUE(table.Merge(2, 1).ok());
  proto::ServerState state;
  semantics::ClassesToProto(table, state.mutable_classes());
  Result<semantics::ClassTable> back = semantics::ClassesFromProto(state.classes(), 255);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->created(), 3);
  EXPECT_EQ(back->Get(2), nullptr);
  ASSERT_NE(back->Get(3), nullptr);
  EXPECT_EQ(back->Get(3)->name, "bin");
  EXPECT_EQ(back->Get(3)->colour, (semantics::Rgb8{1, 2, 3}));
  EXPECT_EQ(*back->Find("tree"), 1);
  EXPECT_FALSE(back->Find("three").ok());
  // The next class gets the next id, as in the original.
  EXPECT_EQ(*back->FindOrCreate("road"), 4);
  // A table out of order is refused.
  std::swap(*state.mutable_classes(0), *state.mutable_classes(2));
  EXPECT_EQ(semantics::ClassesFromProto(state.classes(), 255).status().code(),
            StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush
