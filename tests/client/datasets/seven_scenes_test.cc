// The 7-Scenes reader: on the shared real recording (skipped when absent) and on small synthetic
// folders written by the tests (exact values, missing files, bad poses).
#include "client/datasets/seven_scenes.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client::datasets {
namespace {

namespace fs = std::filesystem;

TEST(SevenScenesReader, ReadsTheSharedChessRecording) {
  SKIP_WITHOUT_CHESS(dir);
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  const PinholeCamera camera = (*source)->camera();
  EXPECT_EQ(camera.width, 640);
  EXPECT_EQ(camera.height, 480);
  EXPECT_EQ(camera.fx, 585.0);
  EXPECT_EQ(camera.fy, 585.0);
  EXPECT_EQ(camera.cx, 320.0);
  EXPECT_EQ(camera.cy, 240.0);
  EXPECT_EQ((*source)->size(), 50u);

  uint64_t frames = 0;
  int64_t last_stamp = -1;
  Eigen::Vector3d first_position = Eigen::Vector3d::Zero();
  double travelled = 0;
  while ((*source)->HasNext()) {
    Result<RgbdFrame> frame = (*source)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    EXPECT_TRUE(ValidateFrame(*frame).ok()) << ValidateFrame(*frame).ToString();
    EXPECT_TRUE(ValidateRigid(frame->T_W_C, 1e-9).ok()) << "re-orthonormalised";
    EXPECT_EQ(frame->frame_index, frames);
    EXPECT_GT(frame->stamp_ns, last_stamp);
    last_stamp = frame->stamp_ns;
    EXPECT_EQ(frame->colour_bgr.type(), CV_8UC3);
    EXPECT_EQ(frame->colour_bgr.size(), cv::Size(640, 480));
    // Kinect v1 indoors: most pixels valid, and most valid depths in 0.5–4.5 m.
    int valid = 0, in_range = 0;
    for (auto it = frame->depth_m.begin<float>(); it != frame->depth_m.end<float>(); ++it) {
      if (*it <= 0) continue;
      ++valid;
      in_range += *it >= 0.5f && *it <= 4.5f;
    }
    EXPECT_GT(valid, 0.6 * 640 * 480) << "frame " << frames;
    EXPECT_GT(in_range, 0.95 * valid) << "frame " << frames;
    if (frames == 0) first_position = frame->T_W_C.translation();
    travelled = std::max(travelled, (frame->T_W_C.translation() - first_position).norm());
    ++frames;
  }
  EXPECT_EQ(frames, 50u);
  // A hand-held recording: the camera moves, but by centimetres, not metres, in 50 frames.
  EXPECT_GT(travelled, 0.01);
  EXPECT_LT(travelled, 1.0);
}

TEST(SevenScenesReader, MarksZeroAnd65535AsInvalidOnRealDepth) {
  SKIP_WITHOUT_CHESS(dir);
  Result<RgbdFrame> frame = SevenScenesReader::ReadFrame(dir, 10);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  EXPECT_EQ(frame->frame_index, 10u);
  const cv::Mat raw = cv::imread(dir + "/frame-000010.depth.png", cv::IMREAD_ANYDEPTH);
  ASSERT_EQ(raw.type(), CV_16UC1);
  int invalid = 0, mismatched = 0;
  for (int v = 0; v < raw.rows; ++v) {
    for (int u = 0; u < raw.cols; ++u) {
      const uint16_t mm = raw.at<uint16_t>(v, u);
      const float expected = (mm == 0 || mm == 65535) ? 0.0f : mm / 1000.0f;
      invalid += expected == 0.0f;
      mismatched += frame->depth_m.at<float>(v, u) != expected;
    }
  }
  EXPECT_EQ(mismatched, 0);
  EXPECT_GT(invalid, 0) << "a real Kinect frame has holes";
}

TEST(SevenScenesReader, ReadFrameMatchesTheSequence) {
  SKIP_WITHOUT_CHESS(dir);
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir, 8);
  ASSERT_TRUE(source.ok());
  EXPECT_EQ((*source)->size(), 8u);
  Result<RgbdFrame> last = Status(StatusCode::kInternal, "none");
  while ((*source)->HasNext()) last = (*source)->Next();
  ASSERT_TRUE(last.ok());
  Result<RgbdFrame> direct = SevenScenesReader::ReadFrame(dir, 7);
  ASSERT_TRUE(direct.ok());
  EXPECT_EQ(cv::norm(last->depth_m, direct->depth_m, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(last->colour_bgr, direct->colour_bgr, cv::NORM_INF), 0.0);
  EXPECT_TRUE(last->T_W_C.matrix() == direct->T_W_C.matrix());
  EXPECT_EQ(direct->camera, (*source)->camera());
}

// --- Synthetic folders ------------------------------------------------------------------------

class SevenScenesSynthetic : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::temp_directory_path() /
            ("paintbrush_7scenes_" + std::to_string(::getpid()) + "_" +
             ::testing::UnitTest::GetInstance()->current_test_info()->name()))
               .string();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    WriteText("camera-intrinsics.txt", "500 0 80.5\n0 510 60.25\n0 0 1\n");
  }
  void TearDown() override { fs::remove_all(dir_); }

  std::string Path(const std::string& name) const { return dir_ + "/" + name; }
  void WriteText(const std::string& name, const std::string& text) const {
    std::ofstream(Path(name)) << text;
  }
  static std::string Stem(int number) {
    char name[32];
    std::snprintf(name, sizeof(name), "frame-%06d", number);
    return name;
  }
  // A 160×120 frame whose depth row v is (v + 1 + number) mm, with 0 and 65535 in the corners,
  // colour (number, v, u) and a pose translating by (number, 0, 0).
  void WriteFrame(int number, const std::string& colour_ext = ".color.png") const {
    cv::Mat depth(120, 160, CV_16UC1), colour(120, 160, CV_8UC3);
    for (int v = 0; v < 120; ++v) {
      for (int u = 0; u < 160; ++u) {
        depth.at<uint16_t>(v, u) = static_cast<uint16_t>(v + 1 + number);
        colour.at<cv::Vec3b>(v, u) = cv::Vec3b(number, v, u);
      }
    }
    depth.at<uint16_t>(0, 0) = 0;
    depth.at<uint16_t>(119, 159) = 65535;
    ASSERT_TRUE(cv::imwrite(Path(Stem(number) + ".depth.png"), depth));
    ASSERT_TRUE(cv::imwrite(Path(Stem(number) + colour_ext), colour));
    WriteText(Stem(number) + ".pose.txt",
              "1 0 0 " + std::to_string(number) + "\n0 1 0 0\n0 0 1 0.5\n0 0 0 1\n");
  }

  std::string dir_;
};

