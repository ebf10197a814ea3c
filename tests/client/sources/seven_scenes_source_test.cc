// The 7-Scenes folder as a frame source: created from SourceOptions (default folder, frame range)
// and a missing folder reported by the reader and by the registry alike.
#include "client/sources/seven_scenes_source.h"

#include <gtest/gtest.h>

#include "client/sources/source_registry.h"
#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client::sources {
namespace {

using datasets::SevenScenesReader;

TEST(SevenScenesSource, CreatedFromOptions) {
  SKIP_WITHOUT_CHESS(dir);
  proto::SourceOptions options;
  options.set_kind("7scenes");
  options.set_max_frames(5);
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);  // default folder
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_NE((*source)->Describe().find("7scenes-chess-50"), std::string::npos);
  int frames = 0;
  while ((*source)->HasNext()) frames += (*source)->Next().ok();
  EXPECT_EQ(frames, 5);
}

TEST(SevenScenesSource, MissingFolderIsNotFoundNamingIt) {
  const std::string dir = DataPath("rgbd/no-such-recording");
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir);
  EXPECT_EQ(source.status().code(), StatusCode::kNotFound);
  EXPECT_NE(source.status().message().find(dir), std::string::npos) << source.status().message();

  proto::SourceOptions options;
  options.set_kind("7scenes");
  options.set_dataset_dir("rgbd/no-such-recording");
  Result<std::unique_ptr<FrameSource>> created = CreateFrameSource(options);
  EXPECT_EQ(created.status().code(), StatusCode::kNotFound);
  EXPECT_NE(created.status().message().find(dir), std::string::npos) << created.status().message();
  EXPECT_EQ(SevenScenesReader::ReadFrame(dir, 0).status().code(), StatusCode::kNotFound);
}

TEST(SevenScenesSource, FirstFrameSkipsAheadWithTheRecordedPoses) {
  SKIP_WITHOUT_CHESS(dir);
  proto::SourceOptions options;
  options.set_kind("7scenes");
  options.set_first_frame(5);
  options.set_max_frames(3);
  Result<std::unique_ptr<FrameSource>> source = CreateFrameSource(options);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  Result<std::unique_ptr<SevenScenesReader>> reader = SevenScenesReader::Open(dir);
  ASSERT_TRUE(reader.ok());
  for (uint64_t i = 5; i < 8; ++i) {
    ASSERT_TRUE((*source)->HasNext());
    Result<Frame> frame = (*source)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    Result<RgbdFrame> expected = (*reader)->Frame(i);
    ASSERT_TRUE(expected.ok());
    EXPECT_EQ(frame->index, i);
    EXPECT_EQ(frame->stamp_ns, expected->stamp_ns);
    EXPECT_TRUE(frame->T_W_C_truth->matrix() == expected->T_W_C.matrix());
    EXPECT_EQ(cv::norm(frame->depth_m, expected->depth_m, cv::NORM_INF), 0.0);
    EXPECT_EQ((*source)->baseline_m(), 0.0);
  }
  EXPECT_FALSE((*source)->HasNext());
}

}  // namespace
}  // namespace paintbrush::client::sources
