// Stereo calibration on OpenCV's chessboard pairs (skipped when absent): reprojection error,
// rows of rectified corners, the board's size measured back in 3D, the calibration file round
// trip; and refusals (too few pairs, missing or misshapen inputs, bad files).
#include "client/datasets/stereo_calibration.h"

#include <gtest/gtest.h>

#include <unistd.h>
#include "tests/temp_dir.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <opencv2/imgcodecs.hpp>

#include "common/options.h"
#include "tests/recordings.h"

namespace paintbrush::client {
namespace {

namespace fs = std::filesystem;

const cv::Size kBoard(9, 6);

class TempDir : public paintbrush::testing::TempDir {
 public:
  TempDir() : paintbrush::testing::TempDir("stereo_calibration_test") {}
};

std::string SampleDir() { return DataPath("calib/stereo_calib"); }
std::string SampleList() { return SampleDir() + "/stereo_calib.xml"; }

#define SKIP_WITHOUT_SAMPLE() SKIP_WITHOUT_CHESSBOARDS(sample_list)

// Calibrates once for the whole suite: the 13 sample pairs plus two pairs where one image is
// blank (640×480 grey), which must be skipped.
class StereoCalibration : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    if (!fs::is_regular_file(SampleList())) return;
    temp_ = std::make_unique<TempDir>();
    const std::string blank = temp_->File("blank.png");
    cv::imwrite(blank, cv::Mat(480, 640, CV_8UC1, cv::Scalar(128)));
    Result<std::vector<std::pair<std::string, std::string>>> list =
        ReadStereoImageList(SampleList());
    if (!list.ok()) return;
    sample_pairs_ = *list;
    std::vector<std::pair<std::string, std::string>> pairs = sample_pairs_;
    pairs.emplace_back(sample_pairs_[0].first, blank);
    pairs.emplace_back(blank, sample_pairs_[1].second);
    const auto start = std::chrono::steady_clock::now();
    rig_ = std::make_unique<Result<StereoRig>>(CalibrateStereo(pairs, kBoard, 1.0));
    seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  static void TearDownTestSuite() {
    rig_.reset();
    temp_.reset();
  }
  void SetUp() override {
    SKIP_WITHOUT_SAMPLE();
    ASSERT_EQ(sample_pairs_.size(), 13u);
    ASSERT_TRUE(rig_ && rig_->ok()) << (rig_ ? rig_->status().ToString() : "no calibration");
  }
  const StereoRig& rig() const { return **rig_; }

