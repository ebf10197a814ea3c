// SemanticMapper on a fused two-colour wall: strokes give user labels and examples, the trained
// forest + CRF label the rest of the wall, predictions never overwrite user labels nor become
// training examples, and nothing is predicted outside the predicting modes.
#include "server/semantic_mapper.h"

#include <cmath>
#include <functional>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush {
namespace {

using semantics::Provenance;
using semantics::VoxelKey;
using semantics::VoxelLabel;

// The wall z = 2 m seen from T_W_C: red-brown with dark speckle where x < 0, blue-grey where x ≥ 0.
RgbdFrame WallFrame(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C,
                    bool swapped = false) {
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = T_W_C;
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
  frame.colour_bgr = cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d dir_W = T_W_C.linear() * cam.Unproject(u, v, 1.0);
      const double t = (2.0 - T_W_C.translation().z()) / dir_W.z();
      const Eigen::Vector3d p = T_W_C.translation() + t * dir_W;
      frame.depth_m.at<float>(v, u) = static_cast<float>(t);
      const bool speckle =
          (static_cast<int>(std::floor(p.x() * 25)) + static_cast<int>(std::floor(p.y() * 25))) %
              3 ==
          0;
      frame.colour_bgr.at<cv::Vec3b>(v, u) =
          (p.x() < 0) != swapped ? (speckle ? cv::Vec3b(20, 30, 120) : cv::Vec3b(40, 60, 200))
                                 : (speckle ? cv::Vec3b(150, 110, 90) : cv::Vec3b(210, 160, 120));
    }
  }
  return frame;
}

// Trains the mapper's forest until it stops growing: rounds on this thread (the mapper made with
// trainer.run_thread = false) until one finds nothing to learn (no split on unchanged examples),
// so that what the forest learns does not depend on how busy the machine is.
void TrainUntilIdle(SemanticMapper& mapper) {
  constexpr int kMaxRounds = 500;
  int rounds = 0;
  while (rounds < kMaxRounds && mapper.trainer().TrainRound()) ++rounds;
  EXPECT_GT(rounds, 0);
  EXPECT_LT(rounds, kMaxRounds);
}

