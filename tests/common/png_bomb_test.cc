// Decompression bombs: a PNG's header is read before it is decoded, and one that would decode to
// more than its role needs (a 16-bit or 4-channel colour image, a colour depth image, a size the
// frame's limits do not allow) is refused without decoding it.
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include <gtest/gtest.h>

#include "common/frame_codec.h"

namespace paintbrush {
namespace {

std::string Png(const cv::Mat& image) {
  std::vector<uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(".png", image, bytes, {cv::IMWRITE_PNG_COMPRESSION, 9}));
  return std::string(bytes.begin(), bytes.end());
}

// A frame of `cam`'s size: raw depth of 1 m, colour as given.
proto::DepthFrame FrameWithColour(const PinholeCamera& cam, proto::ColourEncoding encoding,
                                  std::string colour) {
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = Eigen::Isometry3d::Identity();
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(1.0f));
  proto::DepthFrame message = FrameToProto(frame, FrameEncoding{false, false});
  message.set_colour_encoding(encoding);
  message.set_colour(std::move(colour));
  return message;
}

TEST(PngBombTest, ColourPngsWiderThanEightBitRgbAreRefusedBeforeDecoding) {
  const PinholeCamera cam = PinholeCamera::Centred(1024, 1024, 800.0);
  // 16-bit, four channels: eight bytes a pixel to decode for a three-byte image.
  const std::string bomb = Png(cv::Mat(cam.height, cam.width, CV_16UC4, cv::Scalar::all(7)));
  const Result<RgbdFrame> refused = FrameFromProto(FrameWithColour(cam, proto::COLOUR_PNG, bomb));
  EXPECT_EQ(refused.status().code(), StatusCode::kUnknownEncoding);
  EXPECT_NE(refused.status().message().find("bit"), std::string::npos)
      << refused.status().message();
  // An 8-bit RGB PNG of the same size is fine.
  const std::string good = Png(cv::Mat(cam.height, cam.width, CV_8UC3, cv::Scalar(1, 2, 3)));
  const Result<RgbdFrame> decoded = FrameFromProto(FrameWithColour(cam, proto::COLOUR_PNG, good));
  ASSERT_TRUE(decoded.ok()) << decoded.status().ToString();
  EXPECT_EQ(decoded->colour_bgr.at<cv::Vec3b>(5, 5), cv::Vec3b(1, 2, 3));
}

TEST(PngBombTest, DepthPngsMustBeSixteenBitGrey) {
  const PinholeCamera cam = PinholeCamera::Centred(640, 480, 525.0);
  RgbdFrame frame;
  frame.camera = cam;
  frame.T_W_C = Eigen::Isometry3d::Identity();
  frame.depth_m = cv::Mat(cam.height, cam.width, CV_32FC1, cv::Scalar(1.0f));
  proto::DepthFrame message = FrameToProto(frame, FrameEncoding{true, false});
  ASSERT_TRUE(FrameFromProto(message).ok());
  message.set_depth(Png(cv::Mat(cam.height, cam.width, CV_16UC3, cv::Scalar::all(1000))));
  EXPECT_EQ(FrameFromProto(message).status().code(), StatusCode::kUnknownEncoding);
}

TEST(PngBombTest, DecodedSizeIsCheckedAgainstTheLimitBeforeDecoding) {
  // 4096 x 4096 of zeros: a small payload that decodes to 32 MiB of depth.
  const PinholeCamera cam = PinholeCamera::Centred(4096, 4096, 3000.0);
  proto::DepthFrame message;
  *message.mutable_intrinsics() = CameraToProto(cam);
  *message.mutable_t_w_c() = PoseToProto(Eigen::Isometry3d::Identity());
  message.set_depth_encoding(proto::DEPTH_UINT16_PNG);
  message.set_depth(Png(cv::Mat(cam.height, cam.width, CV_16UC1, cv::Scalar(0))));
  EXPECT_LT(message.depth().size(), 1u << 17);
  const Result<RgbdFrame> refused = FrameFromProto(message, DecodeLimits{640 * 480});
  EXPECT_EQ(refused.status().code(), StatusCode::kInvalidFrameSize);
  EXPECT_NE(refused.status().message().find("307200"), std::string::npos)
      << refused.status().message();
}

}  // namespace
}  // namespace paintbrush
