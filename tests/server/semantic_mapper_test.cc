// SemanticMapper on a fused two-colour wall: strokes give user labels and examples, the trained
// forest + CRF label the rest of the wall, predictions never overwrite user labels nor become
// training examples, and nothing is predicted outside the predicting modes.
#include "server/semantic_mapper.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

namespace paintbrush {
namespace {

using semantics::Provenance;
using semantics::VoxelKey;
using semantics::VoxelLabel;

// The wall z = 2 m seen from T_W_C: red-brown with dark speckle where x < 0, blue-grey where x ≥ 0.
RgbdFrame WallFrame(const PinholeCamera& cam, const Eigen::Isometry3d& T_W_C) {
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
      const bool speckle = (static_cast<int>(std::floor(p.x() * 25)) +
                            static_cast<int>(std::floor(p.y() * 25))) % 3 == 0;
      frame.colour_bgr.at<cv::Vec3b>(v, u) =
          p.x() < 0 ? (speckle ? cv::Vec3b(20, 30, 120) : cv::Vec3b(40, 60, 200))
                    : (speckle ? cv::Vec3b(150, 110, 90) : cv::Vec3b(210, 160, 120));
    }
  }
  return frame;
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
  Result<std::unique_ptr<SemanticMapper>> created = SemanticMapper::Create(&map, options);
  ASSERT_TRUE(created.ok()) << created.status().ToString();
  SemanticMapper& mapper = **created;
  EXPECT_EQ(mapper.mode(), semantics::SemanticMode::kAnnotate);

  semantics::Stroke red_stroke{1, {Eigen::Vector3f(-0.6f, 0.0f, 2.0f), Eigen::Vector3f(-0.5f, 0.2f, 2.0f)}, 0.15f};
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
  EXPECT_FALSE(mapper.ApplyStroke(semantics::Stroke{4, {Eigen::Vector3f(0, 0, NAN)}, 0.1f}, "red").ok());
  EXPECT_FALSE(mapper.ApplyStroke(blue_stroke, "").ok());

  // Train until the forest stops growing (the trainer idles when an update finds no split).
  ASSERT_TRUE(mapper.trainer().WaitForUpdates(1, 30000));
  for (int i = 0; i < 200; ++i) {
    if (!mapper.trainer().WaitForUpdates(mapper.trainer().stats().updates + 1, 500)) break;
  }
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

}  // namespace
}  // namespace paintbrush