TEST(SemanticMapperTest, StrokesTrainTheForestThatLabelsTheWall) {
  map::TsdfMap map(map::TsdfMapOptions{});
  const PinholeCamera cam = PinholeCamera::Centred(320, 240, 260.0);
  for (int i = 0; i < 3; ++i) {
    Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
    T_W_C.translation() = Eigen::Vector3d(0.04 * i, 0.02 * i, 0.0);
    map.Fuse(WallFrame(cam, T_W_C));
  }
  SemanticMapperOptions options;
  options.forest.num_trees = 4;
  options.forest.max_depth = 8;
  options.trainer.run_thread = false;
  Result<std::unique_ptr<SemanticMapper>> created = SemanticMapper::Create(&map, options);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  SemanticMapper& mapper = **created;
  EXPECT_EQ(mapper.mode(), semantics::SemanticMode::kAnnotate);

  semantics::Stroke red_stroke{
      1, {Eigen::Vector3f(-0.6f, 0.0f, 2.0f), Eigen::Vector3f(-0.5f, 0.2f, 2.0f)}, 0.15f};
  semantics::Stroke blue_stroke{2, {Eigen::Vector3f(0.6f, -0.1f, 2.0f)}, 0.15f};
  mapper.SetMode(semantics::SemanticMode::kTrain);
  Result<semantics::LabelCommandResult> red = mapper.ApplyStroke(red_stroke, "red");
  Result<semantics::LabelCommandResult> blue = mapper.ApplyStroke(blue_stroke, "blue");
  ASSERT_TRUE(red.ok() && blue.ok());
  EXPECT_TRUE(red->class_created);
  EXPECT_GT(red->voxels.size(), 30u);
  EXPECT_GT(blue->voxels.size(), 20u);
  for (const VoxelLabel& label : map.ReadLabels(red->voxels)) {
    EXPECT_EQ(label, (VoxelLabel{red->class_id, Provenance::kUser}));
  }
  const size_t examples = red->voxels.size() + blue->voxels.size();
  EXPECT_EQ(mapper.examples().size(), examples);
  // Bad strokes are refused and change nothing.
  EXPECT_FALSE(mapper.ApplyStroke(semantics::Stroke{3, {}, 0.1f}, "red").ok());
  EXPECT_FALSE(
      mapper.ApplyStroke(semantics::Stroke{4, {Eigen::Vector3f(0, 0, NAN)}, 0.1f}, "red").ok());
  EXPECT_FALSE(mapper.ApplyStroke(blue_stroke, "").ok());

  TrainUntilIdle(mapper);
  EXPECT_GT(mapper.trainer().Model()->num_nodes(), 8u);
  map::ViewFrustum view;
  view.camera = cam;
  view.T_W_C = Eigen::Isometry3d::Identity();
  view.depth_m = map.Raycast(cam, view.T_W_C, map::RaycastOptions{}).depth_m;
  // Training mode does not predict.
  EXPECT_EQ(mapper.Update(view).written, 0u);

  mapper.SetMode(semantics::SemanticMode::kTest);
  const SemanticUpdateSummary first = mapper.Update(view);
  EXPECT_GT(first.visible, 2000u);
  EXPECT_GT(first.predicted, 1000u);
  EXPECT_EQ(first.fixed, examples);
  EXPECT_GT(first.written, 1000u);
  const SemanticUpdateSummary second = mapper.Update(view);  // warm start, all voxels predicted
  EXPECT_EQ(second.visible, first.visible);

  // Away from the colour edge, the wall carries the painted classes.
  const std::vector<map::SurfaceVoxel> voxels = map.SurfaceVoxels(1000000, view);
  std::vector<VoxelKey> keys;
  keys.reserve(voxels.size());
  for (const map::SurfaceVoxel& sv : voxels) keys.push_back(sv.key);
  const std::vector<VoxelLabel> labels = map.ReadLabels(keys);
  int left = 0, left_red = 0, right = 0, right_blue = 0, user = 0;
  for (size_t i = 0; i < voxels.size(); ++i) {
    if (labels[i].provenance == Provenance::kUser) {
      ++user;
      continue;
    }
    const float x = voxels[i].centre_W.x();
    if (x < -0.3f) {
      ++left;
      left_red += labels[i].class_id == red->class_id;
    } else if (x > 0.3f) {
      ++right;
      right_blue += labels[i].class_id == blue->class_id;
    }
  }
  EXPECT_EQ(static_cast<size_t>(user), examples);  // no user label was overwritten
  ASSERT_GT(left, 300);
  ASSERT_GT(right, 300);
  EXPECT_GE(left_red, 0.95 * left);
  EXPECT_GE(right_blue, 0.95 * right);
  // Predictions never become training data.
  EXPECT_EQ(mapper.examples().size(), examples);
  const map::LabelCounts counts = map.CountLabels();
  EXPECT_EQ(counts.by_provenance[static_cast<int>(Provenance::kUser)], examples);
  EXPECT_GT(counts.by_provenance[static_cast<int>(Provenance::kPredicted)], 1000u);
}

// The wall fused, a red stroke on the left half and a blue one on the right, the forest trained
// until it stops growing, and the mapper in test mode.
struct TrainedWall {
  map::TsdfMap map{map::TsdfMapOptions{}};
  PinholeCamera cam = PinholeCamera::Centred(320, 240, 260.0);
  std::unique_ptr<SemanticMapper> mapper;
  semantics::ClassId red = 0, blue = 0;
  map::ViewFrustum view;

  explicit TrainedWall(SemanticMapperOptions options) {
    for (int i = 0; i < 3; ++i) {
      Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
      T_W_C.translation() = Eigen::Vector3d(0.04 * i, 0.02 * i, 0.0);
      map.Fuse(WallFrame(cam, T_W_C));
    }
    options.forest.num_trees = 4;
    options.forest.max_depth = 8;
    options.trainer.run_thread = false;
    mapper = std::move(SemanticMapper::Create(&map, options)).value();
    mapper->SetMode(semantics::SemanticMode::kTrain);
    red = mapper->ApplyStroke({1, {Eigen::Vector3f(-0.6f, 0.0f, 2.0f)}, 0.15f}, "red")->class_id;
    blue = mapper->ApplyStroke({2, {Eigen::Vector3f(0.6f, -0.1f, 2.0f)}, 0.15f}, "blue")->class_id;
    TrainUntilIdle(*mapper);
    mapper->SetMode(semantics::SemanticMode::kTest);
    view.camera = cam;
    view.depth_m = map.Raycast(cam, view.T_W_C, map::RaycastOptions{}).depth_m;
  }

