// The room as a frame source: frame numbering and stamps, poses from the trajectory, depth that
// back-projects onto the scene's surfaces, and creation from SourceOptions.
#include "client/sources/room_source.h"

#include <gtest/gtest.h>

#include <cstring>

#include "client/sources/source_registry.h"
#include "tests/workload.h"

namespace paintbrush::client::sources {
namespace {

using sim::RoomCamera;

// The next frame as the direct pipeline streams it.
Result<RgbdFrame> NextRgbd(FrameSource& source) {
  Result<Frame> frame = source.Next();
  if (!frame.ok()) return frame.status();
  return ToRgbdFrame(*frame);
}

bool BytesEqual(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() &&
         std::memcmp(a.data, b.data, a.total() * a.elemSize()) == 0;
}

// Largest distance from a surface of the back-projection of every valid pixel of the frame.
double WorstBackProjection(const RoomScene& room, const RgbdFrame& frame, int* valid) {
  double worst = 0;
  *valid = 0;
  for (int v = 0; v < frame.depth_m.rows; ++v) {
    for (int u = 0; u < frame.depth_m.cols; ++u) {
      const float z = frame.depth_m.at<float>(v, u);
      if (!(z > 0)) continue;
      ++*valid;
      const Eigen::Vector3d p_W = frame.T_W_C * frame.camera.Unproject(u, v, z);
      worst = std::max(worst, room.DistanceToSurface(p_W));
    }
  }
  return worst;
}

TEST(RoomSource, FramesFollowTheTrajectoryAt15Hz) {
  RoomSource source(RoomCamera(320, 240, 262.5), 2, 0, 5);
  EXPECT_EQ(source.camera(), RoomCamera(320, 240, 262.5));
  EXPECT_NE(source.Describe().find("seed=2"), std::string::npos) << source.Describe();
  for (uint64_t i = 0; i < 5; ++i) {
    ASSERT_TRUE(source.HasNext());
    Result<RgbdFrame> frame = NextRgbd(source);
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    EXPECT_TRUE(ValidateFrame(*frame).ok()) << ValidateFrame(*frame).ToString();
    EXPECT_EQ(frame->frame_index, i);
    EXPECT_EQ(frame->stamp_ns, static_cast<int64_t>(i * 1'000'000'000 / 15));
    EXPECT_EQ(frame->camera, source.camera());
    EXPECT_TRUE(frame->T_W_C.matrix() == source.sequence().trajectory().PoseAt(i / 15.0).matrix());
    EXPECT_TRUE(BytesEqual(frame->depth_m,
                           source.sequence().scene().RenderDepth(frame->camera, frame->T_W_C)));
    EXPECT_EQ(frame->colour_bgr.type(), CV_8UC3);
  }
  EXPECT_FALSE(source.HasNext());
  EXPECT_EQ(source.Next().status().code(), StatusCode::kNotFound);

  RoomSource endless(RoomCamera(8, 6, 6.5), 1, 0, 0);
  for (int i = 0; i < 1000; ++i) ASSERT_TRUE(endless.Next().ok());
  EXPECT_TRUE(endless.HasNext());
  EXPECT_EQ(sim::RoomSequence::FrameStampNs(15), 1'000'000'000);
}

TEST(RoomSource, BackProjectedDepthLiesOnTheSurfaces) {
  RoomSource source(RoomCamera(), 1, 0, 0);
  std::vector<RgbdFrame> frames;
  const int last = testing::Workload(45, 9);  // small workloads: a shorter stretch of the walk
  for (int i = 0; i <= last; ++i) {
    Result<RgbdFrame> frame = NextRgbd(source);
    ASSERT_TRUE(frame.ok());
    if (i == 0 || i == last) frames.push_back(*frame);
  }
  // And a held-out viewpoint the source never produced.
  RgbdFrame held_out = frames[0];
  held_out.T_W_C = source.sequence().trajectory().HeldOutPose(20);
  held_out.depth_m = source.sequence().scene().RenderDepth(held_out.camera, held_out.T_W_C);
  frames.push_back(held_out);

  for (const RgbdFrame& frame : frames) {
    int valid = 0;
    const double worst = WorstBackProjection(source.sequence().scene(), frame, &valid);
    EXPECT_EQ(valid, 640 * 480) << "the closed room gives depth everywhere";
    EXPECT_LE(worst, 1e-3) << "metres, frame " << frame.frame_index;
    EXPECT_LE(worst, 1e-5) << "metres: float depth should be this exact";
  }
}

TEST(RoomSource, CreatedFromOptionsWithDefaults) {
  proto::SourceOptions defaults;
  defaults.set_kind("room");  // every other field left at 0: the room's defaults
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(defaults);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_EQ((*source)->camera(), RoomCamera(640, 480, 525.0));
  EXPECT_NE((*source)->Describe().find("room seed=1"), std::string::npos) << (*source)->Describe();
  Result<RgbdFrame> first = NextRgbd(**source);
  ASSERT_TRUE(first.ok());
  RoomSource reference(RoomCamera(), 1, 0, 0);
  EXPECT_TRUE(BytesEqual(first->colour_bgr, NextRgbd(reference)->colour_bgr));

  proto::SourceOptions options;
  options.set_kind("room");
  options.set_width(200);
  options.set_height(100);
  options.set_focal_px(150);
  options.set_seed(9);
  options.set_max_frames(3);
  source = CreateFrameSource(options);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_EQ((*source)->camera(), RoomCamera(200, 100, 150.0));
  int frames = 0;
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = NextRgbd(**source);
    ASSERT_TRUE(frame.ok());
    EXPECT_EQ(frame->depth_m.cols, 200);
    ++frames;
  }
  EXPECT_EQ(frames, 3);
}

TEST(RoomSource, BadOptionsAreInvalidArgument) {
  proto::SourceOptions options;
  options.set_kind("webcam");
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  EXPECT_EQ(source.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(source.status().message().find("webcam"), std::string::npos)
      << source.status().message();

  options.set_kind("room");
  options.set_width(-5);
  EXPECT_EQ(CreateFrameSource(options).status().code(), StatusCode::kInvalidArgument);
  options.set_width(100000);
  EXPECT_EQ(CreateFrameSource(options).status().code(), StatusCode::kInvalidArgument);
  options.set_width(0);
  options.set_max_frames(-1);
  EXPECT_EQ(CreateFrameSource(options).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::client::sources
