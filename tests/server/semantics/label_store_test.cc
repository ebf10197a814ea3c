// Labels of surface voxels: strokes to voxels (exactly the voxels within the brush radius), the
// label command and its errors, the class table, and the rule that user labels always win.
#include "server/semantics/label_store.h"

#include <gtest/gtest.h>

namespace paintbrush::semantics {
namespace {

constexpr float kVoxel = 0.04f;

// A floor (z = 0 layer, 50 × 50 voxels) and a wall along x = 25 voxels.
SurfaceVoxelSet FloorAndWall() {
  SurfaceVoxelSet surface;
  for (int y = 0; y < 50; ++y) {
    for (int x = 0; x < 50; ++x) surface.insert({x, y, 0});
    for (int z = 1; z < 30; ++z) surface.insert({25, y, z});
  }
  return surface;
}

TEST(StrokeToVoxelsTest, SelectsExactlyTheSurfaceVoxelsWithinTheBrushRadius) {
  const SurfaceVoxelSet surface = FloorAndWall();
  Stroke stroke;
  stroke.id = 1;
  stroke.brush_radius_m = 0.1f;  // 2.5 voxels
  // Along the floor towards the wall, then up the wall: points off voxel centres.
  for (int i = 0; i < 20; ++i) stroke.points_W.emplace_back(0.3f + 0.033f * i, 0.517f, 0.02f);
  for (int i = 0; i < 10; ++i) stroke.points_W.emplace_back(1.02f, 0.9f, 0.1f + 0.05f * i);

  const std::vector<VoxelKey> selected = StrokeToVoxels(stroke, surface, kVoxel);
  // Ground truth by brute force over the whole surface.
  std::vector<VoxelKey> expected;
  for (const VoxelKey& key : surface) {
    for (const Eigen::Vector3f& p : stroke.points_W) {
      if ((VoxelCentre(key, kVoxel) - p).norm() <= stroke.brush_radius_m) {
        expected.push_back(key);
        break;
      }
    }
  }
  std::sort(expected.begin(), expected.end());
  ASSERT_GT(expected.size(), 100u);
  EXPECT_EQ(selected, expected);
  // Both surfaces were reached.
  EXPECT_TRUE(
      std::any_of(selected.begin(), selected.end(), [](const VoxelKey& k) { return k.z > 2; }));
  EXPECT_TRUE(
      std::any_of(selected.begin(), selected.end(), [](const VoxelKey& k) { return k.z == 0; }));
}

TEST(StrokeToVoxelsTest, RadiusBoundaryIsInclusiveAndNonSurfaceVoxelsAreSkipped) {
  SurfaceVoxelSet surface;
  for (int x = -5; x <= 5; ++x) surface.insert({x, 0, 0});
  Stroke stroke;
  stroke.points_W = {VoxelCentre({0, 0, 0}, kVoxel)};
  stroke.brush_radius_m = 2 * kVoxel;  // centres at exactly 2 voxels are in
  const std::vector<VoxelKey> selected = StrokeToVoxels(stroke, surface, kVoxel);
  const std::vector<VoxelKey> expected = {{-2, 0, 0}, {-1, 0, 0}, {0, 0, 0}, {1, 0, 0}, {2, 0, 0}};
  EXPECT_EQ(selected, expected);
}

TEST(LabelCommandTest, UnknownStrokeIsNotFoundAndChangesNothing) {
  const SurfaceVoxelSet surface = FloorAndWall();
  StrokeBook strokes;
  ASSERT_TRUE(strokes.Add(Stroke{7, {{0.5f, 0.5f, 0.02f}}, 0.1f}).ok());
  ClassTable classes;
  VoxelLabels labels;
  Result<LabelCommandResult> result =
      ApplyLabelCommand({8, "tree"}, strokes, surface, kVoxel, &classes, &labels);
  ASSERT_FALSE(result.ok());
  EXPECT_EQ(result.status().code(), StatusCode::kNotFound);
  EXPECT_NE(result.status().message().find("8"), std::string::npos) << result.status().message();
  EXPECT_TRUE(classes.Classes().empty());
  EXPECT_EQ(labels.size(), 0u);
}

TEST(LabelCommandTest, LabelsTheStrokeVoxelsAsUserAndACorrectionReplacesThem) {
  const SurfaceVoxelSet surface = FloorAndWall();
  StrokeBook strokes;
  ASSERT_TRUE(strokes.Add(Stroke{7, {{0.5f, 0.5f, 0.02f}, {0.6f, 0.5f, 0.02f}}, 0.08f}).ok());
  ClassTable classes;
  VoxelLabels labels;
  Result<LabelCommandResult> road =
      ApplyLabelCommand({7, "road"}, strokes, surface, kVoxel, &classes, &labels);
  ASSERT_TRUE(road.ok()) << road.status().ToString();
  EXPECT_TRUE(road->class_created);
  ASSERT_FALSE(road->voxels.empty());
  EXPECT_EQ(labels.size(), road->voxels.size());
  for (const VoxelKey& key : road->voxels) {
    EXPECT_EQ(labels.Get(key), (VoxelLabel{road->class_id, Provenance::kUser}));
  }
  // A prediction cannot overwrite a user label; the user's correction can.
  EXPECT_FALSE(labels.Set(road->voxels[0],
                          {static_cast<ClassId>(road->class_id + 1), Provenance::kPredicted}));
  Result<LabelCommandResult> pavement =
      ApplyLabelCommand({7, "pavement"}, strokes, surface, kVoxel, &classes, &labels);
  ASSERT_TRUE(pavement.ok());
  EXPECT_NE(pavement->class_id, road->class_id);
  for (const VoxelKey& key : pavement->voxels) {
    EXPECT_EQ(labels.Get(key).class_id, pavement->class_id);
  }
  Result<LabelCommandResult> nameless =
      ApplyLabelCommand({7, ""}, strokes, surface, kVoxel, &classes, &labels);
  EXPECT_EQ(nameless.status().code(), StatusCode::kInvalidArgument);
}

TEST(VoxelLabelsTest, UserLabelsAlwaysWinAndPredictionsReplaceEachOther) {
  VoxelLabels labels;
  const VoxelKey key{1, 2, 3};
  EXPECT_TRUE(labels.Set(key, {2, Provenance::kPredicted}));
  EXPECT_TRUE(labels.Set(key, {3, Provenance::kPropagated}));
  EXPECT_TRUE(labels.Set(key, {1, Provenance::kUser}));
  EXPECT_FALSE(labels.Set(key, {2, Provenance::kPredicted}));
  EXPECT_FALSE(labels.Set(key, {2, Provenance::kPropagated}));
  EXPECT_FALSE(labels.Set(key, {kNoClass, Provenance::kUser}));
  EXPECT_EQ(labels.Get(key), (VoxelLabel{1, Provenance::kUser}));
  EXPECT_FALSE(labels.Set({0, 0, 0}, {}));
  EXPECT_EQ(labels.size(), 1u);
  EXPECT_TRUE(IsTrainingLabel(labels.Get(key)));
  EXPECT_FALSE(IsTrainingLabel({2, Provenance::kPredicted}));
  EXPECT_TRUE(labels.Set({5, 5, 5}, {2, Provenance::kPredicted}));
  EXPECT_EQ(labels.ClearProvenance(Provenance::kPredicted), 1u);
  EXPECT_EQ(labels.ReplaceClass(1, 4), 1u);
  EXPECT_EQ(labels.Get(key).class_id, 4);
}

TEST(ClassTableTest, CreatesByNameRenamesMergesAndColours) {
  ClassTable classes;
  const ClassId tree = *classes.FindOrCreate("tree");
  const ClassId three = *classes.FindOrCreate("three");  // misheard
  EXPECT_EQ(*classes.FindOrCreate("tree"), tree);
  EXPECT_EQ(tree, 1);
  EXPECT_EQ(three, 2);
  EXPECT_NE(classes.Get(tree)->colour, classes.Get(three)->colour);
  EXPECT_FALSE(classes.Rename(three, "tree").ok());
  ASSERT_TRUE(classes.Merge(three, tree).ok());
  EXPECT_EQ(classes.Get(three), nullptr);
  EXPECT_EQ(classes.Find("three").status().code(), StatusCode::kNotFound);
  ASSERT_TRUE(classes.Rename(tree, "oak").ok());
  EXPECT_EQ(*classes.Find("oak"), tree);
  ASSERT_TRUE(classes.SetColour(tree, {0, 200, 0}).ok());
  EXPECT_EQ(classes.Get(tree)->colour, (Rgb8{0, 200, 0}));
  // Ids are never reused: the posterior length covers the merged one.
  EXPECT_EQ(*classes.FindOrCreate("bin"), 3);
  EXPECT_EQ(classes.id_bound(), 4);
  EXPECT_EQ(classes.Classes().size(), 2u);
  EXPECT_EQ(classes.SetColour(9, {}).code(), StatusCode::kNotFound);
}

TEST(StrokeBookTest, RejectsBadStrokes) {
  StrokeBook strokes;
  EXPECT_FALSE(strokes.Add(Stroke{1, {}, 0.05f}).ok());
  EXPECT_FALSE(strokes.Add(Stroke{1, {{0, 0, 0}}, 0.0f}).ok());
  EXPECT_FALSE(strokes.Add(Stroke{1, {{0, 0, NAN}}, 0.05f}).ok());
  EXPECT_TRUE(strokes.Add(Stroke{1, {{0, 0, 0}}, 0.05f}).ok());
  EXPECT_FALSE(strokes.Add(Stroke{1, {{0, 0, 0}}, 0.05f}).ok());  // duplicate id
  EXPECT_TRUE(strokes.Find(1).ok());
  EXPECT_TRUE(strokes.Remove(1).ok());
  EXPECT_EQ(strokes.Find(1).status().code(), StatusCode::kNotFound);
}

TEST(SemanticModeTest, ParsesNamesAndSaysWhatRuns) {
  EXPECT_EQ(*ParseSemanticMode("always-on"), SemanticMode::kAlwaysOn);
  EXPECT_FALSE(ParseSemanticMode("sometimes").ok());
  EXPECT_FALSE(LearnsIn(SemanticMode::kAnnotate));
  EXPECT_TRUE(LearnsIn(SemanticMode::kTrain));
  EXPECT_FALSE(PredictsIn(SemanticMode::kTrain));
  EXPECT_TRUE(PredictsIn(SemanticMode::kTest));
  EXPECT_TRUE(LearnsIn(SemanticMode::kAlwaysOn) && PredictsIn(SemanticMode::kAlwaysOn));
}

}  // namespace
}  // namespace paintbrush::semantics
