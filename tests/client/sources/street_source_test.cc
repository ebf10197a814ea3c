// The street as paintbrush-client's source: exact depth, or depth from the glasses' stereo
// matcher on the rig's pair, against the simulator's ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "client/sources/source_registry.h"
#include "client/sources/street_source.h"
#include "tests/mat_bytes.h"

namespace paintbrush::client::sources {
namespace {

using paintbrush::testing::SameBytes;

// The next frame as the direct pipeline streams it.
Result<RgbdFrame> NextRgbd(FrameSource& source) {
  Result<Frame> frame = source.Next();
  if (!frame.ok()) return frame.status();
  return ToRgbdFrame(*frame);
}

TEST(StreetSourceTest, StereoDepthMatchesTheTruthOnTexturedSurfaces) {
  StreetSource::Options options;
  options.sim.seed = 2;
  options.first_frame = 40;  // well into the walk
  options.stereo_pairs = false;
  auto truth_source = StreetSource::Create(options);
  options.depth = StreetSource::Depth::kStereo;
  auto stereo_source = StreetSource::Create(options);
  ASSERT_TRUE(truth_source.ok() && stereo_source.ok());
  EXPECT_NE((*stereo_source)->Describe().find("depth=stereo"), std::string::npos);
  Result<RgbdFrame> truth = NextRgbd(**truth_source), stereo = NextRgbd(**stereo_source);
  ASSERT_TRUE(truth.ok() && stereo.ok()) << stereo.status().ToString();
  EXPECT_EQ(truth->T_W_C.matrix(), stereo->T_W_C.matrix());
  EXPECT_EQ(truth->frame_index, stereo->frame_index);
  EXPECT_EQ(truth->frame_index, 40u);
  const sim::SimFrame pair = (*stereo_source)->simulator().Frame(truth->frame_index);
  std::vector<double> relative;
  int textured = 0;
  for (int v = 0; v < truth->depth_m.rows; ++v) {
    for (int u = 0; u < truth->depth_m.cols; ++u) {
      const float z = truth->depth_m.at<float>(v, u);
      if (!(z > 1.0f && z < 15.0f) || pair.hard_mask.at<uchar>(v, u) != 0) continue;
      ++textured;
      const float s = stereo->depth_m.at<float>(v, u);
      if (s > 0) relative.push_back(std::abs(s - z) / z);
    }
  }
  ASSERT_GT(textured, 50000);
  EXPECT_GT(relative.size(), 0.6 * textured);  // density on textured surfaces
  std::nth_element(relative.begin(), relative.begin() + relative.size() / 2, relative.end());
  EXPECT_LT(relative[relative.size() / 2], 0.02);  // median depth error under 2 %
}

TEST(StreetSourceTest, UnknownDepthModeIsRejected) {
  proto::SourceOptions options;
  options.set_kind("street");
  options.set_depth("lidar");
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  ASSERT_FALSE(source.ok());
  EXPECT_EQ(source.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(source.status().message().find("lidar"), std::string::npos);
}

// The glasses read the whole rig: the stereo and IR pairs, the laser's class, and the exact depth
// of the same render as the left colour, which is the colour and depth the direct pipeline gets.
TEST(StreetSourceTest, RigFramesCarryThePairsAndTheDirectFrameBitForBit) {
  StreetSource::Options options;
  options.sim.seed = 3;
  options.sim.rig.width = 320;
  options.sim.rig.height = 240;
  options.sim.rig.focal_px = 250;
  options.first_frame = 60;
  options.max_frames = 2;
  auto rig = StreetSource::Create(options);
  options.stereo_pairs = false;
  auto direct = StreetSource::Create(options);
  ASSERT_TRUE(rig.ok() && direct.ok());
  EXPECT_EQ((*rig)->baseline_m(), options.sim.rig.baseline_m);
  for (uint64_t i = 60; i < 62; ++i) {
    Result<Frame> a = (*rig)->Next(), b = (*direct)->Next();
    ASSERT_TRUE(a.ok() && b.ok());
    const sim::SimFrame truth = (*rig)->simulator().Frame(i);
    EXPECT_EQ(a->index, i);
    EXPECT_EQ(a->baseline_m, truth.baseline_m);
    EXPECT_TRUE(SameBytes(a->right_bgr, truth.right_bgr));
    EXPECT_TRUE(SameBytes(a->ir_left, truth.ir_left));
    EXPECT_TRUE(SameBytes(a->ir_right, truth.ir_right));
    EXPECT_EQ(a->truth_laser_class.empty(), !(truth.laser.on && truth.laser.hit));
    EXPECT_TRUE(b->right_bgr.empty() && b->ir_left.empty());
    EXPECT_TRUE(SameBytes(a->colour_bgr, b->colour_bgr));
    EXPECT_TRUE(SameBytes(a->depth_m, b->depth_m));
    EXPECT_EQ(a->T_W_C_truth->matrix(), b->T_W_C_truth->matrix());
    EXPECT_EQ(a->stamp_ns, b->stamp_ns);
  }
  EXPECT_FALSE((*rig)->HasNext());
}

}  // namespace
}  // namespace paintbrush::client::sources