  // Fraction of the predicted voxels with x < -0.3 m (x > 0.3 m when `right`) labelled `id`.
  double Share(bool right, semantics::ClassId id) const {
    const std::vector<map::SurfaceVoxel> voxels = map.SurfaceVoxels(1000000, view);
    std::vector<VoxelKey> keys;
    keys.reserve(voxels.size());
    for (const map::SurfaceVoxel& sv : voxels) keys.push_back(sv.key);
    const std::vector<VoxelLabel> labels = map.ReadLabels(keys);
    size_t n = 0, hits = 0;
    for (size_t i = 0; i < voxels.size(); ++i) {
      const float x = voxels[i].centre_W.x();
      if (labels[i].provenance != Provenance::kPredicted || (right ? x < 0.3f : x > -0.3f))
        continue;
      ++n;
      hits += labels[i].class_id == id;
    }
    return n > 300 ? static_cast<double>(hits) / static_cast<double>(n) : 0.0;
  }
};

TEST(SemanticMapperTest, UnchangedVoxelsAreNotPredictedAgainButRecolouredOnesAre) {
  SemanticMapperOptions options;
  options.predict_budget = options.crf_voxels = 200000;  // the whole view in one update
  options.refresh_budget = 0;
  TrainedWall wall(options);
  SemanticMapper& mapper = *wall.mapper;
  const SemanticUpdateSummary first = mapper.Update(wall.view);
  EXPECT_GT(first.visible, 2000u);
  EXPECT_EQ(first.predicted, first.visible - first.fixed);
  EXPECT_GE(wall.Share(false, wall.red), 0.95);
  EXPECT_GE(wall.Share(true, wall.blue), 0.95);
  // The same view again: the frozen forest and the unchanged voxels give nothing to predict.
  const SemanticUpdateSummary second = mapper.Update(wall.view);
  EXPECT_EQ(second.visible, first.visible);
  EXPECT_EQ(second.predicted, 0u);
  // The wall is repainted (the halves swap colours) and fused until the averages follow: every
  // voxel is predicted again, and the labels follow the colours.
  for (int i = 0; i < 40; ++i)
    wall.map.Fuse(WallFrame(wall.cam, wall.view.T_W_C, /*swapped=*/true));
  const SemanticUpdateSummary third = mapper.Update(wall.view);
  EXPECT_GE(third.changed, 0.9 * static_cast<double>(first.predicted));
  EXPECT_GE(third.predicted, third.changed);
  EXPECT_GE(wall.Share(false, wall.blue), 0.95);
  EXPECT_GE(wall.Share(true, wall.red), 0.95);
}

// Classes nobody painted (a client may create the allowed 255) cannot win a voxel, so the CRF
// leaves them out: its cost follows the classes in play, and the labels are the same.
TEST(SemanticMapperTest, ClassesWithoutExamplesOrLabelsStayOutOfTheCrf) {
  SemanticMapperOptions options;
  options.predict_budget = options.crf_voxels = 200000;
  TrainedWall wall(options);
  SemanticMapper& mapper = *wall.mapper;
  for (int i = 0; i < 250; ++i) {
    ASSERT_TRUE(mapper.mutable_classes().FindOrCreate("empty" + std::to_string(i)).ok());
  }
  const SemanticUpdateSummary first = mapper.Update(wall.view);
  EXPECT_GT(first.visible, 2000u);
  EXPECT_EQ(first.crf_classes, 3);  // kNoClass, red, blue
  EXPECT_GE(wall.Share(false, wall.red), 0.95);
  EXPECT_GE(wall.Share(true, wall.blue), 0.95);
  // A class painted after the forest was trained is in play where its user labels are (fixed in
  // the CRF), although the forest cannot predict it yet; every user label survives the update.
  mapper.SetMode(semantics::SemanticMode::kAnnotate);
  Result<semantics::LabelCommandResult> late =
      mapper.ApplyStroke({3, {Eigen::Vector3f(0.3f, 0.2f, 2.0f)}, 0.1f}, "late");
  ASSERT_TRUE(late.ok()) << late.status().ToString();
  EXPECT_GT(late->class_id, 250);
  mapper.SetMode(semantics::SemanticMode::kTest);
  const SemanticUpdateSummary second = mapper.Update(wall.view);
  EXPECT_EQ(second.crf_classes, 4);
  EXPECT_GE(second.fixed, late->voxels.size());
  for (const VoxelLabel& label : wall.map.ReadLabels(late->voxels)) {
    EXPECT_EQ(label, (VoxelLabel{late->class_id, Provenance::kUser}));
  }
  EXPECT_GE(wall.Share(false, wall.red), 0.95);
}

