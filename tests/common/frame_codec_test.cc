// Wire conversions: protobuf round trips and the validation of every bad-frame case.
#include "common/frame_codec.h"

#include <cmath>
#include <limits>
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

namespace paintbrush {
namespace {

RgbdFrame TestFrame(int width = 64, int height = 48) {
  RgbdFrame frame;
  frame.frame_index = 7;
  frame.stamp_ns = 123456789;
  frame.camera = {width, height, 50.0, 51.0, width / 2.0, height / 2.0};
  frame.T_W_C.linear() =
      Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  frame.T_W_C.translation() = Eigen::Vector3d(1.5, -2.0, 0.25);
  frame.depth_m = cv::Mat(height, width, CV_32FC1);
  frame.colour_bgr = cv::Mat(height, width, CV_8UC3);
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      frame.depth_m.at<float>(v, u) = (u + v) % 11 == 0 ? 0.0f : 0.5f + 0.001f * (u * 7 + v * 3);
      frame.colour_bgr.at<cv::Vec3b>(v, u) = cv::Vec3b(u * 4, v * 5, (u + v) * 2);
    }
  }
  return frame;
}

TEST(FrameCodecTest, LosslessRoundTripKeepsEveryField) {
  const RgbdFrame frame = TestFrame();
  FrameEncoding encoding;
  encoding.colour_jpeg = false;  // raw colour: byte exact
  for (bool png : {true, false}) {
    encoding.depth_png = png;
    const proto::DepthFrame message = FrameToProto(frame, encoding);
    // Through bytes, as on the wire.
    proto::DepthFrame parsed;
    ASSERT_TRUE(parsed.ParseFromString(message.SerializeAsString()));
    Result<RgbdFrame> back = FrameFromProto(parsed);
    ASSERT_TRUE(back.ok()) << back.status().ToString();
    EXPECT_EQ(back->frame_index, 7u);
    EXPECT_EQ(back->stamp_ns, 123456789);
    EXPECT_EQ(back->camera, frame.camera);
    double values[12], expected[12];
    RigidToRowMajor(back->T_W_C, values);
    RigidToRowMajor(frame.T_W_C, expected);
    for (int i = 0; i < 12; ++i) EXPECT_EQ(values[i], expected[i]) << "pose element " << i;
    // Depth quantised to millimetres, exactly.
    EXPECT_LE(cv::norm(back->depth_m, frame.depth_m, cv::NORM_INF), 0.0005 + 1e-6);
    EXPECT_EQ(cv::countNonZero(back->depth_m), cv::countNonZero(frame.depth_m));
    EXPECT_EQ(cv::norm(back->colour_bgr, frame.colour_bgr, cv::NORM_INF), 0.0);
  }
}

TEST(FrameCodecTest, FiveMegabytePayloadRoundTripsByteForByte) {
  proto::DepthFrame message;
  std::string big(5 * 1024 * 1024, '\0');
  std::mt19937 rng(5);
  for (char& c : big) c = static_cast<char>(rng());
  message.set_depth(big);
  message.set_colour(big.substr(0, 1000));
  message.set_frame_index(99);
  const std::string bytes = message.SerializeAsString();
  EXPECT_GT(bytes.size(), big.size());
  proto::DepthFrame parsed;
  ASSERT_TRUE(parsed.ParseFromString(bytes));
  EXPECT_EQ(parsed.depth(), big);
  EXPECT_EQ(parsed.frame_index(), 99u);
  EXPECT_EQ(parsed.SerializeAsString(), bytes);
}

TEST(FrameCodecTest, ViewImagesRoundTrip) {
  const RgbdFrame frame = TestFrame();
  for (auto encoding : {proto::IMAGE_PNG, proto::IMAGE_RAW}) {
    proto::RaycastView view;
    *view.mutable_intrinsics() = CameraToProto(frame.camera);
    ASSERT_TRUE(EncodeViewImages(frame.colour_bgr, frame.depth_m, encoding, &view).ok());
    Result<ViewImages> images = DecodeViewImages(view);
    ASSERT_TRUE(images.ok()) << images.status().ToString();
    EXPECT_EQ(cv::norm(images->shaded_bgr, frame.colour_bgr, cv::NORM_INF), 0.0);
    EXPECT_LE(cv::norm(images->depth_m, frame.depth_m, cv::NORM_INF), 0.0005 + 1e-6);
  }
}

proto::DepthFrame GoodMessage() { return FrameToProto(TestFrame(), FrameEncoding{}); }

StatusCode CodeOf(const proto::DepthFrame& message) {
  return FrameFromProto(message).status().code();
}

TEST(FrameCodecTest, UnknownEncodingsAreRefused) {
  proto::DepthFrame m = GoodMessage();
  m.set_depth_encoding(proto::DEPTH_ENCODING_UNSPECIFIED);
  EXPECT_EQ(CodeOf(m), StatusCode::kUnknownEncoding);
  m = GoodMessage();
  m.set_depth_encoding(static_cast<proto::DepthEncoding>(42));
  EXPECT_EQ(CodeOf(m), StatusCode::kUnknownEncoding);
  m = GoodMessage();
  m.set_colour_encoding(static_cast<proto::ColourEncoding>(9));
  EXPECT_EQ(CodeOf(m), StatusCode::kUnknownEncoding);
  m = GoodMessage();
  m.set_depth_scale_m(-1.0);
  EXPECT_EQ(CodeOf(m), StatusCode::kUnknownEncoding);
}

