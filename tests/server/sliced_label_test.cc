// A long label runs in slices: the stroke's surface voxels are found a few points at a time under
// shared access and labelled a slice at a time under exclusive access, so that no slice holds the
// map long. The result is exactly the surface voxels within the brush of any point.
#include <set>

#include <gtest/gtest.h>

#include "server/semantic_mapper.h"
#include "tests/server/map/fused_plane.h"

namespace paintbrush {
namespace {

using semantics::Provenance;
using semantics::VoxelKey;

// A zigzag of points over the fused plane (on it: the plane's points along its own rows).
semantics::Stroke ZigzagOn(const map::testing::FusedPlane& plane, float radius_m) {
  semantics::Stroke stroke{1, {}, radius_m};
  for (int i = 0; i < 40; ++i) {
    const double x = -0.8 + 0.04 * i, y = (i % 10 < 5 ? 0.03 : -0.03) * (i % 5);
    // On the plane n·p = offset: solve for z.
    const double z = (plane.offset - plane.n.x() * x - plane.n.y() * y) / plane.n.z();
    stroke.points_W.emplace_back(static_cast<float>(x), static_cast<float>(y),
                                 static_cast<float>(z));
  }
  return stroke;
}

// The surface voxels whose centres lie within the brush of a point: the truth.
std::set<VoxelKey> VoxelsWithinBrush(const map::TsdfMap& map, const semantics::Stroke& stroke) {
  std::set<VoxelKey> truth;
  for (const map::SurfaceVoxel& v : map.SurfaceVoxels(SIZE_MAX)) {
    for (const Eigen::Vector3f& p : stroke.points_W) {
      if ((v.centre_W - p).norm() <= stroke.brush_radius_m) {
        truth.insert(v.key);
        break;
      }
    }
  }
  return truth;
}

TEST(SlicedLabelTest, SlicesLabelExactlyTheBrushedSurfaceAndEachWriteStaysWithinItsBudget) {
  map::testing::FusedPlane plane;
  SemanticMapperOptions options;
  options.trainer.run_thread = false;
  std::unique_ptr<SemanticMapper> mapper = SemanticMapper::Create(&plane.map, options).value();
  const semantics::Stroke stroke = ZigzagOn(plane, 0.2f);
  const std::set<VoxelKey> truth = VoxelsWithinBrush(plane.map, stroke);
  ASSERT_GT(truth.size(), 400u);

  int reads = 0, writes = 0;
  uint64_t largest_write = 0;
  SlicedMapAccess access;
  access.read = [&](const std::function<void()>& fn) {
    ++reads;
    fn();
  };
  access.write = [&](const std::function<void()>& fn) {
    ++writes;
    const uint64_t before = plane.map.CountLabels().labelled();
    fn();
    largest_write = std::max(largest_write, plane.map.CountLabels().labelled() - before);
  };
  access.visits_per_read = 4000;  // a brush of 0.2 m visits 11^3 voxels: 3 points a slice
  access.labels_per_write = 100;
  access.examples_per_read = 50;
  const Result<semantics::LabelCommandResult> result = mapper->ApplyStroke(stroke, "road", access);
  ASSERT_TRUE(result.ok()) << result.status().ToString();

  EXPECT_EQ(std::set<VoxelKey>(result->voxels.begin(), result->voxels.end()), truth);
  EXPECT_EQ(result->voxels.size(), truth.size());  // unique
  const std::vector<VoxelKey> keys(truth.begin(), truth.end());
  for (const semantics::VoxelLabel& label : plane.map.ReadLabels(keys)) {
    EXPECT_EQ(label.provenance, Provenance::kUser);
    EXPECT_EQ(label.class_id, result->class_id);
  }
  EXPECT_EQ(plane.map.CountLabels().labelled(), truth.size());
  EXPECT_EQ(mapper->examples().size(), truth.size());
  // One write for the class, then one per 100 labels; reads: 40 points 3 at a time, then the
  // examples 50 at a time.
  EXPECT_EQ(writes, 1 + static_cast<int>((truth.size() + 99) / 100));
  EXPECT_LE(largest_write, 100u);
  EXPECT_EQ(reads, 14 + static_cast<int>((truth.size() + 49) / 50));
}

TEST(SlicedLabelTest, SlicedAndWholeLabelsAgree) {
  map::testing::FusedPlane sliced_plane, whole_plane;
  SemanticMapperOptions options;
  options.trainer.run_thread = false;
  auto sliced = SemanticMapper::Create(&sliced_plane.map, options).value();
  auto whole = SemanticMapper::Create(&whole_plane.map, options).value();
  const semantics::Stroke stroke = ZigzagOn(sliced_plane, 0.12f);
  SlicedMapAccess access;
  const auto now = [](const std::function<void()>& fn) { fn(); };
  access.read = access.write = now;
  access.visits_per_read = 1;  // one point a slice
  access.labels_per_write = 7;
  access.examples_per_read = 3;
  const auto a = sliced->ApplyStroke(stroke, "kerb", access);
  const auto b = whole->ApplyStroke(stroke, "kerb");
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->voxels, b->voxels);
  EXPECT_GT(a->voxels.size(), 200u);
  EXPECT_EQ(sliced->examples().size(), whole->examples().size());
}

}  // namespace
}  // namespace paintbrush
