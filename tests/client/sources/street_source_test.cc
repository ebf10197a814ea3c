// The street as paintbrush-client's source: exact depth, or depth from the glasses' stereo
// matcher on the rig's pair, against the simulator's ground truth.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "client/sources/frame_source.h"
#include "client/sources/street_source.h"

namespace paintbrush::client::sim {
namespace {

TEST(StreetSourceTest, StereoDepthMatchesTheTruthOnTexturedSurfaces) {
  StreetSimOptions options;
  options.seed = 2;
  auto truth_source = StreetSource::Create(options, 0, StreetSource::Depth::kTruth);
  auto stereo_source = StreetSource::Create(options, 0, StreetSource::Depth::kStereo);
  ASSERT_TRUE(truth_source.ok() && stereo_source.ok());
  EXPECT_NE((*stereo_source)->Describe().find("depth=stereo"), std::string::npos);
  (*truth_source)->Seek(40);  // well into the walk
  (*stereo_source)->Seek(40);
  Result<RgbdFrame> truth = (*truth_source)->Next(), stereo = (*stereo_source)->Next();
  ASSERT_TRUE(truth.ok() && stereo.ok()) << stereo.status().ToString();
  EXPECT_EQ(truth->T_W_C.matrix(), stereo->T_W_C.matrix());
  EXPECT_EQ(truth->frame_index, stereo->frame_index);
  const SimFrame pair = (*stereo_source)->simulator().Frame(truth->frame_index);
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

}  // namespace
}  // namespace paintbrush::client::sim