TEST(SemanticMapperTest, LabelsReachTheUnlabelledNeighbours) {
  SemanticMapperOptions options;
  options.predict_budget = options.crf_voxels = 200000;
  TrainedWall wall(options);
  wall.mapper->Update(wall.view);
  // The wall z = 2 m is the voxel layer z = 50 (centres on multiples of 4 cm): the layers in front
  // and behind are not surface voxels, and take their neighbour's label.
  const std::vector<map::SurfaceVoxel> voxels = wall.map.SurfaceVoxels(1000000, wall.view);
  std::vector<VoxelKey> keys, front, behind;
  for (const map::SurfaceVoxel& sv : voxels) {
    // Away from the colour edge, where a neighbour layer voxel may take either class.
    if (sv.key.z != 50 || std::abs(sv.centre_W.x()) < 0.12f) continue;
    keys.push_back(sv.key);
    front.push_back({sv.key.x, sv.key.y, 49});
    behind.push_back({sv.key.x, sv.key.y, 51});
  }
  ASSERT_GT(keys.size(), 2000u);
  const std::vector<VoxelLabel> own = wall.map.ReadLabels(keys);
  const std::vector<VoxelLabel> in_front = wall.map.ReadLabels(front);
  const std::vector<VoxelLabel> in_behind = wall.map.ReadLabels(behind);
  size_t predicted = 0, same = 0;
  for (size_t i = 0; i < keys.size(); ++i) {
    if (own[i].provenance != Provenance::kPredicted) continue;
    ++predicted;
    same += in_front[i] == VoxelLabel{own[i].class_id, Provenance::kPropagated} &&
            in_behind[i] == VoxelLabel{own[i].class_id, Provenance::kPropagated};
  }
  ASSERT_GT(predicted, 2000u);
  EXPECT_GE(same, 0.99 * static_cast<double>(predicted));
  // Off, nothing but the surface is labelled.
  options.label_neighbours = false;
  TrainedWall plain(options);
  plain.mapper->Update(plain.view);
  for (const VoxelLabel& label : plain.map.ReadLabels(front)) {
    EXPECT_EQ(label.provenance, Provenance::kNone);
  }
}

// Through SemanticUpdateLocking the reads end once, before the CRF, and the labels go in slices
// of the stated size: the map ends with exactly the labels of one unsliced update.
TEST(SemanticMapperTest, SlicedWriteGivesTheLabelsOfOneWrite) {
  SemanticMapperOptions options;
  options.predict_budget = options.crf_voxels = 200000;
  TrainedWall whole(options), sliced(options);
  const SemanticUpdateSummary one = whole.mapper->Update(whole.view);
  int done_reading = 0, slices = 0;
  SemanticUpdateLocking locking;
  locking.done_reading = [&] { ++done_reading; };
  locking.write = [&](const std::function<void()>& write) {
    EXPECT_EQ(done_reading, 1);
    ++slices;
    write();
  };
  locking.labels_per_write = size_t{27} * 100;  // 100 labels and their neighbours' a slice
  const SemanticUpdateSummary many = sliced.mapper->Update(sliced.view, locking);
  EXPECT_EQ(done_reading, 1);
  ASSERT_GT(one.written, 2000u);
  EXPECT_EQ(many.written, one.written);
  EXPECT_GE(slices, static_cast<int>(one.written / 100));
  std::vector<VoxelKey> keys;
  for (const map::SurfaceVoxel& sv : whole.map.SurfaceVoxels(1000000, whole.view)) {
    for (int dz = -1; dz <= 1; ++dz) keys.push_back({sv.key.x, sv.key.y, sv.key.z + dz});
  }
  const std::vector<VoxelLabel> expected = whole.map.ReadLabels(keys);
  const std::vector<VoxelLabel> got = sliced.map.ReadLabels(keys);
  size_t differ = 0;
  for (size_t i = 0; i < keys.size(); ++i) {
    if (got[i] == expected[i] || ++differ > 3) continue;
    ADD_FAILURE() << "voxel " << keys[i].x << " " << keys[i].y << " " << keys[i].z << ": class "
                  << got[i].class_id << " (" << semantics::ProvenanceName(got[i].provenance)
                  << "), unsliced " << expected[i].class_id << " ("
                  << semantics::ProvenanceName(expected[i].provenance) << ")";
  }
  EXPECT_EQ(differ, 0u) << "of " << keys.size() << " voxels";
  EXPECT_EQ(whole.map.CountLabels().labelled(), sliced.map.CountLabels().labelled());
}

}  // namespace
}  // namespace paintbrush
