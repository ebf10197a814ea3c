// The map's label layer: label grid round trip and the IncomingLabelWins rule, surface voxels
// (normals from the TSDF gradient, frustum and radius queries), label views.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "server/map/label_view.h"
#include "server/map/tsdf_map.h"
#include "tests/server/map/fused_plane.h"

namespace paintbrush::map {
namespace {

using testing::Camera320;
using testing::FusedPlane;
using testing::PlaneFrame;

TEST(LabelGridTest, RoundTripAndIncomingLabelWins) {
  TsdfMap map(TsdfMapOptions{});
  const VoxelKey a{1, 2, 3}, b{-4, 5, -6}, c{100, -200, 300};
  EXPECT_EQ(map.ReadLabels(std::vector<VoxelKey>{a})[0], VoxelLabel{});  // before any write
  const std::vector<std::pair<VoxelKey, VoxelLabel>> first = {
      {a, {7, Provenance::kUser}},
      {b, {3, Provenance::kPredicted}},
      {c, {65535, Provenance::kPropagated}}};
  EXPECT_EQ(map.WriteLabels(first), 3u);
  const std::vector<VoxelKey> keys = {a, b, c, VoxelKey{0, 0, 0}};
  std::vector<VoxelLabel> read = map.ReadLabels(keys);
  EXPECT_EQ(read[0], (VoxelLabel{7, Provenance::kUser}));
  EXPECT_EQ(read[1], (VoxelLabel{3, Provenance::kPredicted}));
  EXPECT_EQ(read[2], (VoxelLabel{65535, Provenance::kPropagated}));
  EXPECT_EQ(read[3], VoxelLabel{});

  // A prediction never replaces a user label; a user correction does; predictions replace
  // predictions and propagated labels; kNone replaces nothing.
  const std::vector<std::pair<VoxelKey, VoxelLabel>> second = {{a, {9, Provenance::kPredicted}},
                                                               {b, {4, Provenance::kPropagated}},
                                                               {c, {5, Provenance::kPredicted}},
                                                               {b, {0, Provenance::kNone}}};
  EXPECT_EQ(map.WriteLabels(second), 2u);
  read = map.ReadLabels(keys);
  EXPECT_EQ(read[0], (VoxelLabel{7, Provenance::kUser}));
  EXPECT_EQ(read[1], (VoxelLabel{4, Provenance::kPropagated}));
  EXPECT_EQ(read[2], (VoxelLabel{5, Provenance::kPredicted}));
  const std::vector<std::pair<VoxelKey, VoxelLabel>> correction = {{a, {2, Provenance::kUser}}};
  EXPECT_EQ(map.WriteLabels(correction), 1u);
  EXPECT_EQ(map.ReadLabels(keys)[0], (VoxelLabel{2, Provenance::kUser}));

  LabelCounts counts = map.CountLabels();
  EXPECT_EQ(counts.by_provenance[1], 1u);
  EXPECT_EQ(counts.by_provenance[2], 1u);
  EXPECT_EQ(counts.by_provenance[3], 1u);
  EXPECT_EQ(counts.labelled(), 3u);
  EXPECT_EQ(map.ClearLabels(Provenance::kPredicted), 1u);
  EXPECT_EQ(map.ReadLabels(keys)[2], VoxelLabel{});
  EXPECT_EQ(map.CountLabels().labelled(), 2u);
  // The counts are kept by the writes (not recounted): a cleared voxel labelled again, and
  // labels rewritten in place, count once each.
  const std::vector<std::pair<VoxelKey, VoxelLabel>> again = {{c, {6, Provenance::kPredicted}},
                                                              {c, {6, Provenance::kPredicted}},
                                                              {b, {8, Provenance::kPredicted}}};
  EXPECT_EQ(map.WriteLabels(again), 3u);
  counts = map.CountLabels();
  EXPECT_EQ(counts.by_provenance[0], 0u);
  EXPECT_EQ(counts.by_provenance[1], 1u);
  EXPECT_EQ(counts.by_provenance[2], 0u);
  EXPECT_EQ(counts.by_provenance[3], 2u);
  EXPECT_EQ(map.ClearLabels(Provenance::kPredicted), 2u);
  EXPECT_EQ(map.CountLabels().labelled(), 1u);
  const std::vector<std::pair<VoxelKey, VoxelLabel>> restore = {{b, {4, Provenance::kPropagated}}};
  EXPECT_EQ(map.WriteLabels(restore), 1u);

  // A world point finds the label of its voxel (centre at key × voxel size) or of a neighbour.
  const float voxel = static_cast<float>(map.options().voxel_size_m);
  const std::vector<Eigen::Vector3f> points = {Eigen::Vector3f(1, 2, 3) * voxel,
                                               Eigen::Vector3f(1.9f, 2, 3) * voxel,
                                               Eigen::Vector3f(50, 50, 50)};
  const std::vector<VoxelLabel> at = map.LabelsAtPoints(points);
  EXPECT_EQ(at[0], (VoxelLabel{2, Provenance::kUser}));
  EXPECT_EQ(at[1], (VoxelLabel{2, Provenance::kUser}));
  EXPECT_EQ(at[2], VoxelLabel{});
}

TEST(LabelGridTest, SurfaceVoxelNormalsWithinTwoDegreesOfThePlane) {
  FusedPlane plane;
  const std::vector<SurfaceVoxel> voxels = plane.map.SurfaceVoxels(1000000);
  const float voxel = static_cast<float>(plane.map.options().voxel_size_m);
  int checked = 0;
  double worst_deg = 0;
  for (const SurfaceVoxel& sv : voxels) {
    const Eigen::Vector3d c = sv.centre_W.cast<double>();
    EXPECT_LE(std::abs(plane.n.dot(c) - plane.offset), 0.5 * voxel + 3e-3);  // fusion error: mm
    EXPECT_FLOAT_EQ(sv.centre_W.x(), sv.key.x * voxel);
    // Inside the region every view saw (the plane's edges have one-sided gradients).
    if (std::abs(c.x()) > 0.8 || std::abs(c.y()) > 0.6) continue;
    const double cosine = std::clamp(sv.normal_W.cast<double>().dot(plane.n), -1.0, 1.0);
    worst_deg = std::max(worst_deg, std::acos(cosine) * 180.0 / M_PI);
    // Colour of the fused frames: BGR (40, 120, 200).
    EXPECT_NEAR(sv.rgb.x(), 200 / 255.0f, 2 / 255.0f);
    EXPECT_NEAR(sv.rgb.z(), 40 / 255.0f, 2 / 255.0f);
    ++checked;
  }
  EXPECT_GT(checked, 1000);
  EXPECT_LE(worst_deg, 2.0);
  std::printf("worst normal error %.3f deg over %d voxels\n", worst_deg, checked);

  // The cap gives an evenly spaced subset of exactly that many.
  EXPECT_EQ(plane.map.SurfaceVoxels(100).size(), 100u);
}

TEST(LabelGridTest, FrustumAndRadiusQueries) {
  FusedPlane plane;
  const size_t all = plane.map.SurfaceVoxels(1000000).size();
  ViewFrustum frustum;
  frustum.camera = PinholeCamera::Centred(80, 60, 260.0);  // a quarter of the field of view
  frustum.T_W_C = Eigen::Isometry3d::Identity();
  const std::vector<SurfaceVoxel> seen = plane.map.SurfaceVoxels(1000000, frustum);
  EXPECT_GT(seen.size(), 100u);
  EXPECT_LT(seen.size(), all / 4);
  for (const SurfaceVoxel& sv : seen) {
    const Eigen::Vector2d px = frustum.camera.Project(sv.centre_W.cast<double>());
    EXPECT_GE(px.x(), -0.5);
    EXPECT_LT(px.x(), 79.5);
  }
  // With a depth image 1 m short of the plane, nothing is visible.
  frustum.depth_m = cv::Mat(60, 80, CV_32FC1, cv::Scalar(1.5));
  EXPECT_TRUE(plane.map.SurfaceVoxels(1000000, frustum).empty());

  const Eigen::Vector3f p = (plane.offset * plane.n).cast<float>();  // on the plane
  const std::vector<Eigen::Vector3f> points = {p};
  const std::vector<SurfaceVoxel> near = plane.map.SurfaceVoxelsNear(points, 0.1f);
  // A disc of radius 0.1 m on a 4 cm grid, about one voxel thick: ~20 voxels.
  EXPECT_GT(near.size(), 12u);
  EXPECT_LT(near.size(), 40u);
  for (const SurfaceVoxel& sv : near) EXPECT_LE((sv.centre_W - p).norm(), 0.1f + 1e-5f);
  EXPECT_TRUE(
      std::is_sorted(near.begin(), near.end(),
                     [](const SurfaceVoxel& a, const SurfaceVoxel& b) { return a.key < b.key; }));
}

TEST(LabelViewTest, LabelledWallTakesTheClassColour) {
  // A wall facing the camera at z = 2 m; its left half (x < 0) labelled "wall" by a user.
  TsdfMap map(TsdfMapOptions{});
  const PinholeCamera cam = Camera320();
  const Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  map.Fuse(PlaneFrame(cam, T_W_C, Eigen::Vector3d(0, 0, -1), -2.0, {90, 90, 90}, {90, 90, 90}, 0));
  // Class 1 ("wall") is drawn red; any other class would be green.
  const ClassId wall = 1;
  const ClassColours classes = [wall](ClassId id) {
    return id == wall ? cv::Vec3b(0, 0, 255) : cv::Vec3b(0, 255, 0);
  };
  std::vector<std::pair<VoxelKey, VoxelLabel>> labels;
  for (const SurfaceVoxel& sv : map.SurfaceVoxels(1000000)) {
    if (sv.centre_W.x() < 0) labels.push_back({sv.key, {wall, Provenance::kUser}});
  }
  ASSERT_GT(map.WriteLabels(labels), 1000u);

  const RenderedView view = map.Raycast(cam, T_W_C, RaycastOptions{});
  LabelViewOptions options;
  options.alpha = 1.0f;
  const LabelView lv = RenderLabelView(map, view, cam, T_W_C, classes, options);
  int left = 0, left_red = 0, right = 0, right_labelled = 0;
  for (int v = 10; v < cam.height - 10; ++v) {
    for (int u = 10; u < cam.width - 10; ++u) {
      if (!(view.depth_m.at<float>(v, u) > 0)) continue;
      if (u < cam.cx - 3) {
        ++left;
        left_red += lv.bgr.at<cv::Vec3b>(v, u) == cv::Vec3b(0, 0, 255) &&
                    lv.class_id.at<uint16_t>(v, u) == wall;
      } else if (u > cam.cx + 3) {
        ++right;
        right_labelled += lv.class_id.at<uint16_t>(v, u) != 0;
        EXPECT_EQ(lv.bgr.at<cv::Vec3b>(v, u), view.shaded_bgr.at<cv::Vec3b>(v, u));
      }
    }
  }
  ASSERT_GT(left, 10000);
  EXPECT_GE(left_red, 0.99 * left);
  EXPECT_EQ(right_labelled, 0);
  EXPECT_NEAR(lv.labelled_fraction, 0.5, 0.05);

  // Half and half: the class colour blended with the shading.
  options.alpha = 0.5f;
  const LabelView blended = RenderLabelView(map, view, cam, T_W_C, classes, options);
  const int u = 40, v = 120;
  const cv::Vec3b shade = view.shaded_bgr.at<cv::Vec3b>(v, u);
  const cv::Vec3b px = blended.bgr.at<cv::Vec3b>(v, u);
  EXPECT_NEAR(px[2], 0.5 * 255 + 0.5 * shade[2], 1.0);
  EXPECT_NEAR(px[0], 0.5 * shade[0], 1.0);
}

}  // namespace
}  // namespace paintbrush::map
