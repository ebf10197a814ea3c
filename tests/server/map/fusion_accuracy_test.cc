// Fusion and raycasting against ground truth: the exact analytic room, and real 7-Scenes frames.
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "client/datasets/seven_scenes.h"
#include "client/sim/room_sequence.h"
#include "common/options.h"
#include "server/map/tsdf_map.h"

namespace paintbrush::map {
namespace {

TEST(FusionAccuracyTest, AnalyticRoomFromHeldOutPosesWithinOneVoxel) {
  client::sim::RoomSequence room(client::sim::RoomCamera(640, 480, 525), 1);
  TsdfMap map(TsdfMapOptions{});
  // One loop of the walk (18 s at 15 Hz).
  for (int i = 0; i < 270; ++i) map.Fuse(*room.Next());
  const double voxel = map.options().voxel_size_m;
  int64_t hits = 0, within = 0, pixels = 0;
  for (int k = 0; k < 10; ++k) {
    const Eigen::Isometry3d T_W_C = room.trajectory().HeldOutPose(17 + 25 * k);
    const RenderedView view = map.Raycast(room.camera(), T_W_C, RaycastOptions{});
    const cv::Mat truth = room.scene().RenderDepth(room.camera(), T_W_C);
    for (int v = 0; v < truth.rows; ++v) {
      for (int u = 0; u < truth.cols; ++u) {
        ++pixels;
        const float d = view.depth_m.at<float>(v, u);
        if (d <= 0) continue;
        ++hits;
        within += std::abs(d - truth.at<float>(v, u)) <= voxel;
      }
    }
  }
  // At least 99 % of the hits lie within a voxel of the truth. The rest are bands of a few pixels
  // along silhouettes: mostly rays grazing the top and side edges of near boxes, which the
  // trilinear field rounds off (behind the truth), and background beside far silhouettes the
  // held-out pose sees around (in front).
  EXPECT_GE(static_cast<double>(within), 0.99 * hits) << within << " of " << hits;
  EXPECT_GE(static_cast<double>(hits), 0.97 * pixels) << hits << " of " << pixels;
}

TEST(FusionAccuracyTest, SevenScenesRaycastMatchesMeasuredDepth) {
  const std::string dir = DataPath("rgbd/7scenes-chess-50");
  auto source = client::datasets::SevenScenesReader::Open(dir);
  if (!source.ok()) GTEST_SKIP() << "real data not found: " << source.status().ToString();
  std::vector<RgbdFrame> frames;
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = (*source)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    frames.push_back(std::move(frame).value());
  }
  ASSERT_EQ(frames.size(), 50u);
  TsdfMap map(TsdfMapOptions{});
  for (const RgbdFrame& frame : frames) map.Fuse(frame);
  for (int index : {10, 25, 40}) {
    const RgbdFrame& frame = frames[index];
    const RenderedView view = map.Raycast(frame.camera, frame.T_W_C, RaycastOptions{});
    std::vector<float> errors;
    int measured = 0;
    for (int v = 0; v < frame.depth_m.rows; ++v) {
      for (int u = 0; u < frame.depth_m.cols; ++u) {
        const float z = frame.depth_m.at<float>(v, u), d = view.depth_m.at<float>(v, u);
        measured += z > 0;
        if (z > 0 && d > 0) errors.push_back(std::abs(z - d));
      }
    }
    ASSERT_GT(errors.size(), 0.8 * measured) << "frame " << index;
    std::nth_element(errors.begin(), errors.begin() + errors.size() / 2, errors.end());
    const float median = errors[errors.size() / 2];
    EXPECT_LE(median, 0.02f) << "frame " << index;
    RecordProperty("median_error_m_frame_" + std::to_string(index), std::to_string(median));
  }
}

}  // namespace
}  // namespace paintbrush::map