TEST_F(SevenScenesSynthetic, ReadsExactValuesInFileOrder) {
  for (int number : {12, 3, 7}) WriteFrame(number);
  WriteText("notes.txt", "not a frame");
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir_);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  const PinholeCamera camera = (*source)->camera();
  EXPECT_EQ(camera.width, 160);
  EXPECT_EQ(camera.height, 120);
  EXPECT_EQ(camera.fx, 500);
  EXPECT_EQ(camera.fy, 510);
  EXPECT_EQ(camera.cx, 80.5);
  EXPECT_EQ(camera.cy, 60.25);
  uint64_t index = 0;
  for (int number : {3, 7, 12}) {
    Result<RgbdFrame> frame = (*source)->Next();
    ASSERT_TRUE(frame.ok()) << frame.status().ToString();
    EXPECT_EQ(frame->frame_index, index);
    EXPECT_EQ(frame->stamp_ns, static_cast<int64_t>(index * 1'000'000'000 / 30));
    EXPECT_EQ(frame->depth_m.at<float>(0, 0), 0.0f);      // 0 → invalid
    EXPECT_EQ(frame->depth_m.at<float>(119, 159), 0.0f);  // 65535 → invalid
    EXPECT_EQ(frame->depth_m.at<float>(50, 10), (51 + number) / 1000.0f);
    EXPECT_EQ(frame->colour_bgr.at<cv::Vec3b>(50, 10), cv::Vec3b(number, 50, 10));
    EXPECT_TRUE(frame->T_W_C.translation().isApprox(Eigen::Vector3d(number, 0, 0.5)));
    EXPECT_TRUE(frame->T_W_C.linear().isIdentity(1e-15));
    ++index;
  }
  EXPECT_FALSE((*source)->HasNext());
}

TEST_F(SevenScenesSynthetic, MissingFileIsNotFoundNamingIt) {
  WriteFrame(0);
  WriteFrame(1);
  fs::remove(Path(Stem(1) + ".depth.png"));
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir_);
  EXPECT_EQ(source.status().code(), StatusCode::kNotFound);
  EXPECT_NE(source.status().message().find(Path(Stem(1) + ".depth.png")), std::string::npos)
      << source.status().message();

  Result<RgbdFrame> frame = SevenScenesReader::ReadFrame(dir_, 1);
  EXPECT_EQ(frame.status().code(), StatusCode::kNotFound);
  EXPECT_NE(frame.status().message().find(Stem(1) + ".depth.png"), std::string::npos);

  // A file that disappears after Open: Next() names it, and the source moves on.
  WriteFrame(1);
  source = SevenScenesReader::Open(dir_);
  ASSERT_TRUE(source.ok());
  fs::remove(Path(Stem(0) + ".pose.txt"));
  frame = (*source)->Next();
  EXPECT_EQ(frame.status().code(), StatusCode::kNotFound);
  EXPECT_NE(frame.status().message().find(Stem(0) + ".pose.txt"), std::string::npos);
  EXPECT_TRUE((*source)->Next().ok());

  WriteFrame(0);
  fs::remove(Path("camera-intrinsics.txt"));
  source = SevenScenesReader::Open(dir_);
  EXPECT_EQ(source.status().code(), StatusCode::kNotFound);
  EXPECT_NE(source.status().message().find("camera-intrinsics.txt"), std::string::npos);
}

