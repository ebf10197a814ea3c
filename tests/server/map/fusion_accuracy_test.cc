// Fusion and raycasting against ground truth: the exact analytic room, and real 7-Scenes frames.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "client/datasets/seven_scenes.h"
#include "client/sim/room_sequence.h"
#include "common/options.h"
#include "server/map/tsdf_map.h"
#include "tests/workload.h"

namespace paintbrush::map {
namespace {

TEST(FusionAccuracyTest, AnalyticRoomFromHeldOutPosesWithinOneVoxel) {
  // Small workloads: a quarter of the pixels (the same field of view) and half the held-out poses.
  client::sim::RoomSequence room(testing::Workload(client::sim::RoomCamera(640, 480, 525),
                                                   client::sim::RoomCamera(320, 240, 262.5)),
                                 1);
  TsdfMap map(TsdfMapOptions{});
  // One loop of the walk (18 s at 15 Hz).
  for (int i = 0; i < 270; ++i) map.Fuse(*room.Next());
  const double voxel = map.options().voxel_size_m;
  int64_t hits = 0, within = 0, pixels = 0;
  for (int k = 0; k < testing::Workload(10, 5); ++k) {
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

// Depth noise as a stereo rig's: Gaussian with σ = kSigmaPerM2 · z² (1.5 cm at 1 m, 13.5 cm at
// 3 m), the same noise for both maps.
constexpr double kSigmaPerM2 = 0.015;

cv::Mat WithStereoNoise(const cv::Mat& depth, std::mt19937* rng) {
  cv::Mat noisy = depth.clone();
  std::normal_distribution<float> unit(0.0f, 1.0f);
  for (int v = 0; v < noisy.rows; ++v) {
    float* row = noisy.ptr<float>(v);
    for (int u = 0; u < noisy.cols; ++u) {
      if (row[u] > 0) row[u] += static_cast<float>(kSigmaPerM2) * row[u] * row[u] * unit(*rng);
    }
  }
  return noisy;
}

// Mean |raycast depth − truth| at held-out poses over the pixels both maps hit, and each map's
// hits.
struct PairedError {
  double error_a = 0, error_b = 0;
  int64_t both = 0, hits_a = 0, hits_b = 0;
};

PairedError CompareAtHeldOutPoses(const client::sim::RoomSequence& room, const TsdfMap& a,
                                  const TsdfMap& b) {
  PairedError out;
  for (int k = 0; k < 10; ++k) {
    const Eigen::Isometry3d T_W_C = room.trajectory().HeldOutPose(17 + 25 * k);
    const cv::Mat truth = room.scene().RenderDepth(room.camera(), T_W_C);
    const cv::Mat da = a.Raycast(room.camera(), T_W_C, RaycastOptions{}).depth_m;
    const cv::Mat db = b.Raycast(room.camera(), T_W_C, RaycastOptions{}).depth_m;
    for (int v = 0; v < truth.rows; ++v) {
      for (int u = 0; u < truth.cols; ++u) {
        const float t = truth.at<float>(v, u), za = da.at<float>(v, u), zb = db.at<float>(v, u);
        out.hits_a += za > 0;
        out.hits_b += zb > 0;
        if (!(za > 0 && zb > 0 && t > 0)) continue;
        ++out.both;
        out.error_a += std::abs(za - t);
        out.error_b += std::abs(zb - t);
      }
    }
  }
  if (out.both > 0) {
    out.error_a /= static_cast<double>(out.both);
    out.error_b /= static_cast<double>(out.both);
  }
  return out;
}

TEST(FusionAccuracyTest, UncertaintyWeightsBeatEqualWeightsUnderStereoNoise) {
  client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 131.25), 1);
  TsdfMapOptions equal;
  TsdfMapOptions weighted;
  weighted.depth_sigma_per_m2 = kSigmaPerM2;
  weighted.max_depth_sigma_m = 100;  // the useful range is not what this compares
  ASSERT_TRUE(weighted.Validate().ok());
  TsdfMap equal_map(equal), weighted_map(weighted);
  std::mt19937 rng(7);
  // One loop of the walk at every 3rd frame.
  for (int i = 0; i < 270; i += 3) {
    Result<RgbdFrame> frame = room.Frame(i);
    ASSERT_TRUE(frame.ok());
    frame->depth_m = WithStereoNoise(frame->depth_m, &rng);
    equal_map.Fuse(*frame);
    weighted_map.Fuse(*frame);
  }
  const PairedError e = CompareAtHeldOutPoses(room, equal_map, weighted_map);
  ASSERT_GT(e.both, 0.5 * 10 * 160 * 120);
  // Inverse-variance weights let the near readings of a surface outvote the far ones.
  EXPECT_LT(e.error_b, 0.8 * e.error_a) << "weighted " << e.error_b << " m, equal " << e.error_a;
  EXPECT_GE(static_cast<double>(e.hits_b), 0.95 * e.hits_a);
  std::printf("room under stereo noise: mean error %.4f m weighted, %.4f m equal\n", e.error_b,
              e.error_a);
  RecordProperty("equal_weight_error_m", std::to_string(e.error_a));
  RecordProperty("uncertainty_weight_error_m", std::to_string(e.error_b));
}

TEST(FusionAccuracyTest, UsefulRangeFollowsTheUncertainty) {
  TsdfMapOptions options;
  EXPECT_EQ(options.useful_depth_m(), options.max_depth_m);
  options.depth_sigma_per_m2 = 0.25 / (500 * 0.22);
  options.max_depth_sigma_m = 0.2;
  EXPECT_NEAR(options.useful_depth_m(), std::sqrt(0.2 / options.depth_sigma_per_m2), 1e-9);
  // A plane beyond the useful range is not fused; nearer, it is.
  client::sim::RoomSequence room(client::sim::RoomCamera(160, 120, 131.25), 1);
  Result<RgbdFrame> frame = room.Frame(0);
  ASSERT_TRUE(frame.ok());
  const float range = static_cast<float>(options.useful_depth_m());
  for (const float depth : {range + 0.5f, range - 0.5f}) {
    frame->depth_m.setTo(depth);
    TsdfMap map(options);
    const FusionSummary summary = map.Fuse(*frame);
    if (depth > range) {
      EXPECT_EQ(summary.voxels_updated, 0u) << depth;
    } else {
      EXPECT_GT(summary.voxels_updated, 0u) << depth;
    }
  }
  options.depth_sigma_per_m2 = -1;
  EXPECT_FALSE(options.Validate().ok());
}

// A wall 4 m ahead and, for the first frames, a box 1.5 m in front of part of it; then the box
// is gone. Frames from poses that sway a few centimetres, so that voxels are seen from slightly
// different rays.
RgbdFrame WallFrame(const PinholeCamera& cam, int i, bool with_box) {
  RgbdFrame frame;
  frame.frame_index = static_cast<uint64_t>(i);
  frame.camera = cam;
  frame.T_W_C.translation() =
      Eigen::Vector3d(0.03 * std::sin(0.7 * i), 0.02 * std::cos(0.5 * i), 0);
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1);
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const Eigen::Vector3d ray = cam.Unproject(u, v, 1.0);
      const Eigen::Vector3d o = frame.T_W_C.translation();
      float depth = static_cast<float>(4.0 - o.z());
      const Eigen::Vector3d at_box = o + ray * (2.5 - o.z());
      if (with_box && std::abs(at_box.x()) < 0.4 && std::abs(at_box.y()) < 0.4) {
        depth = static_cast<float>(2.5 - o.z());
      }
      frame.depth_m.at<float>(v, u) = depth;
    }
  }
  return frame;
}