TEST(FrameCodecTest, SizesThatDisagreeWithIntrinsicsAreRefused) {
  proto::DepthFrame m = GoodMessage();
  m.mutable_intrinsics()->set_width(65);
  Status s = FrameFromProto(m).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(s.message().find("64x48"), std::string::npos) << s.message();

  FrameEncoding raw;
  raw.depth_png = false;
  raw.colour_jpeg = false;
  m = FrameToProto(TestFrame(), raw);
  m.mutable_depth()->pop_back();
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidFrameSize);
  m = FrameToProto(TestFrame(), raw);
  m.mutable_colour()->append("x");
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidFrameSize);
  m = GoodMessage();
  m.mutable_intrinsics()->set_width(0);
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidFrameSize);
  m = GoodMessage();
  m.mutable_intrinsics()->set_fx(std::nan(""));
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidFrameSize);
}

TEST(FrameCodecTest, CorruptImageBytesAreUnparsable) {
  proto::DepthFrame m = GoodMessage();
  m.set_depth("definitely not a png");
  EXPECT_EQ(CodeOf(m), StatusCode::kUnparsablePayload);
  m = GoodMessage();
  m.mutable_colour()->resize(20);
  EXPECT_EQ(CodeOf(m), StatusCode::kUnparsablePayload);
  // An 8-bit PNG where 16-bit depth is stated.
  m = GoodMessage();
  std::vector<uint8_t> png;
  cv::imencode(".png", cv::Mat(48, 64, CV_8UC1, cv::Scalar(3)), png);
  m.set_depth(std::string(png.begin(), png.end()));
  EXPECT_EQ(CodeOf(m), StatusCode::kUnknownEncoding);
}

TEST(FrameCodecTest, ImageHeadersAreCheckedBeforeDecoding) {
  // A PNG that claims 60000x60000 pixels: refused from its header, nothing is decoded.
  proto::DepthFrame m = GoodMessage();
  std::string png = m.depth();
  png[16] = 0, png[17] = 0, png[18] = '\xea', png[19] = '\x60';
  png[20] = 0, png[21] = 0, png[22] = '\xea', png[23] = '\x60';
  m.set_depth(png);
  Status s = FrameFromProto(m).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(s.message().find("60000x60000"), std::string::npos) << s.message();
  // A JPEG of another size than the intrinsics.
  m = GoodMessage();
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", cv::Mat(30, 40, CV_8UC3, cv::Scalar(1, 2, 3)), jpeg);
  m.set_colour(std::string(jpeg.begin(), jpeg.end()));
  s = FrameFromProto(m).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(s.message().find("40x30"), std::string::npos) << s.message();
}

TEST(FrameCodecTest, NanAndNonRigidPosesAreRefused) {
  proto::DepthFrame m = GoodMessage();
  m.mutable_t_w_c()->set_matrix_row_major(3, std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidPose);
  m = GoodMessage();
  m.mutable_t_w_c()->set_matrix_row_major(0, 2.0);  // scaled rotation
  Status s = FrameFromProto(m).status();
  EXPECT_EQ(s.code(), StatusCode::kInvalidPose);
  EXPECT_NE(s.message().find("orthonormal"), std::string::npos);
  m = GoodMessage();
  for (int i : {0, 1, 2})
    m.mutable_t_w_c()->set_matrix_row_major(i, -m.t_w_c().matrix_row_major(i));
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidPose);  // reflection
  m = GoodMessage();
  m.mutable_t_w_c()->mutable_matrix_row_major()->RemoveLast();
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidPose);
  m = GoodMessage();
  m.clear_t_w_c();
  EXPECT_EQ(CodeOf(m), StatusCode::kInvalidPose);
}

TEST(FrameCodecTest, NonFiniteFloatDepthBecomesInvalid) {
  FrameEncoding raw;
  proto::DepthFrame m = FrameToProto(TestFrame(4, 2), raw);
  std::vector<float> depth = {
      1.0f, std::nanf(""), std::numeric_limits<float>::infinity(), -2.0f, 0.5f, 0.0f, 1e9f, 3.0f};
  m.set_depth_encoding(proto::DEPTH_FLOAT32_RAW);
  m.set_depth(std::string(reinterpret_cast<const char*>(depth.data()), depth.size() * 4));
  m.set_colour_encoding(proto::COLOUR_NONE);
  m.clear_colour();
  Result<RgbdFrame> frame = FrameFromProto(m);
  ASSERT_TRUE(frame.ok()) << frame.status().ToString();
  const float expected[] = {1.0f, 0, 0, 0, 0.5f, 0, 0, 3.0f};
  for (int i = 0; i < 8; ++i) EXPECT_EQ(frame->depth_m.at<float>(i / 4, i % 4), expected[i]) << i;
  EXPECT_TRUE(frame->colour_bgr.empty());
}

}  // namespace
}  // namespace paintbrush