TEST_F(SevenScenesSynthetic, EmptyFolderIsNotFound) {
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir_);
  EXPECT_EQ(source.status().code(), StatusCode::kNotFound);
  EXPECT_NE(source.status().message().find(dir_), std::string::npos);
}

TEST_F(SevenScenesSynthetic, NonRigidPoseIsInvalidPoseNamingTheFile) {
  WriteFrame(0);
  WriteFrame(1);
  WriteFrame(2);
  WriteFrame(3, ".color.jpg");
  WriteText(Stem(1) + ".pose.txt", "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n");  // scaled
  WriteText(Stem(2) + ".pose.txt", "1 0 0\n0 1 0\n");                        // too short
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir_);
  ASSERT_TRUE(source.ok()) << source.status().ToString();
  EXPECT_TRUE((*source)->Next().ok());
  for (int number : {1, 2}) {
    Result<RgbdFrame> frame = (*source)->Next();
    EXPECT_EQ(frame.status().code(), StatusCode::kInvalidPose) << frame.status().ToString();
    EXPECT_NE(frame.status().message().find(Stem(number) + ".pose.txt"), std::string::npos)
        << frame.status().message();
  }
  Result<RgbdFrame> jpeg = (*source)->Next();  // .color.jpg is read too
  ASSERT_TRUE(jpeg.ok()) << jpeg.status().ToString();
  EXPECT_EQ(jpeg->colour_bgr.size(), cv::Size(160, 120));
  EXPECT_EQ(SevenScenesReader::ReadFrame(dir_, 1).status().code(), StatusCode::kInvalidPose);
}

TEST_F(SevenScenesSynthetic, BadIntrinsicsAndSizesAreReported) {
  WriteFrame(0);
  WriteText("camera-intrinsics.txt", "500 0 80\n0 500 60\n");
  Result<std::unique_ptr<SevenScenesReader>> source = SevenScenesReader::Open(dir_);
  EXPECT_EQ(source.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(source.status().message().find("camera-intrinsics.txt"), std::string::npos);

  WriteText("camera-intrinsics.txt", "500 0 80\n0 500 60\n0 0 1\n");
  WriteFrame(1);
  ASSERT_TRUE(
      cv::imwrite(Path(Stem(1) + ".depth.png"), cv::Mat(60, 80, CV_16UC1, cv::Scalar(1000))));
  source = SevenScenesReader::Open(dir_);
  ASSERT_TRUE(source.ok());
  EXPECT_TRUE((*source)->Next().ok());
  Result<RgbdFrame> frame = (*source)->Next();
  EXPECT_EQ(frame.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(frame.status().message().find(Stem(1) + ".depth.png"), std::string::npos);
}

}  // namespace
}  // namespace paintbrush::client::datasets