// A pose between the fused ones.
Eigen::Isometry3d ViewPose() {
  Eigen::Isometry3d T_W_C = Eigen::Isometry3d::Identity();
  T_W_C.translation() = Eigen::Vector3d(0.011, -0.007, 0.0);
  return T_W_C;
}

// Pixels of the view whose surface is nearer than the wall by more than 12 cm.
int64_t FragmentPixels(const TsdfMap& map, const PinholeCamera& cam) {
  const RenderedView view = map.Raycast(cam, ViewPose(), RaycastOptions{});
  int64_t fragments = 0;
  for (int v = 0; v < cam.height; ++v) {
    for (int u = 0; u < cam.width; ++u) {
      const float d = view.depth_m.at<float>(v, u);
      fragments += d > 0 && d < 4.0f - 0.12f;
    }
  }
  return fragments;
}

TEST(FusionAccuracyTest, MovingObjectLeavesNoFragmentsOnceGone) {
  const PinholeCamera cam = PinholeCamera::Centred(160, 120, 130.0);
  TsdfMapOptions carving;
  carving.carve_free_space = true;
  TsdfMap kept(TsdfMapOptions{}), carved(carving);
  for (int i = 0; i < 30; ++i) {
    const RgbdFrame frame = WallFrame(cam, i, /*with_box=*/true);
    kept.Fuse(frame);
    carved.Fuse(frame);
  }
  // While the box is there, both maps show it.
  ASSERT_GT(FragmentPixels(kept, cam), 1000);
  ASSERT_GT(FragmentPixels(carved, cam), 1000);
  for (int i = 30; i < 90; ++i) {
    const RgbdFrame frame = WallFrame(cam, i, /*with_box=*/false);
    kept.Fuse(frame);
    carved.Fuse(frame);
  }
  // Fusion alone only revisits the band around the wall: the box's front stays.
  EXPECT_GT(FragmentPixels(kept, cam), 1000);
  EXPECT_EQ(FragmentPixels(carved, cam), 0);
  // And the wall behind it is there.
  const RenderedView view = carved.Raycast(cam, ViewPose(), RaycastOptions{});
  EXPECT_NEAR(view.depth_m.at<float>(cam.height / 2, cam.width / 2), 4.0f, 0.04f);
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