  static inline std::unique_ptr<TempDir> temp_;
  static inline std::vector<std::pair<std::string, std::string>> sample_pairs_;
  static inline std::unique_ptr<Result<StereoRig>> rig_;
  static inline double seconds_ = 0;
};

TEST(StereoCalibrationList, ReadsTheSampleImageList) {
  SKIP_WITHOUT_SAMPLE();
  Result<std::vector<std::pair<std::string, std::string>>> pairs =
      ReadStereoImageList(SampleList());
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  ASSERT_EQ(pairs->size(), 13u);
  EXPECT_EQ(fs::path((*pairs)[0].first).filename(), "left01.jpg");
  EXPECT_EQ(fs::path((*pairs)[0].second).filename(), "right01.jpg");
  EXPECT_EQ(fs::path((*pairs)[9].first).filename(), "left11.jpg") << "10 is not in the set";
  EXPECT_EQ(fs::path((*pairs)[12].second).filename(), "right14.jpg");
  for (const auto& [left, right] : *pairs) {
    EXPECT_TRUE(fs::is_regular_file(left)) << left;
    EXPECT_TRUE(fs::is_regular_file(right)) << right;
  }
}

TEST(StereoCalibrationList, RefusesMissingAndMalformedLists) {
  TempDir dir;
  EXPECT_EQ(ReadStereoImageList(dir.File("none.xml")).status().code(), StatusCode::kNotFound);
  std::ofstream(dir.File("odd.xml")) << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<imagelist>\n"
                                        "\"a.jpg\"\n\"b.jpg\"\n\"c.jpg\"\n</imagelist>\n"
                                        "</opencv_storage>\n";
  Result<std::vector<std::pair<std::string, std::string>>> odd =
      ReadStereoImageList(dir.File("odd.xml"));
  EXPECT_EQ(odd.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(odd.status().message().find("holds 3 names"), std::string::npos)
      << odd.status().message();
  std::ofstream(dir.File("none_listed.xml"))
      << "<?xml version=\"1.0\"?>\n<opencv_storage>\n<x>1</x>\n</opencv_storage>\n";
  EXPECT_EQ(ReadStereoImageList(dir.File("none_listed.xml")).status().code(),
            StatusCode::kInvalidArgument);
  std::ofstream(dir.File("junk.xml")) << "<<<< not xml at all";
  EXPECT_EQ(ReadStereoImageList(dir.File("junk.xml")).status().code(),
            StatusCode::kInvalidArgument);
}

TEST_F(StereoCalibration, ReachesSubpixelReprojectionErrorOnTheOpenCvSample) {
  const StereoCalibrationSummary& s = rig().summary;
  EXPECT_EQ(s.pairs_given, 15);
  EXPECT_EQ(s.pairs_used + s.pairs_skipped, 15);
  EXPECT_GE(s.pairs_skipped, 2) << "the two pairs with a blank image";
  EXPECT_GE(s.pairs_used, 10) << "most sample pairs show the board in both images";
  int blank_skips = 0;
  for (const std::string& skipped : s.skipped)
    blank_skips += skipped.find("blank.png") != std::string::npos;
  EXPECT_EQ(blank_skips, 2);
  EXPECT_LT(s.rms_left_px, 1.0);
  EXPECT_LT(s.rms_right_px, 1.0);
  EXPECT_LT(s.rms_stereo_px, 1.0);
  EXPECT_GT(s.rms_stereo_px, 0.0);

  EXPECT_EQ(rig().image_size, cv::Size(640, 480));
  EXPECT_TRUE(ValidateCamera(rig().rectified).ok());
  EXPECT_EQ(rig().P2.at<double>(0, 2), rig().P1.at<double>(0, 2)) << "zero disparity at infinity";
  // The right camera sits to the right: X_2 = R X_1 + T with T along −x.
  EXPECT_LT(rig().T.at<double>(0), 0.0);
  EXPECT_NEAR(rig().baseline, cv::norm(rig().T), 1e-9);
  EXPECT_GT(std::abs(rig().T.at<double>(0)), 5 * std::abs(rig().T.at<double>(1)));
  const cv::Mat RtR = rig().R.t() * rig().R;
  EXPECT_LT(cv::norm(RtR, cv::Mat::eye(3, 3, CV_64F), cv::NORM_INF), 1e-9);
  EXPECT_EQ(rig().map1x.size(), cv::Size(640, 480));
  EXPECT_EQ(rig().map1x.type(), CV_32FC1);
  std::printf(
      "stereo calibration: %d of %d pairs used (%d skipped), RMS left %.3f px, right %.3f "
      "px, stereo %.3f px; fx %.1f, baseline %.3f squares; %.1f s\n",
      s.pairs_used, s.pairs_given, s.pairs_skipped, s.rms_left_px, s.rms_right_px, s.rms_stereo_px,
      rig().rectified.fx, rig().baseline, seconds_);
  for (const std::string& skipped : s.skipped) std::printf("  skipped %s\n", skipped.c_str());
}

TEST_F(StereoCalibration, RectifiedCornersOfEveryPairLieOnTheSameRow) {
  double worst_mapped = 0, sum_mapped = 0, worst_detected = 0, sum_detected = 0;
  int mapped = 0, detected = 0, pairs_detected = 0;
  for (const auto& [left_path, right_path] : sample_pairs_) {
    SCOPED_TRACE(left_path);
    const cv::Mat left = cv::imread(left_path, cv::IMREAD_GRAYSCALE);
    const cv::Mat right = cv::imread(right_path, cv::IMREAD_GRAYSCALE);
    std::vector<cv::Point2f> raw_left = FindChessboardCorners(left, kBoard);
    std::vector<cv::Point2f> raw_right = FindChessboardCorners(right, kBoard);
    if (raw_left.empty() || raw_right.empty()) continue;  // a pair the calibration skipped
    if ((raw_left.back() - raw_left.front()).dot(raw_right.back() - raw_right.front()) < 0) {
      std::reverse(raw_right.begin(), raw_right.end());
    }
    // Raw corners mapped into the rectified views.
    const std::vector<cv::Point2f> l = RectifyPoints(rig(), StereoSide::kLeft, raw_left);
    const std::vector<cv::Point2f> r = RectifyPoints(rig(), StereoSide::kRight, raw_right);
    ASSERT_EQ(l.size(), r.size());
    for (size_t i = 0; i < l.size(); ++i) {
      const double dy = std::abs(l[i].y - r[i].y);
      worst_mapped = std::max(worst_mapped, dy);
      sum_mapped += dy;
      ++mapped;
      EXPECT_GT(l[i].x - r[i].x, 0.0f) << "positive disparity for a board in front of the rig";
    }
    // Corners found again in the rectified images.
    Result<RectifiedImages> images = Rectify(rig(), left, right);
    ASSERT_TRUE(images.ok()) << images.status().ToString();
    std::vector<cv::Point2f> rect_left = FindChessboardCorners(images->left, kBoard);
    std::vector<cv::Point2f> rect_right = FindChessboardCorners(images->right, kBoard);
    if (rect_left.empty() || rect_right.empty()) continue;  // board cropped by alpha = 0
    if ((rect_left.back() - rect_left.front()).dot(rect_right.back() - rect_right.front()) < 0) {
      std::reverse(rect_right.begin(), rect_right.end());
    }
    ++pairs_detected;
    for (size_t i = 0; i < rect_left.size(); ++i) {
      const double dy = std::abs(rect_left[i].y - rect_right[i].y);
      worst_detected = std::max(worst_detected, dy);
      sum_detected += dy;
      ++detected;
    }
  }
  ASSERT_GE(mapped, 10 * kBoard.area());
  EXPECT_LE(worst_mapped, 1.0);
  EXPECT_GE(pairs_detected, 8);
  EXPECT_LE(worst_detected, 1.0);
  std::printf(
      "rectified row error: mapped corners mean %.3f max %.3f px (%d corners); corners "
      "detected in rectified images mean %.3f max %.3f px (%d corners, %d pairs)\n",
      sum_mapped / mapped, worst_mapped, mapped, sum_detected / std::max(detected, 1),
      worst_detected, detected, pairs_detected);
}

TEST_F(StereoCalibration, MeasuresTheBoardBackInSquares) {
  // Triangulate the rectified corners: neighbouring corners are one square (1 unit) apart.
  double sum = 0, worst = 0;
  int count = 0;
  const PinholeCamera& camera = rig().rectified;
  for (const auto& [left_path, right_path] : sample_pairs_) {
    std::vector<cv::Point2f> raw_left =
        FindChessboardCorners(cv::imread(left_path, cv::IMREAD_GRAYSCALE), kBoard);
    std::vector<cv::Point2f> raw_right =
        FindChessboardCorners(cv::imread(right_path, cv::IMREAD_GRAYSCALE), kBoard);
    if (raw_left.empty() || raw_right.empty()) continue;
    if ((raw_left.back() - raw_left.front()).dot(raw_right.back() - raw_right.front()) < 0) {
      std::reverse(raw_right.begin(), raw_right.end());
    }
    const std::vector<cv::Point2f> l = RectifyPoints(rig(), StereoSide::kLeft, raw_left);
    const std::vector<cv::Point2f> r = RectifyPoints(rig(), StereoSide::kRight, raw_right);
    std::vector<Eigen::Vector3d> points(l.size());
    for (size_t i = 0; i < l.size(); ++i) {
      const double z = camera.fx * rig().baseline / (l[i].x - r[i].x);
      points[i] = camera.Unproject(l[i].x, l[i].y, z);
    }
    for (int row = 0; row < kBoard.height; ++row) {
      for (int col = 0; col + 1 < kBoard.width; ++col) {
        const int i = row * kBoard.width + col;
        const double error = std::abs((points[i + 1] - points[i]).norm() - 1.0);
        sum += error;
        worst = std::max(worst, error);
        ++count;
      }
    }
  }
  ASSERT_GT(count, 0);
  EXPECT_LT(sum / count, 0.02) << "mean error of the square size, in squares";
  EXPECT_LT(worst, 0.1);
  std::printf("square size from triangulated corners: mean error %.4f, max %.4f squares (%d)\n",
              sum / count, worst, count);
}

TEST_F(StereoCalibration, SavedAndLoadedRigRectifiesIdentically) {
  TempDir dir;
  const std::string path = dir.File("rig.yaml");
  ASSERT_TRUE(SaveStereoRig(rig(), path).ok());
  EXPECT_FALSE(fs::exists(path + ".tmp" + std::to_string(::getpid()))) << "temp file renamed";
  Result<StereoRig> loaded = LoadStereoRig(path);
  ASSERT_TRUE(loaded.ok()) << loaded.status().ToString();
  const StereoRig& a = rig();
  const StereoRig& b = *loaded;
  EXPECT_EQ(b.image_size, a.image_size);
  for (const auto& [name, x, y] : {std::tuple{"K1", &a.K1, &b.K1},
                                   {"D1", &a.D1, &b.D1},
                                   {"K2", &a.K2, &b.K2},
                                   {"D2", &a.D2, &b.D2},
                                   {"R", &a.R, &b.R},
                                   {"T", &a.T, &b.T},
                                   {"E", &a.E, &b.E},
                                   {"F", &a.F, &b.F},
                                   {"R1", &a.R1, &b.R1},
                                   {"R2", &a.R2, &b.R2},
                                   {"P1", &a.P1, &b.P1},
                                   {"P2", &a.P2, &b.P2},
                                   {"Q", &a.Q, &b.Q},
                                   {"map1x", &a.map1x, &b.map1x},
                                   {"map1y", &a.map1y, &b.map1y},
                                   {"map2x", &a.map2x, &b.map2x},
                                   {"map2y", &a.map2y, &b.map2y}}) {
    ASSERT_EQ(x->size(), y->size()) << name;
    ASSERT_EQ(x->type(), y->type()) << name;
    EXPECT_EQ(cv::norm(*x, *y, cv::NORM_INF), 0.0) << name << " differs after the round trip";
  }
  EXPECT_EQ(b.rectified, a.rectified);
  EXPECT_EQ(b.baseline, a.baseline);
  EXPECT_EQ(b.valid_roi1, a.valid_roi1);
  EXPECT_EQ(b.valid_roi2, a.valid_roi2);
  EXPECT_EQ(b.summary.pairs_used, a.summary.pairs_used);
  EXPECT_EQ(b.summary.skipped, a.summary.skipped);
  EXPECT_EQ(b.summary.rms_stereo_px, a.summary.rms_stereo_px);

  const cv::Mat left = cv::imread(sample_pairs_[2].first, cv::IMREAD_GRAYSCALE);
  const cv::Mat right = cv::imread(sample_pairs_[2].second, cv::IMREAD_GRAYSCALE);
  Result<RectifiedImages> before = Rectify(a, left, right);
  Result<RectifiedImages> after = Rectify(b, left, right);
  ASSERT_TRUE(before.ok() && after.ok());
  EXPECT_EQ(cv::norm(before->left, after->left, cv::NORM_INF), 0.0);
  EXPECT_EQ(cv::norm(before->right, after->right, cv::NORM_INF), 0.0);
}

TEST_F(StereoCalibration, RectifyRefusesImagesOfAnotherSize) {
  const cv::Mat small(240, 320, CV_8UC1, cv::Scalar(0));
  const cv::Mat full(480, 640, CV_8UC1, cv::Scalar(0));
  EXPECT_EQ(Rectify(rig(), small, full).status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_EQ(Rectify(rig(), full, small).status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_EQ(Rectify(rig(), cv::Mat(), full).status().code(), StatusCode::kInvalidArgument);
  Result<RectifiedImages> colour =
      Rectify(rig(), cv::Mat(480, 640, CV_8UC3, cv::Scalar::all(9)), full);
  ASSERT_TRUE(colour.ok());
  EXPECT_EQ(colour->left.type(), CV_8UC3);
}

TEST_F(StereoCalibration, LoadRefusesBadFiles) {
  TempDir dir;
  EXPECT_EQ(LoadStereoRig(dir.File("none.yaml")).status().code(), StatusCode::kNotFound);

  std::ofstream(dir.File("junk.yaml")) << "::: {{{ not yaml";
  EXPECT_EQ(LoadStereoRig(dir.File("junk.yaml")).status().code(), StatusCode::kInvalidArgument);

  std::ofstream(dir.File("other.yaml")) << "%YAML:1.0\n---\nformat: something_else\nversion: 1\n";
  Result<StereoRig> other = LoadStereoRig(dir.File("other.yaml"));
  EXPECT_EQ(other.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(other.status().message().find("paintbrush.stereo_rig"), std::string::npos);

  // A saved file with one matrix removed, and one with a misshapen matrix.
  const std::string good = dir.File("good.yaml");
  ASSERT_TRUE(SaveStereoRig(rig(), good).ok());
  std::ifstream in(good);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  const size_t p2 = text.find("\nP2:");
  const size_t q = text.find("\nQ:");
  ASSERT_NE(p2, std::string::npos);
  ASSERT_NE(q, std::string::npos);
  std::ofstream(dir.File("no_p2.yaml")) << text.substr(0, p2) + text.substr(q);
  Result<StereoRig> no_p2 = LoadStereoRig(dir.File("no_p2.yaml"));
  EXPECT_EQ(no_p2.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(no_p2.status().message().find("missing P2"), std::string::npos)
      << no_p2.status().message();

  StereoRig misshapen = rig();
  misshapen.P1 = cv::Mat::eye(3, 3, CV_64F);
  ASSERT_TRUE(SaveStereoRig(misshapen, dir.File("misshapen.yaml")).ok());
  Result<StereoRig> bad_shape = LoadStereoRig(dir.File("misshapen.yaml"));
  EXPECT_EQ(bad_shape.status().code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad_shape.status().message().find("P1 must be 3x4"), std::string::npos)
      << bad_shape.status().message();
}

TEST(StereoCalibrationErrors, TooFewUsablePairsIsAClearError) {
  SKIP_WITHOUT_SAMPLE();
  Result<std::vector<std::pair<std::string, std::string>>> list = ReadStereoImageList(SampleList());
  ASSERT_TRUE(list.ok());
  TempDir dir;
  const std::string blank = dir.File("blank.png");
  ASSERT_TRUE(cv::imwrite(blank, cv::Mat(480, 640, CV_8UC1, cv::Scalar(128))));
  const std::vector<std::pair<std::string, std::string>> pairs = {
      (*list)[0], (*list)[1], {(*list)[2].first, blank}};
  Result<StereoRig> rig = CalibrateStereo(pairs, kBoard, 1.0);
  ASSERT_FALSE(rig.ok());
  EXPECT_EQ(rig.status().code(), StatusCode::kInvalidArgument);
  const std::string& message = rig.status().message();
  EXPECT_NE(message.find("only 2 of 3 pairs"), std::string::npos) << message;
  EXPECT_NE(message.find("3 are needed"), std::string::npos) << message;
  EXPECT_NE(message.find("left03.jpg + blank.png: no 9x6 board in the right image"),
            std::string::npos)
      << message;
}

TEST(StereoCalibrationErrors, MissingOrMisshapenInputsAreNamed) {
  TempDir dir;
  const std::string a = dir.File("a.png"), b = dir.File("b.png"), small = dir.File("small.png");
  ASSERT_TRUE(cv::imwrite(a, cv::Mat(48, 64, CV_8UC1, cv::Scalar(1))));
  ASSERT_TRUE(cv::imwrite(b, cv::Mat(48, 64, CV_8UC1, cv::Scalar(1))));
  ASSERT_TRUE(cv::imwrite(small, cv::Mat(24, 32, CV_8UC1, cv::Scalar(1))));

  Result<StereoRig> missing = CalibrateStereo({{a, dir.File("gone.png")}}, kBoard, 1.0);
  EXPECT_EQ(missing.status().code(), StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("gone.png"), std::string::npos);

  Result<StereoRig> sizes = CalibrateStereo({{a, b}, {a, small}}, kBoard, 1.0);
  EXPECT_EQ(sizes.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(sizes.status().message().find("small.png is 32x24"), std::string::npos)
      << sizes.status().message();

  EXPECT_EQ(CalibrateStereo({{a, b}}, kBoard, 0.0).status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(CalibrateStereo({{a, b}}, cv::Size(1, 6), 1.0).status().code(),
            StatusCode::kInvalidArgument);
  StereoCalibrationOptions options;
  options.rectify_alpha = 2;
  EXPECT_EQ(CalibrateStereo({{a, b}}, kBoard, 1.0, options).status().code(),
            StatusCode::kInvalidArgument);
  EXPECT_EQ(CalibrateStereo({}, kBoard, 1.0).status().code(), StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace paintbrush::client
